"""Suite loading: schema, file:line errors, env vars, grids, and `gesturebench validate`."""

from __future__ import annotations

import os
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


@pytest.mark.parametrize(("argv", "hint"), [
    (["rnu", "x.yaml"], "(did you mean 'run'?)"),
    (["report", "runs/x", "--format", "tex"], "(did you mean 'latex'?)"),
    (["cache", "lss"], "(did you mean 'ls'?)"),
])
def test_a_misspelt_choice_on_the_command_line_gets_did_you_mean(capsys, argv, hint):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and len(err.splitlines()) == 1
    assert "invalid choice" in err and err.endswith(hint), err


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


@pytest.mark.parametrize("value", ["${GB_X:auto}", "${GB_X:=auto}", "${ GB_X }", "${GB_X",
                                   "/data/${GB_X", "${GB_A:-${GB_B:-auto}}", "$${GB_X"])
def test_a_variable_written_otherwise_is_an_error_at_its_line(tmp_path, monkeypatch, value):
    """Shell forms this does not read (``:=``, spaces, nesting, an unclosed brace) would be
    kept as literal text and planned as a folder name: they fail at their line instead."""
    monkeypatch.setenv("GB_X", "/data/J")
    text = GOOD.replace("{name: synthetic, root: auto}", f'{{name: jigsaws, root: "{value}"}}')
    with pytest.raises(SuiteError, match=r":2: dataset.root: .* is not a variable this reads: "
                                         r"write \$\{VAR\} or \$\{VAR:-default\}"):
        load_suite(write(tmp_path, text), strict_env=False)


def test_an_unquoted_variable_in_a_flow_mapping_gets_a_hint(tmp_path):
    text = GOOD.replace("{name: synthetic, root: auto}", "{name: jigsaws, root: ${GB_X:-auto}}")
    with pytest.raises(SuiteError, match=r':2: invalid YAML: .*; inside \{ \} a \$\{VAR\} '
                                         r'value is quoted: root: "\$\{VAR\}"'):
        load_suite(write(tmp_path, text))


def test_an_empty_root_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("GB_X", raising=False)
    text = GOOD.replace("{name: synthetic, root: auto}", '{name: jigsaws, root: "${GB_X:-}"}')
    assert main(["run", str(write(tmp_path, text)), "--out", str(tmp_path / "run")]) == 2
    assert "root is empty (a variable set to nothing, or a ${VAR:-} default?)" in \
        capsys.readouterr().err


@pytest.mark.parametrize(("old", "new", "message"), [
    ("folds: [B]", "folds: al", r":3: folds: Input should be 'all' \(did you mean 'all'\?\)"),
    ("folds: [B]", "folds: [B]\ndevice: CPU", r":4: device: .* \(did you mean 'cpu'\?\)"),
    ("folds: [B]", "folds: [B]\nextract: {precision: bf61}",
     r":4: extract.precision: .* \(did you mean 'bf16'\?\)"),
    ("label_text: [description, index]", "label_text: [descriptions, index]",
     r"label_text: Input should be 'description' or 'index' \(did you mean 'description'\?\)"),
    ("{name: synthetic, root: auto}", "{nmae: synthetic, root: auto}",
     r":2: dataset.name: missing required key 'name' \('nmae' is given: a misspelling\?\)"),
    ("encoders: [bridge-prompt-vit-b16]", "encoders: [{nme: bridge-prompt-vit-b16}]",
     r":10: experiments\[1\].encoders\[0\]: an encoder needs a name .* \('nme' is given: a "
     r"misspelling\?\)"),
])
def test_a_misspelt_value_or_name_key_gets_the_closest(tmp_path, old, new, message):
    with pytest.raises(SuiteError, match=message):
        load_suite(write(tmp_path, GOOD.replace(old, new, 1)))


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


