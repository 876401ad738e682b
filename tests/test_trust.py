"""Results you can trust: every stage is keyed by content, so a stale number is never served.

Each test changes one thing a result depends on (the file behind a weights tag, a plugin's
source, a head's default) and checks that exactly the stages it affects are recomputed; and
that ``run`` and ``extract`` find each other's features.
"""

from __future__ import annotations

import importlib
import json
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from gesturebench import plugins
from gesturebench.cache import Cache
from gesturebench.cli import main
from gesturebench.plugins import PluginHost
from gesturebench.runner import plan_suite, run_plan
from gesturebench.testing import make_tiny_jigsaws, write_tiny_suite

ENCODER = '''
"""A tiny encoder whose features are a linear map of each frame's mean colour."""
import numpy as np
import torch

from gesturebench.interfaces import Encoder, EncoderSpec
from gesturebench.options import PluginOptions
from gesturebench.weights import (random_sha256, require_file, weights_dir, weights_file_sha256,
                                  weights_kind)


class Options(PluginOptions):
    weights: str = "random"
    scale: float = 1.0


class Enc(Encoder):
    def __init__(self, weights: str = "random", scale: float = 1.0) -> None:
        self.path = None
        if weights_kind(weights) == "tag":
            self.path = require_file(weights_dir() / "trust" / f"{weights}.npy")
        elif weights_kind(weights) == "path":
            self.path = require_file(weights)
        w = (np.load(self.path) if self.path else
             np.random.default_rng(0).standard_normal((3, 4)))
        self.w = torch.tensor(w, dtype=torch.float32)
        self.scale = float(scale)
        self.spec = EncoderSpec(name="NAME", feature_dim=4, input_size=16, mean=(0.0, 0.0, 0.0),
                                std=(1.0, 1.0, 1.0), weights=weights)
        self._module = torch.nn.Identity()

    @property
    def module(self) -> torch.nn.Module:
        return self._module

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return batch.float().mean(dim=(2, 3)) @ self.w * self.scale

    def config(self) -> dict:
        return {"scale": self.scale, "weights": "file" if self.path else "random"}

    def weights_sha256(self) -> str:
        return weights_file_sha256(self.path) if self.path else random_sha256(0)
'''

HOOKS = '''
from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register):
    register("NAME", "PKG.enc:Enc", options="PKG.enc:Options", summary="test encoder")
'''


def _write_plugin(root: Path, package: str, name: str) -> Path:
    pkg = root / package
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(HOOKS.replace("NAME", name).replace("PKG", package))
    (pkg / "enc.py").write_text(ENCODER.replace("NAME", name))
    return pkg


@pytest.fixture
def two_plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, Path]]:
    """Two development-installed (source-tree) encoder plugins, beside the built-ins."""
    src = tmp_path / "src"
    pkgs = {"enc-a": _write_plugin(src, "gbtrust_a", "enc-a"),
            "enc-b": _write_plugin(src, "gbtrust_b", "enc-b")}
    monkeypatch.syspath_prepend(str(src))
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "weights"))
    _fresh_host(pkgs)
    yield pkgs
    plugins.reset()
    _forget(pkgs)


def _forget(pkgs: dict[str, Path]) -> None:
    for pkg in pkgs.values():
        for mod in [m for m in sys.modules if m.startswith(pkg.name)]:
            del sys.modules[mod]


def _fresh_host(pkgs: dict[str, Path]) -> None:
    """What a new ``gesturebench`` process sees: the plugins imported anew."""
    _forget(pkgs)
    host = PluginHost()
    for pkg in pkgs.values():
        host.register(importlib.import_module(pkg.name), name=pkg.name, version="0.1")
    plugins.reset(host)


@pytest.fixture(scope="module")
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_tiny_jigsaws(tmp_path_factory.mktemp("trust") / "JIGSAWS")


def _suite(tmp_path: Path, data_root: Path, *encoders: object) -> Path:
    return write_tiny_suite(tmp_path / "suite.yaml", list(encoders), head_epochs=1,
                            dataset={"name": "jigsaws", "root": str(data_root),
                                     "tasks": ["Suturing"]})


def _run(suite: Path, tmp_path: Path, run: str) -> list[str]:
    """Run the suite; return the kinds of the stages that were really computed."""
    _, plan = plan_suite(suite)
    cache = Cache(tmp_path / "cache")
    assert run_plan(plan, run_dir=tmp_path / run, cache=cache, progress=False) == 0
    manifest = json.loads((tmp_path / run / "manifest.json").read_text())
    kinds = {s.id: s.kind for s in plan.stages.values()}
    return sorted(kinds[sid] for sid in manifest["executed_stages"])


def test_replacing_the_file_behind_a_tag_re_extracts(two_plugins, tmp_path, data_root) -> None:
    weights = tmp_path / "weights" / "trust" / "mytag.npy"
    weights.parent.mkdir(parents=True)
    np.save(weights, np.ones((3, 4)))
    suite = _suite(tmp_path, data_root, {"name": "enc-a", "weights": "mytag"})
    assert _run(suite, tmp_path, "r1") == ["extract", "fit", "score"]
    assert _run(suite, tmp_path, "r2") == []  # same file: all cached
    np.save(weights, np.full((3, 4), 2.0))  # same tag, new content
    assert _run(suite, tmp_path, "r3") == ["extract", "fit", "score"]


