"""Suite loading: schema, file:line errors, env vars, grids, and `gesturebench validate`."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from gesturebench.cli import main
from gesturebench.suite.model import SuiteError, grid_points, load_suite
from gesturebench_protocols.gestures import parse_gestures

ROOT = Path(__file__).resolve().parents[1]

GOOD = """\
name: t
dataset: {name: synthetic, root: auto}
folds: [B]
experiments:
  - name: enc
    protocol: within-task
    encoders: [clip-vit-b16, {name: clip-rn50, weights: random}]
  - name: zs
    protocol: zero-shot
    encoders: [bridge-prompt-vit-b16]
    grid: {gestures: [none, G1-G5], label_text: [description, index]}
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "suite.yaml"
    p.write_text(textwrap.dedent(text))
    return p


def test_good_suite_loads_and_expands(tmp_path):
    suite = load_suite(write(tmp_path, GOOD))
    assert [e.name for e in suite.config.experiments] == ["enc", "zs"]
    points = grid_points(suite.config.experiments[1])
    assert len(points) == 4
    assert {"gestures": "G1-G5", "label_text": "index"} in points


def test_misspelt_encoder_names_file_line_and_suggests(tmp_path):
    p = write(tmp_path, GOOD.replace("[clip-vit-b16,", "[clip-vit-b61,"))
    with pytest.raises(SuiteError) as err:
        load_suite(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}:7: experiments[0].encoders[0]: unknown encoder 'clip-vit-b61'")
    assert "did you mean 'clip-vit-b16'?" in msg
    assert "\n" not in msg