@pytest.mark.parametrize(("old", "new", "message"), [
    ("folds: [B]", "folds: []", r":3: folds: no fold listed"),
    ("folds: [B]", "folds: [B]\nseeds: []", r":4: seeds: no seed listed"),
    ("root: auto}", "root: auto, tasks: []}", r":2: dataset.tasks: no task listed"),
    ("gestures: [none, G1-G5]", "gestures: []",
     r":11: experiments\[1\].grid: no gestures value listed"),
    ("folds: [B]", "folds: [B]\nseeds: [0, -1]",
     r":4: seeds\[1\]: Input should be greater than or equal to 0"),
    ("folds: [B]", "folds: [B]\nseeds: [true]", r":4: seeds\[0\]: Input should be a valid int"),
    ("folds: [B]", "folds: [B]\nseeds: ['1']", r":4: seeds\[0\]: Input should be a valid int"),
    ("root: auto}", "root: auto, min_seconds: 30, max_seconds: 10}",
     r":2: dataset: dataset 'synthetic' options: min_seconds \(30\) is over max_seconds"),
    # what the generator cannot make fails at the suite's line, not when data is generated
    ("root: auto}", "root: auto, tasks: [Knot-Tying]}",
     r":2: dataset: .*unknown task 'Knot-Tying' \(did you mean 'Knot_Tying'\?\)"),
    ("root: auto}", "root: auto, extra_tasks: [Needle_Pasing]}", r"unknown task 'Needle_Pasing'"),
    ("root: auto}", "root: auto, users: 26}", r"users must be 1..25, got 26"),
    ("root: auto}", "root: auto, codec: mjpg}", r"codec must be one of MJPG, XVID"),
    ("root: auto}", "root: auto, fps: 500}", r"fps must be 1..120"),
    ("{name: synthetic, root: auto}", "{name: jigsaws, root: /x, tasks: [Suturng]}",
     r":2: dataset.tasks: dataset 'jigsaws' option tasks: unknown task 'Suturng' \(did you "
     r"mean 'Suturing'\?\)"),
])
def test_a_list_that_runs_nothing_or_a_bad_seed_is_an_error_at_its_line(tmp_path, old, new,
                                                                        message):
    p = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(SuiteError, match=message):
        load_suite(p)


@pytest.mark.parametrize(("old", "new", "message"), [
    # an entry given as a mapping is not also told that it is no string
    ("{name: clip-rn50, weights: random}", "{name: clip-rn50, label: ''}",
     r":7: experiments\[0\].encoders\[1\].label: an empty label"),
    # an option of two forms says both, in one line
    ("    protocol: within-task", "    protocol: within-task\n    options: {tuning_tasks: al}",
     r":7: experiments\[0\].options.tuning_tasks: protocol 'within-task' option tuning_tasks: "
     r"Input should be 'all' or 'target' \(did you mean 'all'\?\); or Input should be a "
     r"valid list"),
    # the suite's own keys alike
    ("folds: [B]", "folds: B", r":3: folds: Input should be 'all'; or Input should be a valid "
                               r"list"),
])
def test_one_line_per_mistake_where_a_value_may_take_two_forms(tmp_path, old, new, message):
    with pytest.raises(SuiteError) as err:
        load_suite(write(tmp_path, GOOD.replace(old, new)))
    lines = str(err.value).splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), lines


def test_top_level_x_keys_hold_anchors_and_are_ignored(tmp_path):
    text = ('x-tiny: &tiny {weights: random, preset: tiny}\nx-unused: "${GB_NEVER_SET}"\n'
            + GOOD.replace("{name: clip-rn50, weights: random}", "{name: clip-rn50, <<: *tiny}"))
    suite = load_suite(write(tmp_path, text))
    entry = suite.config.experiments[0].encoders[1]
    assert entry.options == {"weights": "random", "preset": "tiny"}
    with pytest.raises(SuiteError, match=r":1: y-tiny: unknown key 'y-tiny'"):
        load_suite(write(tmp_path, text.replace("x-tiny", "y-tiny")))


def test_table_may_be_written_as_a_number(tmp_path):
    suite = load_suite(write(tmp_path, GOOD.replace("    protocol: within-task",
                                                    "    protocol: within-task\n    table: 1")))
    assert suite.config.experiments[0].table == "1"


