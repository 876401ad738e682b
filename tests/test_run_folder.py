"""The run folder: one run at a time writes into it, a folder of other files is not one,
and its report says what became of it since."""

from __future__ import annotations

import subprocess
import sys

import pytest
from filelock import FileLock
from test_faults import cli, data_root, env, lines, manifest, write_suite  # noqa: F401

from gesturebench.run.folder import RUN_LOCK


def test_a_second_run_into_a_folder_being_written_is_refused(env, data_root, capsys):  # noqa: F811 - fixtures
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    (env / "run").mkdir()
    with FileLock(env / "run" / RUN_LOCK, timeout=0):  # as a run in progress holds it
        code, _, err = cli(capsys, "run", str(suite), "--out", "run")
        (line,) = lines(err)
        assert code == 2 and line == ("error: run: another gesturebench run is writing into "
                                      "this folder now; wait for it to end, or give another "
                                      "--out")
        assert sorted(p.name for p in (env / "run").iterdir()) == [RUN_LOCK]
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0  # released: it runs
    assert manifest(env / "run")["state"] == "finished"


def test_the_lock_is_held_by_a_live_run_in_another_process(env, data_root, capsys):  # noqa: F811 - fixtures
    """The lock is the kernel's (flock): another process sees it, and a killed holder's
    lock is gone with it."""
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    (env / "run").mkdir()
    code = (f"import sys, time; from filelock import FileLock; lock = FileLock({str(env / 'run' / RUN_LOCK)!r}); "
            "lock.acquire(); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        assert cli(capsys, "run", str(suite), "--out", "run")[0] == 2
    finally:
        holder.kill()
        holder.wait()
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0


def test_a_folder_of_other_files_is_not_a_run_folder(env, data_root, capsys):  # noqa: F811 - fixtures
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    (env / "notes").mkdir()
    (env / "notes" / "todo.txt").write_text("mine\n")
    code, _, err = cli(capsys, "run", str(suite), "--out", "notes")
    (line,) = lines(err)
    assert code == 2 and line == ("error: notes: holds todo.txt and is not a run folder (no "
                                  "manifest.json); give a new or empty --out")
    assert sorted(p.name for p in (env / "notes").iterdir()) == ["todo.txt"]
    # an empty folder, or one that a killed run left with no manifest yet, is a run's
    (env / "empty").mkdir()
    assert cli(capsys, "run", str(suite), "--out", "empty")[0] == 0
    (env / "left" / "logs").mkdir(parents=True)
    (env / "left" / "results").mkdir()
    assert cli(capsys, "run", str(suite), "--out", "left")[0] == 0


def test_a_run_refused_inside_the_lock_leaves_no_folder(env, data_root):  # noqa: F811 - fixtures
    """Refused after the lock was taken (here: an executor option no executor takes), the
    new folder goes, lock file and all."""
    from gesturebench.cache import Cache
    from gesturebench.errors import GestureBenchError
    from gesturebench.run import runner

    _, plan = runner.plan_suite(write_suite(env / "s.yaml", data_root, folds="[B]"))
    with pytest.raises(GestureBenchError, match="bogus"):
        runner.run_plan(plan, run_dir=env / "new" / "run", cache=Cache(env / "cache"),
                        executor_options={"bogus": 1})
    assert not (env / "new").exists()


def test_report_names_results_removed_after_the_run_finished(env, data_root, capsys):  # noqa: F811 - fixtures
    suite = write_suite(env / "s.yaml", data_root, folds="[B, C]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    gone = sorted((env / "run" / "results").rglob("result.json"))[0]
    gone.unlink()
    code, _, err = cli(capsys, "report", "run", "--format", "csv")
    assert code == 0
    assert f"1 of the 2 cells that the finished run wrote have no result file now (removed " \
           f"since?): {gone.relative_to(env / 'run')}" in " ".join(err.split())


def test_report_on_what_is_not_a_run_folder_says_what_it_is(env, data_root, capsys):  # noqa: F811 - fixtures
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    code, _, err = cli(capsys, "report", str(suite))
    assert code == 2 and lines(err) == [f"error: {suite}: a file, not a run folder (give the "
                                        "--out folder of `gesturebench run`)"]
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    (env / "run" / "manifest.json").unlink()
    (env / "run" / "manifest.json").mkdir()
    code, _, err = cli(capsys, "report", "run")
    assert code == 2 and lines(err) == ["error: run/manifest.json: not a file (a run writes its "
                                        "manifest there); remove it to report every result file"]


def test_an_unwritable_folder_is_named_not_the_probe_file(tmp_path, monkeypatch):
    """The probe file is ours: the error says which folder refused, and why."""
    import errno
    import tempfile

    from gesturebench.errors import GestureBenchError
    from gesturebench.faults import check_writable

    def refuse(dir: str, prefix: str) -> tuple[int, str]:
        raise OSError(errno.EROFS, "Read-only file system", f"{dir}/{prefix}x1y2")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(GestureBenchError) as err:
        check_writable(tmp_path / "out", "out folder")
    assert str(err.value) == f"out folder {tmp_path / 'out'} is not writable: read-only file system"
    with pytest.raises(GestureBenchError) as err:
        check_writable(tmp_path / "a" / "b", "--plots", create=False)
    assert str(err.value) == (f"--plots {tmp_path / 'a' / 'b'} is not writable (its nearest "
                              f"existing parent, {tmp_path}): read-only file system")
