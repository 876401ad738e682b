"""Combined encoders (``{combine: [a, b], how: concat}``): the schema, and a combined cell that
reuses the single encoders' cached features instead of extracting them again."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import gesturebench.stages.work as work
from gesturebench.cache import Cache
from gesturebench.cli import main
from gesturebench.runner import plan_suite, run_plan
from gesturebench.stages.specs import CombineSpec
from gesturebench.suite import EncoderConfig

HEAD = "{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}"
CLIP = "{name: clip-vit-b16, weights: random, preset: tiny}"
KIN = "{name: jigsaws-kinematics, groups: [psm]}"
BOTH = f"{{combine: [{CLIP}, {KIN}], how: concat, label: CLIP+Kin}}"


def write_suite(path: Path, root: Path, encoders: str) -> Path:
    path.write_text(f"""\
name: {path.stem}
dataset: {{name: jigsaws, root: "{root}", tasks: [Suturing]}}
folds: [B]
head: {HEAD}
extract: {{stride: 2}}
experiments:
  - name: within
    protocol: within-task
    encoders: {encoders}
""")
    return path


def extracts(plan) -> dict:
    return {s.id: s.spec for s in plan.stages.values() if s.kind == "extract"}


def test_a_combined_entry_is_named_by_its_parts():
    entry = EncoderConfig.model_validate({"combine": ["clip-vit-b16", {"name": "clip-rn50"}]})
    assert entry.name == "clip-vit-b16+clip-rn50" and entry.how == "concat"
    for bad, why in [({"combine": ["clip-vit-b16"]}, "two or more"),
                     ({"name": "x", "combine": ["a", "b"]}, "not both"),
                     ({"combine": ["a", {"combine": ["b", "c"]}]}, "none of them combined"),
                     ({"combine": ["a", "b"], "how": "sum"}, "concat"),
                     ({}, "needs a name")]:
        with pytest.raises(ValueError, match=why):
            EncoderConfig.model_validate(bad)


def test_bad_parts_fail_at_their_own_line(tmp_path, capsys):
    suite = write_suite(tmp_path / "bad.yaml", tmp_path, f"""
      - {{combine: [clip-vit-b61, {KIN}], colour: red}}""")
    assert main(["validate", str(suite)]) == 2
    err = capsys.readouterr().err
    assert f"{suite}:10:" in err and "did you mean 'clip-vit-b16'" in err
    assert "unknown key 'colour' of a combined encoder" in err


def test_a_combined_cell_reuses_the_single_encoders_features(tiny_jigsaws_root, tmp_path,
                                                             monkeypatch):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    singles = write_suite(tmp_path / "singles.yaml", tiny_jigsaws_root, f"[{CLIP}, {KIN}]")
    combined = write_suite(tmp_path / "combined.yaml", tiny_jigsaws_root, f"[{BOTH}]")
    everything = write_suite(tmp_path / "all.yaml", tiny_jigsaws_root,
                             f"[{CLIP}, {KIN}, {BOTH}]")
    _, plan_singles = plan_suite(singles, device="cpu")
    _, plan_combined = plan_suite(combined, device="cpu")
    single_ids = set(extracts(plan_singles))
    assert len(single_ids) == 2
    joins = {k: p for k, p in extracts(plan_combined).items() if isinstance(p, CombineSpec)}
    assert len(joins) == 1 and set(extracts(plan_combined)) - set(joins) == single_ids
    (join_id,) = joins
    assert set(plan_combined.stages[join_id].deps) == single_ids
    _, plan_all = plan_suite(everything, device="cpu")
    assert len(extracts(plan_all)) == 3  # two extractions and one join, not four extractions

    cache = Cache()
    assert run_plan(plan_singles, run_dir=tmp_path / "run1", cache=cache, device="cpu",
                    progress=False) == 0
    built: list[str] = []
    real = work.create_encoder

    def counting(name, **options):
        built.append(name)
        return real(name, **options)

    monkeypatch.setattr(work, "create_encoder", counting)
    assert run_plan(plan_combined, run_dir=tmp_path / "run2", cache=cache, device="cpu",
                    progress=False) == 0
    assert built == []  # no encoder ran: both parts came from the cache
    executed = json.loads((tmp_path / "run2" / "manifest.json").read_text())["executed_stages"]
    kinds = sorted(plan_combined.stages[s].kind for s in executed)
    assert kinds == ["extract", "fit", "score"] and join_id in executed

    parts = joins[join_id].part_features
    for vid, key in joins[join_id].features.items():
        joined = cache.get_array("features", key)
        pieces = [cache.get_array("features", part[vid]) for part in parts]
        assert joined.shape == (pieces[0].shape[0], pieces[0].shape[1] + pieces[1].shape[1])
        np.testing.assert_array_equal(joined, np.concatenate(pieces, axis=1))