@pytest.mark.parametrize("encoders", [
    "[clip-vit-b16, clip-vit-b16]", "[clip-vit-b16, {name: clip-vit-b16}]",
    "[{name: clip-rn50, weights: random}, clip-vit-b16, {weights: random, name: clip-rn50}]",
])
def test_an_encoder_entry_listed_twice_is_an_error(tmp_path, encoders):
    p = write(tmp_path, GOOD.replace("[clip-vit-b16, {name: clip-rn50, weights: random}]",
                                     encoders))
    with pytest.raises(SuiteError, match=r":7: experiments\[0\].encoders: encoders\[\d\] "
                                         r"repeats encoders\[0\], options and label alike"):
        load_suite(p)
    # other options, or another label, make another row
    load_suite(write(tmp_path, GOOD.replace("{name: clip-rn50, weights: random}]",
                                            "{name: clip-rn50, weights: random}, "
                                            "{name: clip-rn50, weights: random, seed: 1}]")))


def test_a_suite_without_experiments_is_an_error(tmp_path):
    p = write(tmp_path, "name: t\ndataset: {name: synthetic}\nexperiments: []\n")
    with pytest.raises(SuiteError, match=r":3: experiments: no experiment listed"):
        load_suite(p)


@pytest.mark.parametrize(("encoder", "message"), [
    ("{name: clip-vit-b16, weights: openia}",
     r":7: experiments\[0\].encoders\[1\].weights: .*unknown weights 'openia' \(did you mean "
     r"'openai'\?\)"),
    ("{name: clip-rn50, weights: actionclip-k400}",  # a ViT-B/16 checkpoint only
     r"unknown weights 'actionclip-k400'; use random, a file path, or one of the tags: openai, "),
    ("{name: bridge-prompt-rn50, weights: randon}", r"unknown weights 'randon' \(did you mean "
     r"'random'\?\)"),
    ("{name: i3d-r50, weights: kinetics-400}", r"did you mean 'kinetics400'\?"),
    ("{name: i3d-inception, weights: rgb_imagenet}", r"did you mean 'rgb-imagenet'\?"),
    ("{name: r3d-50, weights: kinetics400}",
     r"unknown weights 'kinetics400'; use random or a file path \(no weights tags\)"),
    # a preset is a small random model: the default tag cannot be loaded into it
    ("{name: clip-vit-b16, preset: tiny}",
     r":7: experiments\[0\].encoders\[1\]: encoder 'clip-vit-b16' options: preset 'tiny' has "
     r"no pretrained weights, and weights is 'openai'"),
    ("{name: bridge-prompt-vit-b16, preset: tiny, weights: actionclip-k400}",
     r"preset 'tiny' has no pretrained weights"),
    ("{name: resnet3d, preset: tiny}", r"weights is 'kinetics400'"),
    ("{name: i3d-inception, preset: tiny}", r"weights is 'rgb-imagenet'"),
])
def test_weights_that_cannot_be_loaded_are_an_error_at_their_line(tmp_path, encoder, message):
    p = write(tmp_path, GOOD.replace("{name: clip-rn50, weights: random}", encoder))
    with pytest.raises(SuiteError, match=message):
        load_suite(p)


@pytest.mark.parametrize("encoder", [
    "{name: clip-rn50, weights: yfcc15m}",  # open_clip's own tag, looked up in open_clip
    "{name: clip-vit-b16, weights: actionclip-k400}", "{name: i3d-r50, weights: kinetics400}",
    "{name: clip-rn50, preset: tiny, weights: random}", "{name: r3d-50, weights: ./any.pt}",
])
def test_weights_that_can_be_loaded_pass(tmp_path, encoder):
    load_suite(write(tmp_path, GOOD.replace("{name: clip-rn50, weights: random}", encoder)))