def test_editing_a_plugins_source_reruns_its_stages_only(two_plugins, tmp_path,
                                                         data_root) -> None:
    suite = _suite(tmp_path, data_root, "enc-a", "enc-b")
    assert _run(suite, tmp_path, "r1") == ["extract", "extract", "fit", "fit", "score", "score"]
    enc = two_plugins["enc-a"] / "enc.py"
    enc.write_text(enc.read_text() + "\n# an edit that a researcher makes in place\n")
    _fresh_host(two_plugins)
    assert _run(suite, tmp_path, "r2") == ["extract", "fit", "score"]  # enc-b stays cached
    _, plan = plan_suite(suite)
    rerun = {c.doc["encoder"]: c.upstream.extract for c in plan.cells}
    executed = json.loads((tmp_path / "r2" / "manifest.json").read_text())["executed_stages"]
    assert rerun["enc-a"] in executed and rerun["enc-b"] not in executed


def test_a_changed_head_default_refits(two_plugins, tmp_path, data_root,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from gesturebench_mstcn import base

    suite = _suite(tmp_path, data_root, "enc-a")
    assert _run(suite, tmp_path, "r1") == ["extract", "fit", "score"]
    monkeypatch.setitem(base.TRAINING_DEFAULTS, "lambda_smooth", 0.3)
    assert _run(suite, tmp_path, "r2") == ["fit", "score"]  # features are reused


def test_run_and_extract_share_features(two_plugins, tmp_path, data_root, capsys) -> None:
    suite = _suite(tmp_path, data_root, "enc-a")
    # `extract` first, then `run`: the run's extract stage computes no video
    first = tmp_path / "cache"
    args = ["extract", "--encoder", "enc-a", "--dataset", "jigsaws", "--root", str(data_root),
            "--task", "Suturing", "--quiet", "--cache"]
    assert main(args + [str(first)]) == 0
    assert _run(suite, tmp_path, "r1") == ["extract", "fit", "score"]
    _, plan = plan_suite(suite)
    stage = next(s for s in plan.stages.values() if s.kind == "extract")
    assert Cache(first).meta("extracted", stage.id)["computed"] == 0
    # `run` first, then `extract`: extract finds every video's features
    second = tmp_path / "second"
    assert run_plan(plan, run_dir=tmp_path / "r2", cache=Cache(second), progress=False) == 0
    capsys.readouterr()
    assert main(args + [str(second)]) == 0
    assert ": 0 extracted," in capsys.readouterr().err


def test_a_warm_cache_never_reports_ok_for_a_plugin_that_cannot_be_built(
        two_plugins, tmp_path, data_root) -> None:
    suite = _suite(tmp_path, data_root, "enc-a", "enc-b")
    _run(suite, tmp_path, "r1")
    enc = two_plugins["enc-a"] / "enc.py"
    enc.write_text(enc.read_text().replace("    def encode(", "    def encode_renamed("))
    _fresh_host(two_plugins)
    _, plan = plan_suite(suite)
    assert run_plan(plan, run_dir=tmp_path / "r2", cache=Cache(tmp_path / "cache"),
                    progress=False) == 1
    results = {json.loads(p.read_text())["cell"]["encoder"]: json.loads(p.read_text())
               for p in (tmp_path / "r2" / "results").rglob("result.json")}
    assert results["enc-b"]["status"] == "ok"
    assert results["enc-a"]["status"] == "failed"
    error = results["enc-a"]["error"]
    assert "gbtrust_a" in error and "encode" in error and "\n" not in error


def test_validate_reports_one_line_per_typo_at_every_level(tmp_path: Path) -> None:
    suite = tmp_path / "typos.yaml"
    suite.write_text(textwrap.dedent("""\
        name: typos
        dataset: {name: jigsaws, root: /nowhere, captur: 2}
        folds: [B, Zz]
        head: {name: mstcn++, epohcs: 3}
        executor: {name: slurm, partiton: gpu}
        experiments:
          - name: zs
            protocol: zero-shot
            grid: {gestures: [G1-G5], label_txt: [index]}
            encoders:
              - {name: clip-vit-b16, weigths: openai}
        experimnts_extra: 1
        """))
    import subprocess

    code = ("import sys; from gesturebench.cli import main; rc = main(['validate', sys.argv[1]]);"
            "heavy = [m for m in ('torch', 'open_clip', 'pytorchvideo') if m in sys.modules];"
            "print('HEAVY', heavy); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code, str(suite)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "HEAVY []" in proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    expected = {":2: dataset.captur": "capture", ":3: folds[1]": "known: B",
                ":4: head.epohcs": "epochs", ":5: executor.partiton": "partition",
                ":9: experiments[0].grid.label_txt": "label_text",
                ":11: experiments[0].encoders[0].weigths": "weights",
                ":12: experimnts_extra": "unknown key"}
    for where, hint in expected.items():
        hits = [line for line in lines if where in line]
        assert len(hits) == 1, (where, lines)
        assert hint in hits[0], hits[0]
        assert str(suite) in hits[0]
