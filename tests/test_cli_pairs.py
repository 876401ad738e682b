"""Every ``KEY=VALUE`` option of the command line: one error line for a malformed pair, and
values typed as a suite file types them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gesturebench.cli import build_parser, main
from gesturebench.suite_yaml import load_yaml_mapping

#: each command's KEY=VALUE flag, with the other arguments it needs to parse
COMMANDS = {
    "run --executor-option": ["run", "suite.yaml", "--executor-option"],
    "extract --option": ["extract", "--encoder", "e", "--dataset", "d", "--root", "r",
                         "--option"],
    "extract --dataset-option": ["extract", "--encoder", "e", "--dataset", "d", "--root", "r",
                                 "--dataset-option"],
    "data synth --set": ["data", "synth", "out", "--set"],
    "data inspect --set": ["data", "inspect", "--dataset", "d", "--root", "r", "--set"],
    "calibrate --encoder-option": ["calibrate", "--encoder-option"],
}
DEST = {"run --executor-option": "executor_option", "extract --option": "option",
        "extract --dataset-option": "dataset_option", "data synth --set": "options",
        "data inspect --set": "options", "calibrate --encoder-option": "encoder_option"}


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("pair", ["bogus", "=1"])
def test_a_malformed_pair_is_one_line_and_exit_2(command: str, pair: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    err = _fails([*COMMANDS[command], pair], capsys)
    flag = command.split()[-1]
    assert f"argument {flag}: expected KEY=VALUE, got {pair!r}" in err


@pytest.mark.parametrize("command", COMMANDS)
def test_a_value_that_is_not_yaml_names_its_key(command: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    err = _fails([*COMMANDS[command], "tasks=[Suturing"], capsys)
    assert "tasks=[Suturing: not a YAML value" in err


@pytest.mark.parametrize("command", COMMANDS)
def test_values_are_typed_as_a_suite_types_them(command: str, tmp_path: Path) -> None:
    values = {"n": "2", "rate": "0.5", "flag": "true", "quiet": "no", "tasks": "[Suturing, Knot]",
              "day": "2024-01-01", "name": "tiny", "nothing": "", "quoted": "'3'",
              "nested": "{a: 1}"}
    argv = list(COMMANDS[command][:-1])
    for key, value in values.items():
        argv += [COMMANDS[command][-1], f"{key}={value}"]
    argv += [COMMANDS[command][-1], " n =3"]  # the key is stripped; the last value wins
    parsed = getattr(build_parser().parse_args(argv), DEST[command])
    suite = tmp_path / "s.yaml"
    suite.write_text("".join(f"{k}: {v}\n" for k, v in values.items()))
    as_in_a_suite, _ = load_yaml_mapping(suite)
    assert parsed == {**as_in_a_suite, "n": 3}
    assert parsed == {"n": 3, "rate": 0.5, "flag": True, "quiet": False,
                      "tasks": ["Suturing", "Knot"], "day": "2024-01-01", "name": "tiny",
                      "nothing": None, "quoted": "3", "nested": {"a": 1}}


def test_no_pair_given_is_an_empty_dict() -> None:
    args = build_parser().parse_args(["data", "synth", "out"])
    assert args.options == {}
    again = build_parser().parse_args(["data", "synth", "out", "--set", "a=1"])
    assert again.options == {"a": 1} and args.options == {}  # no dict shared between parses


def test_typed_values_reach_the_plugin(tmp_path: Path) -> None:
    """``data synth --set``: the values arrive typed (``tasks`` as the text ``[Knot_Tying]``
    would be refused as an unknown task)."""
    out = tmp_path / "synth"
    sets = ["users=2", "tasks=[Knot_Tying]", "trials=1", "min_seconds=4", "max_seconds=4.5",
            "width=48", "height=36"]
    assert main(["data", "synth", str(out), "--quiet", *(a for s in sets for a in ("--set", s))]) \
        == 0
    params = json.loads((out / "synthetic.json").read_text())["params"]
    assert (params["users"], params["tasks"], params["max_seconds"]) == (2, ["Knot_Tying"], 4.5)
