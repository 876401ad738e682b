"""Faults and hostile input, one test per class, through the real CLI where a user would meet
them: a failing stage keeps its traceback, damaged cache entries and checkpoints are found and
recomputed, suite values never lead a write outside the run folder, alias bombs are refused,
unexpected exceptions are one line with the right exit code (``--debug`` or not), runs with
nothing to run and unwritable folders fail before any work, permission errors say so, stage
locks are released by a killed process, and generated data stays marked synthetic."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gesturebench import create_dataset, plugins
from gesturebench.cache import (
    MANIFEST,
    Cache,
    content_key,
    load_checkpoint,
    verify_cache,
    write_checkpoint,
)
from gesturebench.cli import main
from gesturebench.errors import GestureBenchWarning
from gesturebench.plugins import PluginHost
from gesturebench.stages.guard import StageGuard, is_generated
from gesturebench.testing import make_tiny_jigsaws

FIXTURES = Path(__file__).parent / "plugins_fixtures"
if str(FIXTURES) not in sys.path:
    sys.path.insert(0, str(FIXTURES))

import gbfix_faults  # noqa: E402 - needs FIXTURES on sys.path

OBJECTS = FIXTURES / "gbfix_faults_objects.py"


def marked_line(marker: str) -> int:
    """The line of ``gbfix_faults_objects.py`` that carries ``marker`` (the raising line)."""
    lines = OBJECTS.read_text().splitlines()
    return next(i for i, text in enumerate(lines, 1) if marker in text)


@pytest.fixture(scope="module")
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generated data in the JIGSAWS layout, read below by the ``jigsaws`` loader."""
    return make_tiny_jigsaws(tmp_path_factory.mktemp("faults") / "JIGSAWS")


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A fresh cache and log folder, the work folder as cwd, the fault plugin installed."""
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("GESTUREBENCH_LOG_DIR", str(tmp_path / "cli-logs"))
    monkeypatch.setenv("GESTUREBENCH_NO_PROGRESS", "1")
    monkeypatch.delenv("GESTUREBENCH_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)
    host = PluginHost()
    host.register(gbfix_faults, "faultfix")
    plugins.reset(host)
    yield tmp_path
    plugins.reset()


def write_suite(path: Path, root: Path, *, head: str = "{name: fault-head}",
                folds: str = "[B, C]", encoders: str = "[fault-encoder]", extra: str = "",
                name: str = "faults", dataset: str | None = None) -> Path:
    dataset = dataset or f"{{name: jigsaws, root: '{root}', tasks: [Suturing]}}"
    path.write_text(f"name: {name}\ndataset: {dataset}\nfolds: {folds}\nhead: {head}\n"
                    f"extract: {{workers: 1}}\n{extra}experiments:\n  - name: e\n"
                    f"    protocol: within-task\n    encoders: {encoders}\n")
    return path


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main([*args])
    out = capsys.readouterr()
    return code, out.out, out.err


def manifest(run: Path) -> dict:
    return json.loads((run / "manifest.json").read_text())


def lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


# ---- failures keep their story ----------------------------------------------------------------


def test_failed_stage_logs_its_traceback_and_the_summary_names_it(env, data_root, capsys):
    suite = write_suite(env / "s.yaml", data_root, head="{name: fault-head, fail: fit}")
    code, out, _ = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 1
    logs = manifest(env / "run")["logs"]
    assert len(logs) == 2  # one failed fit per fold
    for log in logs.values():
        text = (env / "run" / log).read_text()
        # the full traceback, down to the line of the plugin that raised
        assert f'gbfix_faults_objects.py", line {marked_line("FAULT-LINE")}, in fit' in text
        assert "RuntimeError: the head blew up" in text and "# plugin: faultfix" in text
        assert log.startswith("logs/") and log.endswith(".log")
        assert f"run/{log}" in out  # the summary points at it
    assert "plugin faultfix" in out and "RuntimeError: the head blew up" in out
    failed = [json.loads(p.read_text()) for p in (env / "run" / "results").rglob("result.json")]
    assert failed and all("log: run/logs/" in d["error"] for d in failed)

    code, out, _ = cli(capsys, "--debug", "run", str(suite), "--out", "run")
    assert code == 1  # --debug adds the traceback, never another exit code
    assert "Traceback (most recent call last)" in out and "FAULT-LINE" in out


def test_a_stage_that_succeeds_later_drops_its_old_log(env, data_root, capsys, monkeypatch):
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    monkeypatch.setenv("GBFIX_HEAD_FAILS", "1")  # the same stage fails, then works
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 1
    (log,) = manifest(env / "run")["logs"].values()
    assert "PermissionError: [Errno 13]" in (env / "run" / log).read_text()
    (doc,) = [json.loads(p.read_text()) for p in (env / "run").rglob("result.json")]
    assert doc["error"].startswith("PermissionError: permission denied: /nowhere/head-scratch")
    monkeypatch.delenv("GBFIX_HEAD_FAILS")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["logs"] == {} and not (env / "run" / log).exists()


def test_a_stage_that_calls_sys_exit_fails_only_its_cells(env, data_root, capsys):
    suite = write_suite(env / "s.yaml", data_root, head="{name: fault-head, fail: exit}")
    code, out, _ = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 1 and "called sys.exit(3)" in out
    docs = [json.loads(p.read_text()) for p in (env / "run" / "results").rglob("result.json")]
    assert len(docs) == 2 and all(d["status"] == "failed" for d in docs)
    (log, *_) = manifest(env / "run")["logs"].values()
    assert f'line {marked_line("FAULT-EXIT")}, in fit' in (env / "run" / log).read_text()


@pytest.mark.parametrize("fail, code, expect", [
    ("bug", 1, "KeyError: key 'videos'"),
    ("permission", 2, "PermissionError: permission denied"),
    ("module", 2, "not installed"),
    ("unicode", 2, "not UTF-8 text"),
])
def test_unexpected_exceptions_are_one_line_with_the_same_code_under_debug(
        env, data_root, capsys, fail, code, expect):
    suite = write_suite(env / "s.yaml", data_root,
                        dataset=f"{{name: fault-dataset, root: '{data_root}', fail: {fail}}}")
    got, out, err = cli(capsys, "run", str(suite), "--out", "run")
    assert got == code
    (line,) = lines(err)  # one line: the exception, the plugin, where, the log
    assert expect in line and "plugin faultfix" in line, line
    log = Path(line.split("log: ")[1].split(";")[0])
    assert log.parent == env / "cli-logs" and log.is_file()
    assert "Traceback" in log.read_text() and "gbfix_faults_objects.py" in log.read_text()
    got, _, err = cli(capsys, "--debug", "run", str(suite), "--out", "run")
    assert got == code and "Traceback (most recent call last)" in err


def test_bad_input_is_exit_2_with_or_without_debug(env, data_root, capsys):
    suite = write_suite(env / "s.yaml", data_root, encoders="[fault-encodr]")
    for args in (("validate", str(suite)), ("--debug", "validate", str(suite)),
                 ("validate", str(suite), "--debug")):
        code, _, err = cli(capsys, *args)
        assert code == 2 and "fault-encoder" in err  # the did-you-mean names the real one
    (env / "latin.yaml").write_bytes(b"name: caf\xe9\n")
    code, _, err = cli(capsys, "validate", "latin.yaml")
    assert code == 2 and lines(err) == ["error: latin.yaml:1: not UTF-8 text (byte 0xe9); "
                                        "save the suite as UTF-8"]


# ---- damaged cache entries --------------------------------------------------------------------


def _damage(path: Path) -> None:
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))


def _entries(cache: Path, kind: str) -> list[Path]:
    return sorted(p for p in cache.glob(f"{kind}/*/*") if p.is_dir())


def test_damaged_entries_are_found_removed_with_their_dependents_and_recomputed(
        env, data_root, capsys):
    suite = write_suite(env / "s.yaml", data_root)
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    cache = env / "cache"
    before = {k: len(_entries(cache, k)) for k in ("features", "extracted", "heads", "scores")}

    victim = _entries(cache, "features")[0]
    _damage(victim / "array.npy")
    code, out, _ = cli(capsys, "cache", "verify")
    assert code == 1  # it removed damage: a script can tell
    assert f"damaged features {victim.name[:16]}: array.npy fails its checksum" in out
    assert "removed extracted" in out and "removed scores" in out  # made from it
    assert not victim.exists() and not _entries(cache, "extracted")
    assert cli(capsys, "cache", "verify")[1].count("damaged") == 1  # "0 damaged entries"

    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert {k: len(_entries(cache, k)) for k in before} == before
    assert manifest(env / "run")["executed_stages"]  # recomputed ...
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["executed_stages"] == []  # ... once


@pytest.mark.parametrize("kind, name", [("features", "array.npy"), ("features", MANIFEST),
                                        ("extracted", MANIFEST), ("heads", "head.pt"),
                                        ("scores", "metrics.json")])
def test_a_run_recomputes_a_damaged_entry_instead_of_failing_on_it(env, data_root, capsys,
                                                                    kind, name):
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    (victim,) = [e for e in _entries(env / "cache", kind)][:1]
    _damage(victim / name)
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["executed_stages"]
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    assert manifest(env / "run")["executed_stages"] == []


def test_an_entry_made_from_a_replaced_one_is_stale(tmp_path):
    cache = Cache(tmp_path)
    feats, extracted = content_key("f"), content_key("e")
    cache.put_array("features", feats, np.ones(3))
    with cache.writer("extracted", extracted, refs=[("features", feats)]):
        pass
    assert cache.get("extracted", extracted) is not None
    cache.discard("features", feats)
    cache.put_array("features", feats, np.zeros(3))  # same key, other content
    assert cache.get("extracted", extracted) is None
    manifest_file = cache.path("features", feats) / MANIFEST
    doc = json.loads(manifest_file.read_text())
    doc["files"]["../../../outside"] = doc["files"].pop("array.npy")  # hostile manifest
    manifest_file.write_text(json.dumps(doc))
    report = verify_cache(cache)
    assert [d.reason for d in report.damaged] == ["the manifest names a file outside its entry"]
    assert not cache.path("features", feats).exists()


# ---- tuning checkpoints -----------------------------------------------------------------------


def test_an_unreadable_checkpoint_falls_back_to_the_last_good_one(tmp_path):
    path = tmp_path / "work" / "tune" / "k" / "state.pt"
    for epoch in (1, 2):
        write_checkpoint(path, f"epoch {epoch}".encode())
    _damage(path)
    with pytest.warns(GestureBenchWarning, match="damaged checkpoint"):
        assert load_checkpoint(path, bytes.decode) == "epoch 1"
    write_checkpoint(path, b"epoch 2")
    path.write_bytes(b"\x00" * 10)  # overwritten: cache verify finds it too
    report = verify_cache(Cache(tmp_path))
    assert [d.key for d in report.damaged_checkpoints] == ["state.pt"] and not path.exists()
    path.with_name("state.pt.prev").write_bytes(b"garbage")
    with pytest.warns(GestureBenchWarning, match="starts from scratch"):
        assert load_checkpoint(path, lambda b: b.decode("ascii").split()[1]) is None


def test_a_torch_checkpoint_that_is_damaged_or_incomplete_is_never_resumed(tmp_path):
    import torch

    from gesturebench.checkpoints import load_torch_checkpoint, save_torch_checkpoint
    from gesturebench.errors import GestureBenchError

    path = tmp_path / "state.pt"
    for step in (1, 2):
        save_torch_checkpoint(path, {"step": step, "net": {"w": torch.full((2,), step)}})
    state = load_torch_checkpoint(path, ("step", "net"))
    assert state["step"] == 2 and state["net"]["w"].tolist() == [2, 2]
    _damage(path)
    with pytest.warns(GestureBenchWarning, match="damaged checkpoint"):
        assert load_torch_checkpoint(path, ("step", "net"))["step"] == 1  # the one before
    save_torch_checkpoint(path, {"step": 3})  # loads, but lacks what the run needs
    with pytest.warns(GestureBenchWarning, match="not a tuning checkpoint"):
        assert load_torch_checkpoint(path, ("step", "net"))["step"] == 1
    assert not path.exists()

    def another_run(state):
        raise GestureBenchError("checkpoint of another run")

    with pytest.raises(GestureBenchError, match="another run"):  # raised, not skipped
        load_torch_checkpoint(path, ("step",), check=another_run)
    assert load_torch_checkpoint(tmp_path / "none.pt", ("step",)) is None


def test_supervised_tuning_resumes_from_the_checkpoint_before_a_damaged_one(tmp_path):
    from gesturebench import create_encoder
    from gesturebench.interfaces import UNLABELED, Clip, Gesture, TuningData, Vocabulary

    vocab = Vocabulary(tuple(Gesture(f"G{i}", f"g{i}", f"Gesture {i}") for i in (1, 2)))
    frames = np.random.default_rng(0).integers(0, 255, (16, 64, 64, 3), dtype=np.uint8)
    clips = [Clip("v", tuple(range(i * 4, i * 4 + 4)), (i % 2, i % 2, UNLABELED, i % 2), 1)
             for i in range(2)]
    data = TuningData(dataset="fake", task="T", vocabulary=vocab, full_vocabulary=vocab,
                      clips=clips, label_text="description", video_ids=("v",),
                      split_hash="abc",
                      read_clip=lambda c, size: np.stack([frames[i][:size, :size]
                                                          for i in c.frames]))

    def tune(epochs: int) -> dict:
        enc = create_encoder("i3d-r50", weights="random", preset="tiny", tuning="supervised",
                             tune_batch_size=2, epochs=epochs)
        return enc.tune(data, tmp_path / "work")

    tune(1)
    tune(2)  # the checkpoint after epoch 2, and the one after epoch 1 kept before it
    state = tmp_path / "work" / "supervised_tune.pt"
    _damage(state)
    with pytest.warns(GestureBenchWarning, match="damaged checkpoint"):
        assert tune(3)["resumed_from_epoch"] == 1  # the last good state, not epoch 0
    state.write_bytes(b"not a checkpoint")
    state.with_name(state.name + ".prev").write_bytes(b"nor this")
    with pytest.warns(GestureBenchWarning, match="starts from scratch"):
        assert tune(3)["resumed_from_epoch"] == 0


# ---- suite values and the files the harness writes --------------------------------------------


def test_suite_values_never_lead_a_write_outside_the_run_folder(env, data_root, capsys):
    encoders = ('[{name: fault-encoder, label: "../../escape"}, '
                '{name: fault-encoder, input_size: 4, label: "/tmp/absolute"}, '
                '{name: fault-encoder, input_size: 6, label: ".."}, '
                '{name: fault-encoder, input_size: 5, label: "a b"}, '
                '{name: fault-encoder, input_size: 7, label: "a_b"}]')
    suite = write_suite(env / "s.yaml", data_root, encoders=encoders, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "out/run")[0] == 0
    results = sorted((env / "out" / "run" / "results").rglob("result.json"))
    assert len(results) == 5  # "a b" and "a_b" do not share a file
    for path in results:
        assert ".." not in path.relative_to(env).parts
    assert sorted(p.name for p in (env / "out").iterdir()) == ["run"]
    assert not (env / "escape").exists() and not Path("/tmp/absolute").exists()

    for name in ("../evil", "/tmp/evil", ".."):
        bad = write_suite(env / "bad.yaml", data_root, name=f'"{name}"')
        code, _, err = cli(capsys, "validate", str(bad))
        assert code == 2 and "bad.yaml:1: name:" in err


def test_yaml_alias_expansion_is_refused_in_one_line(env, data_root, capsys):
    bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    bomb += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    (env / "bomb.yaml").write_text("\n".join(bomb) + "\nname: bomb\n")
    started = time.perf_counter()
    code, _, err = cli(capsys, "validate", "bomb.yaml")
    assert code == 2 and time.perf_counter() - started < 10
    (line,) = lines(err)
    assert line.startswith("error: bomb.yaml:") and "aliases expand to more than" in line
    (env / "loop.yaml").write_text("name: &n [*n]\n")
    code, _, err = cli(capsys, "validate", "loop.yaml")
    assert code == 2 and "contains itself" in err
    # anchors and merge keys within the bound are fine
    encoders = "\n      - &enc {name: fault-encoder, input_size: 4}\n      - {<<: *enc, label: b}"
    suite = write_suite(env / "s.yaml", data_root, encoders=encoders)
    assert cli(capsys, "validate", str(suite))[0] == 0


@pytest.mark.parametrize(("text", "line"), [
    ("name: t\n\n\nx: " + "[" * 5000 + "]" * 5000 + "\n", 4),  # flow nesting on line 4
    ("name: t\nx:\n" + "".join(" " * i + "a:\n" for i in range(1, 1500)), None),  # indents
])
def test_yaml_nested_too_deeply_is_one_line_at_its_line(env, capsys, text, line):
    (env / "deep.yaml").write_text(text)
    code, _, err = cli(capsys, "validate", "deep.yaml")
    (message,) = lines(err)
    assert code == 2 and message.endswith(": invalid YAML: nested too deeply"), message
    at = int(message.split(":")[2])
    assert at == line if line is not None else 2 < at <= text.count("\n"), message


# ---- runs with nothing to run, unwritable folders ---------------------------------------------


def _copy_without(root: Path, dest: Path, transcripts: list[str]) -> Path:
    shutil.copytree(root, dest)
    for name in transcripts:
        (dest / "Suturing" / "transcriptions" / f"Suturing_{name}.txt").unlink()
    return dest


def test_runs_that_would_run_nothing_are_exit_2_with_the_reason(env, data_root, capsys):
    no_seeds = write_suite(env / "s.yaml", data_root, extra="seeds: []\n")
    code, _, err = cli(capsys, "run", str(no_seeds), "--out", "run")
    assert code == 2 and "s.yaml:" in err and "seeds: no seed listed" in err
    # every test video of fold C lost its transcription: fold C has nothing to score
    root = _copy_without(data_root, env / "noC", ["C001"])
    suite = write_suite(env / "c.yaml", root)
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 2 and "c.yaml:3: folds[1]: unknown fold 'C'" in err
    assert "Suturing_C001" in err and "no transcription" in err
    # ... and where another task still has a fold C, Suturing's is missing all the same
    both = f"{{name: jigsaws, root: '{root}', tasks: [Suturing, Knot_Tying]}}"
    suite = write_suite(env / "c.yaml", root, dataset=both)
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 2 and "c.yaml:3: folds[1]: fold 'C' has no test video of Suturing" in err
    assert "Suturing_C001" in err
    assert not (env / "cache" / "features").exists()  # refused before any work


def test_a_video_skipped_for_a_missing_transcription_is_listed(env, data_root, capsys):
    root = _copy_without(data_root, env / "noD", ["D001"])
    suite = write_suite(env / "s.yaml", root)
    code, out, _ = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 0
    skipped = [w for w in manifest(env / "run")["warnings"] if "Suturing_D001" in w]
    assert skipped and "skipped" in skipped[0]
    assert out.count("Suturing_D001") >= 2  # before the work and in the summary


def test_unwritable_out_folder_or_cache_fails_before_any_work(env, data_root, capsys):
    suite = write_suite(env / "s.yaml", data_root)
    (env / "a-file").write_text("")
    code, _, err = cli(capsys, "run", str(suite), "--out", "a-file/run")
    assert code == 2 and "out folder a-file/run is not writable" in err
    code, _, err = cli(capsys, "run", str(suite), "--out", "run", "--cache", "a-file/cache")
    assert code == 2 and "cache a-file/cache is not writable" in err
    assert not (env / "cache").exists()  # nothing was computed, nothing generated
    (env / "run" / "manifest.json").mkdir(parents=True)  # where the run's last write goes
    code, _, err = cli(capsys, "run", str(suite), "--out", "run")
    assert code == 2 and "manifest.json is a folder" in err
    assert not (env / "cache" / "features").exists()
    if os.geteuid() != 0:  # root writes anywhere
        (env / "ro").mkdir(mode=0o555)
        code, _, err = cli(capsys, "run", str(suite), "--out", "ro/run")
        assert code == 2 and "permission denied" in err


def test_a_permission_error_says_permission_denied(env, data_root, monkeypatch):
    from gesturebench.data import video
    from gesturebench.data.video import VideoDecodeError, probe

    target = next(data_root.rglob("*.avi"))
    real_open = open

    def guarded(path, *args, **kwargs):
        if Path(path) == target:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(video, "open", guarded, raising=False)
    with pytest.raises(VideoDecodeError, match="permission denied") as caught:
        probe(target)
    assert "corrupt" not in str(caught.value)
    with pytest.raises(VideoDecodeError, match="permission denied"):
        video.video_fingerprint(target)


# ---- locks ------------------------------------------------------------------------------------


def test_two_runs_on_one_cache_compute_a_stage_once(tmp_path):
    # what the guard reads of a stage: its key, kind and label
    stage = SimpleNamespace(id=content_key("stage"), kind="fit", label="fit something")
    computed: list[int] = []

    def work(s: SimpleNamespace) -> bool:
        cache = Cache(tmp_path)
        if cache.exists("heads", s.id):
            return False
        time.sleep(0.3)  # long enough for the other run to reach the lock
        with cache.writer("heads", s.id) as d:
            (d / "head.pt").write_bytes(b"x")
        computed.append(1)
        return True

    said: list[str] = []
    guards = [StageGuard(work, str(tmp_path), str(tmp_path / "logs"), notify=said.append)
              for _ in range(2)]
    threads = [threading.Thread(target=g, args=(stage,)) for g in guards]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert computed == [1] and any("waiting" in s for s in said)


def test_a_killed_process_releases_its_stage_lock(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from gesturebench.cache import Cache; "
         f"c = Cache({str(tmp_path)!r}); l = c.lock('heads', 'k'); l.__enter__(); "
         "print('held', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        waited: list[Path] = []
        got = threading.Event()

        def take() -> None:
            with Cache(tmp_path).lock("heads", "k", on_wait=waited.append):
                got.set()

        taker = threading.Thread(target=take)
        taker.start()
        time.sleep(0.3)
        assert waited and not got.is_set()
        holder.send_signal(signal.SIGKILL)
        assert got.wait(10)
        taker.join()
    finally:
        holder.kill()
        holder.wait()


def test_cache_gc_removes_a_killed_writers_scratch_but_not_a_live_one(tmp_path):
    from gesturebench.cache import collect_scratch

    killed = subprocess.Popen(
        [sys.executable, "-c", "import time; from gesturebench.cache import Cache; "
         f"w = Cache({str(tmp_path)!r}).writer('heads', 'k' * 64); d = w.__enter__(); "
         "(d / 'half.pt').write_bytes(b'x'); print('writing', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert killed.stdout.readline().strip() == "writing"
        with Cache(tmp_path).writer("heads", "l" * 64) as live:
            (live / "part.pt").write_bytes(b"y")
            assert collect_scratch(Cache(tmp_path)) == (0, 2)  # both writers are alive
            killed.send_signal(signal.SIGKILL)
            killed.wait()
            assert collect_scratch(Cache(tmp_path)) == (1, 1)
            assert live.is_dir()
        assert Cache(tmp_path).exists("heads", "l" * 64)
        assert list((tmp_path / "tmp").iterdir()) == []
    finally:
        killed.kill()
        killed.wait()


# ---- generated data ---------------------------------------------------------------------------


def test_generated_data_is_synthetic_whatever_loader_reads_it(env, data_root, capsys):
    assert create_dataset("jigsaws", root=data_root, tasks=["Suturing"]).synthetic
    copied = env / "copied"  # a task folder copied into a root of its own stays generated
    shutil.copytree(data_root / "Suturing", copied / "Suturing")
    assert create_dataset("jigsaws", root=copied, tasks=["Suturing"]).synthetic
    for marker in copied.rglob("synthetic.json"):
        marker.unlink()  # what real data looks like
    assert not create_dataset("jigsaws", root=copied, tasks=["Suturing"]).synthetic
    suite = write_suite(env / "s.yaml", data_root, folds="[B]")
    assert cli(capsys, "run", str(suite), "--out", "run")[0] == 0
    docs = [json.loads(p.read_text()) for p in (env / "run" / "results").rglob("result.json")]
    assert docs and all(d["synthetic"] is True for d in docs)

    class ForgetfulLoader:  # a third-party loader that knows nothing of the marker
        synthetic = False
        root = None  # the Dataset interface's default: no root told

        def videos(self) -> list:
            return create_dataset("jigsaws", root=data_root, tasks=["Suturing"]).videos()

    assert is_generated(ForgetfulLoader())
    assert not is_generated(create_dataset("jigsaws", root=copied, tasks=["Suturing"]))
