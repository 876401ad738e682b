"""A typo anywhere on the command line is one line, exit 2, with the closest right word."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_report_figures import write_run

from gesturebench.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(tmp_path_factory.mktemp("typos") / "run")


def typo_line(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    with pytest.raises(SystemExit) as exit_:
        code = main([*args])
        raise SystemExit(code)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert exit_.value.code == 2 and len(err) == 1, err
    return err[0]


@pytest.mark.parametrize(("args", "hint"), [
    (["run", "suites/demo.yaml", "--dryrun"], "(did you mean '--dry-run'?)"),
    (["run", "suites/demo.yaml", "--dry-run", "--onyl", "x"], "(did you mean '--only'?)"),
    (["report", "RUN", "--tabel", "1"], "(did you mean '--table'?)"),
    (["data", "synth", "out", "--sett", "users=1"], "(did you mean '--set'?)"),
    (["doctor", "--device", "cdua"], "(did you mean 'cuda'?)"),
    (["report", "RUN", "--table", "enc-"], "(did you mean 'enc'?)"),
    (["data", "inspect", "--dataset", "jigsaws", "--root", "ROOT", "--scheme", "louoo"],
     "(did you mean 'louo'?)"),
    (["extract", "--encoder", "clip-vit-b16", "--option", "preset=tiny", "--weights",
      "random", "--dataset", "jigsaws", "--root", "ROOT", "--task", "Suturng"],
     "(did you mean 'Suturing'?)"),
])
def test_a_typo_gets_the_closest_word(capsys, monkeypatch, tmp_path, run_dir, tiny_jigsaws_root,
                                      args, hint):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    args = [str(run_dir) if a == "RUN" else str(tiny_jigsaws_root) if a == "ROOT" else a
            for a in args]
    assert hint in typo_line(capsys, *args)


def test_debug_is_taken_by_nested_commands(tmp_path, capsys):
    assert main(["data", "synth", str(tmp_path / "gen"), "--debug", "--quiet", "--set",
                 "users=1", "--set", "tasks=[Suturing]", "--set", "trials=1", "--set",
                 "min_seconds=2", "--set", "max_seconds=3"]) == 0


@pytest.mark.parametrize(("args", "message"), [
    (["cache", "ls", "--json"], "error: --json goes with cache explain, not cache ls"),
    (["cache", "gc", "--suite", "s.yaml"], "error: --suite goes with cache explain, not cache gc"),
    (["plugins", "--json", "--markdown"], "not allowed with argument --json"),
    (["run", "suites/demo.yaml", "--only", ""], "error: --only '' is an empty pattern"),
    (["extract", "--encoder", "clip-vit-b16", "--dataset", "synthetic", "--root", "auto",
      "--format", "mstcn"], "error: --format goes with --export DIR"),
])
def test_an_option_that_would_be_ignored_is_refused(capsys, monkeypatch, tmp_path, args,
                                                     message):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    assert message in typo_line(capsys, *args)
    assert not (tmp_path / "cache").exists()