def validate_notes(suite: Path, home: Path) -> list[str]:
    """``validate``'s notes in a fresh process whose weights caches are all under ``home``
    (ours, torch.hub's, Hugging Face's), checking that it imported neither torch nor
    open_clip."""
    env = {**os.environ, "GESTUREBENCH_WEIGHTS": str(home / "weights"),
           "TORCH_HOME": str(home / "torch"), "HF_HUB_CACHE": str(home / "hf")}
    code = ("import sys; from gesturebench.cli import main; rc = main(['validate', sys.argv[1]]);"
            "print('HEAVY', [m for m in ('torch', 'open_clip') if m in sys.modules]); "
            "sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code, str(suite)], capture_output=True,
                          text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "HEAVY []" in proc.stdout
    return [line for line in proc.stdout.splitlines() if line.startswith("note:")]


def test_validate_names_missing_weights_files_and_imports_no_torch(tmp_path):
    """The notes come from what the plugins declare, so validating stays light."""
    p = write(tmp_path, GOOD.replace(
        "{name: clip-rn50, weights: random}",
        f"{{name: i3d-r50, weights: {tmp_path / 'k400.pyth'}}}, "
        f"{{name: r3d-50, weights: {tmp_path / 'r3d.pth'}}}"))
    (tmp_path / "r3d.pth").write_bytes(b"present")
    vit = tmp_path / "weights" / "open_clip" / "ViT-B-16-openai.safetensors"
    # clip-vit-b16 (line 7) and bridge-prompt-vit-b16 (line 10) read one file: one note
    assert validate_notes(p, tmp_path) == [
        "note: CLIP ViT-B-16 weights 'openai', from https://huggingface.co/timm/"
        f"vit_base_patch16_clip_224.openai/resolve/main/open_clip_model.safetensors: {vit} is "
        f"not on this machine ({p}:7); `run` will need it",
        f"note: video ResNet weights: {tmp_path / 'k400.pyth'} is not on this machine ({p}:7); "
        "`run` will need it"]


def put_in_hf_cache(hf: Path, repo: str, name: str) -> None:
    """A file as huggingface_hub's cache holds a download (refs/main → a snapshot)."""
    folder = hf / f"models--{repo.replace('/', '--')}"
    (folder / "refs").mkdir(parents=True)
    (folder / "refs" / "main").write_text("0" * 40)
    (folder / "snapshots" / ("0" * 40)).mkdir(parents=True)
    (folder / "snapshots" / ("0" * 40) / name).write_bytes(b"weights")


@pytest.mark.parametrize(("encoder", "place", "missing"), [
    ("clip-rn50", "weights/open_clip/RN50-openai.pt", "weights/open_clip/RN50-openai.safetensors"),
    ("bridge-prompt-rn50", "hf:timm/resnet50_clip.openai/open_clip_model.safetensors",
     "weights/open_clip/RN50-openai.safetensors"),
    ("{name: clip-vit-b16, weights: openai}",
     "hf:timm/vit_base_patch16_clip_224.openai/open_clip_pytorch_model.bin",
     "weights/open_clip/ViT-B-16-openai.safetensors"),
    ("i3d-r50", "torch/hub/checkpoints/I3D_8x8_R50.pyth", "torch/hub/checkpoints/I3D_8x8_R50.pyth"),
    ("{name: resnet3d, weights: kinetics400}", "torch/hub/checkpoints/SLOW_8x8_R50.pyth",
     "torch/hub/checkpoints/SLOW_8x8_R50.pyth"),
])
def test_validate_looks_for_tagged_weights_where_a_run_does(tmp_path, encoder, place, missing):
    """A tag's file is noted missing at the place the offline error names, and not noted
    where a run would find it: put there by hand, or in the Hugging Face or torch.hub cache."""
    text = textwrap.dedent(f"""\
        name: t
        dataset: {{name: synthetic, root: auto}}
        folds: [B]
        experiments:
          - {{name: enc, protocol: within-task, encoders: [{encoder}]}}
        """)
    p = write(tmp_path, text)
    notes = validate_notes(p, tmp_path)
    assert len(notes) == 1 and f"{tmp_path / missing} is not on this machine ({p}:5)" in notes[0]
    if place.startswith("hf:"):
        repo, _, name = place[3:].rpartition("/")
        put_in_hf_cache(tmp_path / "hf", repo, name)
    else:
        (tmp_path / place).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / place).write_bytes(b"weights")
    assert validate_notes(p, tmp_path) == []