def test_validate_cli_one_line_exit_2_no_traceback(tmp_path):
    p = write(tmp_path, GOOD.replace("[clip-vit-b16,", "[clip-vit-b61,"))
    proc = subprocess.run([sys.executable, "-m", "gesturebench", "validate", str(p)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert f"{p}:7:" in lines[0] and "did you mean 'clip-vit-b16'" in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def test_validate_ok_exits_0(tmp_path, capsys):
    assert main(["validate", str(write(tmp_path, GOOD))]) == 0
    assert "ok" in capsys.readouterr().out


def test_unknown_key_is_an_error_with_its_line(tmp_path):
    p = write(tmp_path, GOOD.replace("folds: [B]", "folds: [B]\nsedes: [0]"))
    with pytest.raises(SuiteError, match=r"suite.yaml:4: sedes: unknown key 'sedes'"):
        load_suite(p)


def test_unknown_key_inside_an_experiment(tmp_path):
    p = write(tmp_path, GOOD.replace("    protocol: zero-shot", "    protocl: x\n    protocol: zero-shot"))
    with pytest.raises(SuiteError, match=r":9: experiments\[1\].protocl: unknown key"):
        load_suite(p)


def test_unknown_protocol_axis(tmp_path):
    p = write(tmp_path, GOOD.replace("label_text: [description, index]", "label_txt: [index]"))
    with pytest.raises(SuiteError, match=r":11: experiments\[1\].grid.label_txt: .*label_text"):
        load_suite(p)


def test_misspelt_head_option_names_its_line(tmp_path):
    p = write(tmp_path, GOOD.replace("folds: [B]", "folds: [B]\nhead: {name: mstcn++, epohcs: 5}"))
    with pytest.raises(SuiteError) as err:
        load_suite(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}:4: head.epohcs: unknown head 'mstcn++' option 'epohcs'")
    assert "did you mean 'epochs'?" in msg


def test_bad_head_option_value_inside_an_experiment(tmp_path):
    p = write(tmp_path, GOOD.replace("    protocol: zero-shot",
                                     "    protocol: zero-shot\n    head: {name: mstcn++, "
                                     "kernels: cuda}"))
    with pytest.raises(SuiteError, match=r":10: experiments\[1\].head.kernels: head 'mstcn\+\+' "
                                         r"option kernels: Input should be 'fused', 'fused-native', "
                                         r"'fused-mkl', 'fused-onednn' or 'reference'"):
        load_suite(p)


def test_bad_gesture_range(tmp_path):
    p = write(tmp_path, GOOD.replace("G1-G5", "G5-G1"))
    with pytest.raises(SuiteError, match=r"grid.gestures\[1\]: .*empty gesture range"):
        load_suite(p)


def test_missing_required_key(tmp_path):
    p = write(tmp_path, "name: t\nexperiments: []\n")
    with pytest.raises(SuiteError, match=r"missing required key 'dataset'"):
        load_suite(p)


def test_invalid_yaml_names_the_line(tmp_path):
    p = write(tmp_path, "name: t\ndataset: {name: x\n")
    with pytest.raises(SuiteError, match=r"suite.yaml:\d+: invalid YAML"):
        load_suite(p)


def test_duplicate_key(tmp_path):
    p = write(tmp_path, GOOD.replace("folds: [B]", "folds: [B]\nfolds: [C]"))
    with pytest.raises(SuiteError, match=r":4: folds: duplicate key"):
        load_suite(p)


def test_env_vars(tmp_path, monkeypatch):
    text = GOOD.replace("{name: synthetic, root: auto}", '{name: jigsaws, root: "${GB_TEST_ROOT}"}')
    p = write(tmp_path, text)
    monkeypatch.delenv("GB_TEST_ROOT", raising=False)
    with pytest.raises(SuiteError, match=r":2: dataset.root: environment variable GB_TEST_ROOT"):
        load_suite(p)
    lenient = load_suite(p, strict_env=False)
    assert lenient.unresolved_env == [("GB_TEST_ROOT", 2)]
    monkeypatch.setenv("GB_TEST_ROOT", "/data/J")
    assert load_suite(p).config.dataset.root == "/data/J"


def test_parse_gestures():
    assert parse_gestures("none") is None and parse_gestures(None) is None
    assert parse_gestures("all") == "all"
    assert parse_gestures("G1-G3") == ("G1", "G2", "G3")
    assert parse_gestures(["G2", "G1-G2"]) == ("G2", "G1")
    with pytest.raises(ValueError):
        parse_gestures(["gesture three"])


@pytest.mark.parametrize("name", ["paper.yaml", "demo.yaml"])
def test_shipped_suites_validate(name, monkeypatch):
    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.delenv("RARP45_ROOT", raising=False)
    assert main(["validate", str(ROOT / "suites" / name)]) == 0


CONTRADICTION = """\
name: t
dataset: {name: synthetic, root: auto}
experiments:
  - name: zs
    protocol: zero-shot
    options: {tuning_users: fold}
    encoders:
      - {name: bridge-prompt-vit-b16, tuning_users: paper}
"""


def test_an_encoder_option_contradicting_its_experiment_is_rejected_at_its_line(tmp_path):
    p = write(tmp_path, CONTRADICTION)
    with pytest.raises(SuiteError) as err:
        load_suite(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}:8: experiments[0].encoders[0].tuning_users: tuning_users: "
                          f"paper contradicts the experiment's tuning_users: fold ({p}:6)")
    proc = subprocess.run([sys.executable, "-m", "gesturebench", "validate", str(p)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "contradicts" in proc.stderr
    grid = CONTRADICTION.replace("options: {tuning_users: fold}",
                                 "grid: {tuning_users: [paper, fold]}")
    with pytest.raises(SuiteError, match=r":8: .*contradicts .*tuning_users: fold"):
        load_suite(write(tmp_path, grid))
    # the same value in both places, or the encoder's alone, is no contradiction
    load_suite(write(tmp_path, CONTRADICTION.replace("{tuning_users: fold}",
                                                     "{tuning_users: paper}")))
    load_suite(write(tmp_path, CONTRADICTION.replace("    options: {tuning_users: fold}\n", "")))


@pytest.mark.parametrize(("old", "new", "message"), [
    ("folds: [B]", "folds: [B]\nseeds: [0, 1, 0]", r":4: seeds: seed 0 is listed twice"),
    ("folds: [B]", "folds: [B, C, B]", r":3: folds: fold 'B' is listed twice"),
    ("root: auto}", "root: auto, tasks: [Suturing, Suturing]}",
     r":2: dataset.tasks: task 'Suturing' is listed twice"),
    ("    protocol: within-task", "    protocol: within-task\n    tasks: [Suturing, Suturing]",
     r":7: experiments\[0\].tasks: task 'Suturing' is listed twice"),
    ("gestures: [none, G1-G5]", "gestures: [G1-G5, [G1, G2], G1-G5]",
     r":11: experiments\[1\].grid: gestures value 'G1-G5' is listed twice"),
    ("gestures: [none, G1-G5]", "gestures: [[G1, G2], [G1, G2]]",
     r"gestures value \['G1', 'G2'\] is listed twice"),
])
def test_a_value_listed_twice_is_an_error_at_its_line(tmp_path, old, new, message):
    p = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(SuiteError, match=message):
        load_suite(p)


@pytest.mark.parametrize(("dataset", "folds", "message"), [
    ("{name: synthetic, root: auto, users: 3}", "[B, F]",
     r":3: folds\[1\]: unknown fold 'F'; known: B, C, D"),
    ("{name: synthetic, root: auto}", "[B, Z]",
     r":3: folds\[1\]: unknown fold 'Z'; known: B, C, D, E, F, G, H, I"),
    ("{name: synthetic, root: auto, users: 1}", "[B]", r":3: folds\[0\]: unknown fold 'B'"),
])
def test_validate_checks_synthetic_folds_without_generating_the_data(
        tmp_path, monkeypatch, capsys, dataset, folds, message):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    text = GOOD.replace("{name: synthetic, root: auto}", dataset).replace("[B]", folds, 1)
    assert main(["validate", str(write(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not (tmp_path / "cache").exists()  # the generator's options answered


def test_the_synthetic_catalogue_is_what_the_generator_writes(tmp_path):
    """The catalogue that plans and validates a synthetic suite without data lists the same
    videos, tasks and folds as the generated tree, read by the loader."""
    from gesturebench_jigsaws.catalogue import synthetic_catalogue
    from gesturebench_jigsaws.synthetic import SyntheticDataset

    options = {"users": 3, "trials": 2, "tasks": ["Knot_Tying"], "extra_tasks": ["Suturing"],
               "min_seconds": 3, "max_seconds": 4, "fps": 5, "width": 32, "height": 24}
    data = SyntheticDataset(root=tmp_path / "tree", **options)
    plan = synthetic_catalogue(**options)
    assert plan.tasks == data.tasks == ("Knot_Tying",)
    assert [v.id for v in plan.pool_videos()] == [v.id for v in data.pool_videos()]
    assert [v.id for v in plan.videos()] == [v.id for v in data.videos()]
    assert ([(f.name, f.train, f.test) for f in plan.folds("Knot_Tying")]
            == [(f.name, f.train, f.test) for f in data.folds("Knot_Tying")])
    assert plan.vocabulary("Knot_Tying").ids == data.vocabulary("Knot_Tying").ids
    assert plan.keep_labels(12) == data.keep_labels(12)


def test_validate_reads_the_folds_of_a_dataset_without_a_catalogue(tmp_path, capsys):
    """A third-party dataset that declares no catalogue has its folds checked from its data,
    where the data is present."""
    import types

    from gesturebench import plugins
    from gesturebench.hookspecs import hookimpl
    from gesturebench.plugins import PluginHost
    from gesturebench_jigsaws.jigsaws import JigsawsDataset
    from gesturebench_jigsaws.synth import SynthParams, generate

    root = tmp_path / "tree"
    generate(root, SynthParams(users=2, tasks=("Suturing",), trials=1, min_seconds=3,
                               max_seconds=3, fps=5, width=32, height=24))

    @hookimpl
    def gesturebench_register_datasets(register: Any) -> None:
        register("plain-tree", JigsawsDataset, summary="a JIGSAWS tree, no catalogue")

    host = PluginHost()
    host.register(types.SimpleNamespace(
        gesturebench_register_datasets=gesturebench_register_datasets), name="plain_tree")
    plugins.reset(host)
    try:
        text = GOOD.replace("{name: synthetic, root: auto}",
                            f"{{name: plain-tree, root: '{root}'}}")
        assert main(["validate", str(write(tmp_path, text))]) == 0
        capsys.readouterr()
        assert main(["validate", str(write(tmp_path, text.replace("[B]", "[B, D]")))]) == 2
        err = capsys.readouterr().err
        assert ":3: folds[1]: unknown fold 'D'; known: B, C" in err, err
    finally:
        plugins.reset()


def test_a_root_that_cannot_be_opened_is_an_error_at_its_line(tmp_path, monkeypatch, capsys):
    """A run names the suite's ``root:`` line when the dataset will not open there; a
    dataset that can generate itself says how to write one."""
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    (tmp_path / "empty").mkdir()
    cases = [
        (GOOD.replace("root: auto", f"root: {tmp_path / 'none'}"),
         f":2: dataset.root: dataset 'synthetic': root {tmp_path / 'none'} does not exist; "
         f"`gesturebench data synth {tmp_path / 'none'} --dataset synthetic"),
        (GOOD.replace("name: synthetic, root: auto", f"name: jigsaws, root: {tmp_path / 'empty'}"),
         ":2: dataset.root: jigsaws: no task folder"),
        (GOOD.replace("    protocol: within-task",
                      f"    protocol: within-task\n    dataset: {{name: jigsaws, root: "
                      f"{tmp_path / 'gone'}}}"),
         f":7: experiments[0].dataset.root: dataset 'jigsaws': root {tmp_path / 'gone'} does "
         "not exist"),
    ]
    for text, message in cases:
        assert main(["run", str(write(tmp_path, text)), "--out", str(tmp_path / "run")]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and message in err, err
        assert not (tmp_path / "none").exists()
