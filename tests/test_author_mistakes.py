"""The five mistakes plugin authors commonly make, through the real CLI: a bad factory string,
an import error in the plugin, a missing abstract method, a misspelt hook and a wrong option.

Each gives one line that names the plugin, never a traceback, and the suite's other cells still
run. The plugins (``tests/plugins_fixtures/gbfix_mistakes.py``) are registered in-process on a
host that also loads the installed entry points (the built-in protocol and executor).
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from gesturebench import plugins
from gesturebench.cli import main
from gesturebench.plugins import PluginHost

FIXTURES = Path(__file__).parent / "plugins_fixtures"
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))

import gbfix_mistakes as mistakes  # noqa: E402 - needs FIXTURES on sys.path

PLUGINS = {"good": mistakes.Good, "bad_factory": mistakes.BadFactory,
           "import_fails": mistakes.ImportFails, "abstract": mistakes.Abstract,
           "misspelt_hook": mistakes.MisspeltHook, "wrong_option": mistakes.WrongOption}


@pytest.fixture(scope="module")
def host() -> Iterator[PluginHost]:
    """The installed plugins plus the fixture plugins, as the process-wide host."""
    new = PluginHost()
    for name, plugin in PLUGINS.items():
        new.register(plugin, name=name)
    plugins.reset(new)
    yield new
    plugins.reset()


@dataclass
class Outcome:
    code: int
    out: str  #: stdout and stderr together
    results: dict[str, dict[str, Any]]  #: result.json documents by cell name

    @property
    def lines(self) -> list[str]:
        return self.out.splitlines()


def cli(*argv: str) -> tuple[int, str]:
    """``gesturebench ARGV`` in this process; its exit code and everything it printed."""
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("COLUMNS", "2000")  # rich wraps at the terminal width; one line is one line
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            code = main(list(argv))
    return code, out.getvalue()


# Cell names below are experiment/encoder/task/fold/seed, as the runner writes them.
SUITE = """\
name: mistakes
dataset: {{name: jigsaws, root: {root}, tasks: [Suturing]}}
folds: [B]
head: {{name: good-head}}
experiments:
  - name: encoders
    protocol: within-task
    encoders:
      - good-encoder
      - dotted-factory
      - misspelt-factory
      - import-error
      - no-config
      - {{name: picky, bins: 2}}
  - name: abstract-head
    protocol: within-task
    head: {{name: no-load}}
    encoders: [good-encoder]
  - name: picky-head
    protocol: within-task
    head: {{name: picky-head, jitter: -1.0}}
    encoders: [good-encoder]
"""


@pytest.fixture(scope="module")
def outcome(host: PluginHost, tiny_jigsaws_root: Path,
            tmp_path_factory: pytest.TempPathFactory) -> Outcome:
    """One run of a suite with every cell-level mistake in it, and one good cell."""
    tmp = tmp_path_factory.mktemp("mistakes")
    suite = tmp / "suite.yaml"
    suite.write_text(SUITE.format(root=tiny_jigsaws_root))
    code, out = cli("run", str(suite), "--out", str(tmp / "run"), "--cache", str(tmp / "cache"),
                    "--no-progress")
    results = {}
    for path in (tmp / "run" / "results").rglob("result.json"):
        doc = json.loads(path.read_text())
        cell = doc["cell"]
        results[f"{cell['experiment']}/{cell['encoder']}"] = doc
    return Outcome(code, out, results)


def _failure(outcome: Outcome, cell: str) -> str:
    """The cell's one-line error, which the run also printed on a line of its own."""
    doc = outcome.results[cell]
    assert doc["status"] == "failed"
    error = doc["error"]
    assert "\n" not in error
    assert [line for line in outcome.lines if line.endswith(error)], (
        f"the run did not print the error of {cell} on one line:\n{outcome.out}")
    return error


def test_the_good_cells_still_run(outcome: Outcome) -> None:
    assert outcome.code == 1  # some cells failed, and the run went on
    good = outcome.results["encoders/good-encoder"]
    assert good["status"] == "ok"
    assert good["metrics"]["pooled"]["acc"] is not None
    assert len(outcome.results) == 8
    assert [c for c, d in outcome.results.items() if d["status"] == "ok"] == [
        "encoders/good-encoder"]