def test_torch_free_weights_places_agree_with_the_libraries(monkeypatch, tmp_path):
    """validate finds tagged weights without torch or open_clip, from copies of what those
    libraries say: open_clip's Hugging Face locations, torch.hub's folder."""
    import open_clip
    import torch.hub

    from gesturebench_clip.models import HUB_LOCATIONS
    from gesturebench_pytorchvideo.models import torch_hub_dir

    for (arch, tag), hub in HUB_LOCATIONS.items():
        assert open_clip.get_pretrained_cfg(arch, tag)["hf_hub"] == hub
    for env in ({}, {"XDG_CACHE_HOME": str(tmp_path / "xdg")},
                {"XDG_CACHE_HOME": str(tmp_path / "xdg"), "TORCH_HOME": str(tmp_path / "th")},
                {"TORCH_HOME": "~/th"}):
        for name in ("XDG_CACHE_HOME", "TORCH_HOME"):
            monkeypatch.delenv(name, raising=False)
        for name, value in env.items():
            monkeypatch.setenv(name, value)
        assert torch_hub_dir() == Path(torch.hub.get_dir()), env


@pytest.mark.parametrize(("dataset", "folds", "message"), [
    ("{name: synthetic, root: auto, users: 3}", "[B, F]",
     r":3: folds\[1\]: unknown fold 'F'; known: B, C, D"),
    ("{name: synthetic, root: auto}", "[B, Z]",
     r":3: folds\[1\]: unknown fold 'Z'; known: B, C, D, E, F, G, H, I"),
    ("{name: synthetic, root: auto, users: 1}", "[B]", r":3: folds\[0\]: unknown fold 'B'"),
    ("{name: synthetic, root: auto, users: 3}", "[b]",  # a name in another case is closest
     r":3: folds\[0\]: unknown fold 'b' \(did you mean 'B'\?\); known: B, C, D"),
])
def test_validate_checks_synthetic_folds_without_generating_the_data(
        tmp_path, monkeypatch, capsys, dataset, folds, message):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    text = GOOD.replace("{name: synthetic, root: auto}", dataset).replace("[B]", folds, 1)
    assert main(["validate", str(write(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not (tmp_path / "cache").exists()  # the generator's options answered


@pytest.mark.parametrize(("old", "new", "message"), [
    ("gestures: [none, G1-G5]", "gestures: [none, G1-G50]",
     r":8: experiments\[1\]: zero-shot: gestures 'G1-G50' names G16, G17, G18, ... \(35 in "
     r"all\), outside this dataset's gestures"),
    ("    protocol: zero-shot", "    protocol: zero-shot\n    options: {tuning_tasks: "
     "[Suturng]}", r":8: experiments\[1\]: tuning_tasks: no task 'Suturng' in the dataset "
     r"\(did you mean 'Suturing'\?\)"),
])
def test_validate_plans_each_condition_on_the_catalogue(tmp_path, monkeypatch, capsys, old,
                                                        new, message):
    """What the protocol refuses in `run` fails `validate` too, with no data made and no
    encoder built."""
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    assert main(["validate", str(write(tmp_path, GOOD.replace(old, new)))]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not (tmp_path / "cache").exists()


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


def test_an_only_pattern_that_matches_no_cell_names_the_experiments(tmp_path, monkeypatch,
                                                                    capsys):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    tiny = "{name: clip-rn50, weights: random, preset: tiny}"  # planned in a second or two
    text = (GOOD.replace("[clip-vit-b16, {name: clip-rn50, weights: random}]", f"[{tiny}]")
            .replace("[bridge-prompt-vit-b16]", f"[{tiny}]")
            .replace("root: auto}", "root: auto, tasks: [Suturing], users: 2, trials: 1, "
                                    "min_seconds: 3, max_seconds: 4}"))
    code = main(["run", str(write(tmp_path, text)), "--dry-run", "--only", "ecn"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "--only 'ecn' matches no cell (did you mean 'enc*'?)" in err
    assert err.endswith("(experiments: enc, zs)")
