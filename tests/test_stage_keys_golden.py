"""The stage keys of ``run suites/paper.yaml --dry-run --json`` are pinned in a golden file.

A refactor must not change what any stage is keyed by: a changed key silently re-runs (or
strands) every cached tuning. A deliberate key change (a new stage version, a new key input)
re-records the file with ``GESTUREBENCH_UPDATE_GOLDEN=1 pytest tests/test_stage_keys_golden.py``
and says so in its commit.

The plan is made for ``--device cuda`` on a machine where CUDA is not visible, which plans
bf16 extraction whatever the CPU, so the keys are the same on every machine; without data or
weights they are derived from names and options. Each plugin's code fingerprint is held fixed:
an edited plugin moves its stages' keys by design (``tests/test_trust.py`` and
``tests/test_installed_plugins.py`` check that), so the golden file pins what every stage is keyed *by*, not the plugins' bytes.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from gesturebench.cli import main

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "paper_stage_keys.json"


def _paper_plan(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                capsys: pytest.CaptureFixture[str]) -> dict:
    suite = tmp_path / "paper.yaml"
    shutil.copy(ROOT / "suites" / "paper.yaml", suite)
    for var in ("JIGSAWS_ROOT", "RARP45_ROOT", "SARRARP50_ROOT"):
        monkeypatch.setenv(var, str(tmp_path / "no-data" / var.lower()))
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "no-weights"))
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("torch.cuda.is_available", lambda: False)
    monkeypatch.setattr("gesturebench.plugins.Entry.source_fingerprint",
                        lambda entry: f"fixed:{entry.plugin}")
    capsys.readouterr()
    assert main(["run", str(suite), "--dry-run", "--json", "--device", "cuda"]) == 0
    return json.loads(capsys.readouterr().out)


def test_paper_stage_keys_match_the_golden_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    plan = _paper_plan(tmp_path, monkeypatch, capsys)
    keys = {c["cell"]: c["stages"] for c in plan["cells"]}
    if os.environ.get("GESTUREBENCH_UPDATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(keys, indent=1, sort_keys=True) + "\n")
    golden = json.loads(GOLDEN.read_text())
    assert sorted(keys) == sorted(golden), "the paper's cells changed"
    changed = [name for name in golden if keys[name] != golden[name]]
    assert not changed, f"{len(changed)} cells' stage keys changed, e.g. {changed[0]}: " \
                        f"{golden[changed[0]]} -> {keys[changed[0]]}"
    assert len(golden) == 219  # 185 score stages: some cells share one
    assert len({k["tune"] for k in golden.values() if k.get("tune")}) == plan["stages"]["tune"]