def test_no_mistake_prints_a_traceback(outcome: Outcome) -> None:
    assert "Traceback" not in outcome.out
    assert 'File "' not in outcome.out


def test_a_bad_factory_string(outcome: Outcome) -> None:
    dotted = _failure(outcome, "encoders/dotted-factory")
    assert dotted.startswith("plugin 'bad_factory': encoder 'dotted-factory': cannot load "
                             "factory 'gbfix_objects.FixtureEncoder': ModuleNotFoundError: ")
    misspelt = _failure(outcome, "encoders/misspelt-factory")
    assert misspelt.startswith("plugin 'bad_factory': encoder 'misspelt-factory': cannot load "
                               "factory 'gbfix_objects:FixtureEncodr': AttributeError: ")
    assert "'FixtureEncodr'" in misspelt


def test_an_import_error_in_the_plugin(outcome: Outcome) -> None:
    error = _failure(outcome, "encoders/import-error")
    assert error.startswith("plugin 'import_fails': encoder 'import-error': cannot load "
                            "factory 'gbfix_import_error:BrokenEncoder': ImportError: cannot "
                            "import name 'Encodr' from 'gesturebench.interfaces'")


def test_a_missing_abstract_method(outcome: Outcome) -> None:
    assert _failure(outcome, "encoders/no-config") == (
        "plugin 'abstract': encoder 'no-config': NoConfigEncoder does not implement config")
    assert _failure(outcome, "abstract-head/good-encoder") == (
        "plugin 'abstract': head 'no-load': NoLoadHead does not implement load")


def test_a_bad_option_value_caught_only_when_the_object_is_built(outcome: Outcome) -> None:
    assert _failure(outcome, "encoders/picky") == (
        "plugin 'wrong_option': encoder 'picky': bins must be between 3 and 8, got 2")
    assert _failure(outcome, "picky-head/good-encoder") == (
        "plugin 'wrong_option': head 'picky-head': jitter must be >= 0, got -1.0")


# --------------------------------------------------------------------------------------------
# Caught before any work
# --------------------------------------------------------------------------------------------


def test_a_misspelt_hook_is_listed_as_registering_nothing(host: PluginHost,
                                                         tiny_jigsaws_root: Path,
                                                         tmp_path: Path) -> None:
    problem = ("registers nothing: it defines gesturebench_register_encoder (did you mean "
               "'gesturebench_register_encoders'?), which is no gesturebench hook")
    code, out = cli("plugins")
    assert code == 0
    rows = [line for line in out.splitlines() if " misspelt_hook " in line]
    assert len(rows) == 1 and problem in rows[0], out
    code, out = cli("plugins", "--json")
    listed = {p["name"]: p for p in json.loads(out)["plugins"]}
    assert listed["misspelt_hook"]["problem"] == problem
    assert listed["good"]["problem"] is None
    assert "never-registered" not in {e["name"] for e in json.loads(out)["encoders"]}
    # A suite naming what it meant to register fails validate in one line, before any work.
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE.format(root=tiny_jigsaws_root).replace("- no-config",
                                                                  "- never-registered"))
    code, out = cli("validate", str(suite))
    assert code == 2 and len(out.splitlines()) == 1
    assert "unknown encoder 'never-registered'" in out


def test_an_unknown_option_fails_validate_at_its_line(host: PluginHost, tiny_jigsaws_root: Path,
                                                      tmp_path: Path) -> None:
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE.format(root=tiny_jigsaws_root).replace(
        "{name: picky, bins: 2}", "{name: picky, binz: 4}"))
    line = SUITE.splitlines().index("      - {{name: picky, bins: 2}}") + 1
    code, out = cli("validate", str(suite))
    assert code == 2
    assert out.splitlines() == [
        f"error: {suite}:{line}: experiments[0].encoders[5].binz: unknown encoder 'picky' "
        "option 'binz' (did you mean 'bins'?) (plugin 'wrong_option'); known: bins, dim, input_size"]
    code, out = cli("run", str(suite), "--out", str(tmp_path / "run"), "--cache",
                    str(tmp_path / "cache"), "--no-progress")
    assert code == 2 and len(out.splitlines()) == 1 and "'binz'" in out
    assert not (tmp_path / "run").exists()  # refused before any work
