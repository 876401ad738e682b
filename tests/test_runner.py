"""The runner end to end on a tiny synthetic suite: every protocol, the label-text axis,
result documents, leakage, reruns that recompute nothing, SIGKILL and resume, Slurm (debug)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gesturebench import create_dataset
from gesturebench.cache import Cache
from gesturebench.interfaces import split_hash
from gesturebench.results import SCHEMA_VERSION, RunManifest, load_results
from gesturebench.run.runner import plan_suite, run_plan

SYNTH = ("{name: synthetic, root: auto, users: 3, trials: 1, min_seconds: 6, max_seconds: 8, "
         "width: 64, height: 48}")
HEAD = "{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}"
BP = "{name: bridge-prompt-vit-b16, weights: random, preset: tiny, epochs: 1, batch_size: 4}"
SUITE = f"""\
name: tiny
dataset: {SYNTH}
folds: [B]
head: {HEAD}
extract: {{stride: 2}}
experiments:
  - name: within
    protocol: within-task
    encoders: [{{name: clip-vit-b16, weights: random, preset: tiny}}]
  - name: zs
    protocol: zero-shot
    encoders: [{BP}]
    grid: {{gestures: [none, G1-G3], label_text: [description, index]}}
  - name: cross
    protocol: cross-task
    encoders: [{BP}]
"""


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("runner")
    old = os.environ.get("GESTUREBENCH_CACHE")
    os.environ["GESTUREBENCH_CACHE"] = str(root / "cache")
    suite = root / "tiny.yaml"
    suite.write_text(SUITE)
    yield root, suite
    if old is None:
        os.environ.pop("GESTUREBENCH_CACHE", None)
    else:
        os.environ["GESTUREBENCH_CACHE"] = old


@pytest.fixture(scope="module")
def finished(env):
    root, suite_path = env
    _, plan = plan_suite(suite_path, device="cpu")
    run_dir = root / "run"
    assert run_plan(plan, run_dir=run_dir, cache=Cache(), device="cpu", progress=False) == 0
    return root, suite_path, run_dir, plan


def test_cells_and_result_documents(finished):
    root, _, run_dir, plan = finished
    docs = load_results(run_dir)
    assert len(docs) == len(plan.cells) == 2 + 8 + 2
    written = [json.loads(p.read_text()) for p in (run_dir / "results").rglob("result.json")]
    # as written, not read: the version ResultDoc describes (2), not a number stamped apart
    assert {d["schema_version"] for d in written} == {SCHEMA_VERSION} == {2}
    names = {c.name for c in plan.cells}
    assert "zs/bridge-prompt-vit-b16/gestures=G1-G3/label_text=index/Suturing/B/seed=0" in names
    assert "cross/bridge-prompt-vit-b16/source_task=Knot_Tying/Suturing/B/seed=0" in names
    for d in docs:
        for key in ("schema_version", "cell", "cell_key", "config", "metrics", "split_hash",
                    "upstream", "versions", "timings", "synthetic", "gestures"):
            assert key in d, key
        assert d["synthetic"] is True
        assert d["numerics"]["device"] == "cpu" and set(d["numerics"]["bf16"]) == {
            "inference", "training", "training-3d"}
        assert set(d["metrics"]["pooled"]) == {"acc", "edit", "f1@10", "f1@25", "f1@50"}
        assert set(d["metrics"]["per_video"]) == set(d["metrics"]["pooled"])
        assert d["versions"]["torch"]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert all(c["status"] == "ok" for c in manifest["cells"])
    record = RunManifest.model_validate(manifest)  # written through the model
    assert record.state == "finished"
    assert {k: n for k, n in record.stages.items() if n} == dict(plan.counts())


def test_results_hold_both_per_gesture_scores_for_every_gesture(finished):
    """Frame-wise F1 (the paper's per-gesture numbers) beside the segmental F1@10, each a map
    from every gesture of the task to a value in 0-100 (None: in no test frame and never
    predicted)."""
    _, _, run_dir, _ = finished
    ds = create_dataset("synthetic", root="auto", users=3, trials=1, min_seconds=6,
                        max_seconds=8, width=64, height=48)
    for d in load_results(run_dir):
        vocab = list(ds.vocabulary(d["cell"]["task"]).ids)
        for key in ("per_gesture_frame_f1", "per_gesture_f1@10"):
            scores = d["metrics"][key]
            assert sorted(scores) == sorted(vocab), key  # every gesture of the task
            assert all(v is None or 0.0 <= v <= 100.0 for v in scores.values()), key
        assert any(v is not None for v in d["metrics"]["per_gesture_frame_f1"].values())


def test_predictions_are_kept_in_the_run_folder_with_their_ground_truth(finished):
    """The report's timelines read RUN_DIR/predictions/<score key>.npz: the score stage's
    predictions, with the dataset's labels of the same frames (every stride-th labelled
    frame), keyed by the score stage."""
    from gesturebench.report import load_report_results as report_results
    from gesturebench.run.segmentations import read_segmentations

    _, _, run_dir, _ = finished
    ds = create_dataset("synthetic", root="auto", users=3, trials=1, min_seconds=6,
                        max_seconds=8, width=64, height=48)
    results = report_results(run_dir)
    assert all(r.predictions == run_dir / "predictions" / f"{r.raw['upstream']['score']}.npz"
               and r.predictions.is_file() for r in results)
    for r in results[:3]:
        seg = read_segmentations(r.predictions)
        assert seg.classes[:len(ds.vocabulary(r.task))] == ds.vocabulary(r.task).ids
        assert sorted(v.video for v in seg.videos) == sorted(r.raw["fold"]["test"])
        for v in seg.videos:
            labels = ds.labels(ds.video(v.video))
            assert len(v.frames) == len(v.prediction) == len(v.truth) > 0
            assert (v.frames % 2 == 0).all()  # stride 2
            assert (labels[v.frames] == v.truth).all()


def test_split_hashes_and_unseen_gestures(finished):
    _, _, run_dir, _ = finished
    ds = create_dataset("synthetic", root="auto", users=3, trials=1, min_seconds=6,
                        max_seconds=8, width=64, height=48)
    for d in load_results(run_dir):
        task = d["cell"]["task"]
        (fold,) = [f for f in ds.folds(task) if f.name == d["cell"]["fold"]]
        assert d["split_hash"] == fold.split_hash
        vocab = list(ds.vocabulary(task).ids)
        axes = d["cell"]["axes"]
        if d["cell"]["protocol"] == "zero-shot" and axes["gestures"] is None:
            assert d["gestures"]["unseen"] == vocab
        elif d["cell"]["protocol"] == "zero-shot":
            assert d["gestures"]["unseen"] == [g for g in vocab if g not in ("G1", "G2", "G3")]
            assert d["gestures"]["seen"] == [g for g in vocab if g in ("G1", "G2", "G3")]
        else:
            assert d["gestures"]["unseen"] == [] and d["gestures"]["all_seen"]


def test_no_test_user_in_any_tuning_set(finished):
    _, _, run_dir, _ = finished
    ds = create_dataset("synthetic", root="auto", users=3, trials=1, min_seconds=6,
                        max_seconds=8, width=64, height=48)
    tuned = [d for d in load_results(run_dir) if d["tuning"] is not None]
    assert len(tuned) == 4 + 2
    for d in tuned:
        assert d["cell"]["fold"] not in d["tuning"]["users"]
        assert not set(d["tuning"]["video_ids"]) & set(d["fold"]["test"])
        # the cell's own record: its tuning videos against its test videos; the tuned
        # encoder's: its tuning set alone (a shared stage serves several cells)
        tuned_on = d["tuning"]["video_ids"]
        tasks = "+".join(sorted({ds.video(v).task for v in tuned_on}))
        tuned_task = d["cell"]["axes"].get("source_task") or d["cell"]["task"]
        assert d["tuning_split_hash"] == split_hash(tuned_task, tuned_on, d["fold"]["test"])
        assert d["tuning"]["split_hash"] == split_hash(tasks, tuned_on, ())
        if d["cell"]["protocol"] == "cross-task":
            src = d["cell"]["axes"]["source_task"]
            assert all(v.startswith(src) for v in d["tuning"]["video_ids"])


def test_label_text_axis_gives_distinct_tuned_encoders(finished):
    _, _, run_dir, _ = finished
    docs = [d for d in load_results(run_dir) if d["cell"]["protocol"] == "zero-shot"
            and d["cell"]["axes"]["gestures"] and d["cell"]["task"] == "Suturing"]
    tunes = {d["cell"]["axes"]["label_text"]: d["upstream"]["tune"] for d in docs}
    assert set(tunes) == {"description", "index"}
    assert tunes["description"] != tunes["index"]
    untuned = [d for d in load_results(run_dir) if d["cell"]["axes"].get("gestures", 1) is None]
    assert len({d["upstream"]["extract"] for d in untuned}) == 2  # one per task, shared


def test_rerun_recomputes_nothing(finished):
    _, suite_path, run_dir, _ = finished
    _, plan = plan_suite(suite_path, device="cpu")
    assert run_plan(plan, run_dir=run_dir, cache=Cache(), device="cpu", progress=False) == 0
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["executed_stages"] == []


def test_only_selects_cells_and_their_stages(finished):
    _, suite_path, _, plan = finished
    _, sub = plan_suite(suite_path, only="within/*", device="cpu")
    assert {c.name for c in sub.cells} == {c.name for c in plan.cells
                                          if c.name.startswith("within/")}
    assert set(sub.stages) < set(plan.stages)
    assert not any(s.kind == "tune" for s in sub.stages.values())
    # a fold as the results folders spell it
    _, by_folder = plan_suite(suite_path, only="within/*/fold=B/*", device="cpu")
    assert {c.name for c in by_folder.cells} == {c.name for c in sub.cells}


def test_failing_cell_is_recorded_and_others_go_on(finished, tmp_path):
    root, _, _, _ = finished
    bad = root / "bad.yaml"
    bad.write_text(SUITE.replace("folds: [B]", "folds: [B]\nseeds: [0]").replace(
        "{name: clip-vit-b16, weights: random, preset: tiny}",
        "{name: clip-vit-b16, weights: random, preset: tiny}, "
        "{name: clip-rn50, weights: /no/such/weights.pt, preset: tiny}"))
    _, plan = plan_suite(bad, only="within/*", device="cpu")
    code = run_plan(plan, run_dir=tmp_path / "run", cache=Cache(), device="cpu", progress=False)
    assert code == 1
    docs = load_results(tmp_path / "run", include_failed=True)
    failed = [d for d in docs if d["status"] == "failed"]
    assert failed and all("/no/such/weights.pt" in d["error"] for d in failed)
    assert all("\n" not in d["error"] for d in failed)
    assert any(d["status"] == "ok" for d in docs)


def test_slurm_executor_with_submitit_debug(finished, tmp_path):
    _, suite_path, _, _ = finished
    pytest.importorskip("submitit")
    _, plan = plan_suite(suite_path, only="within/*", device="cpu")
    code = run_plan(plan, run_dir=tmp_path / "run", cache=Cache(tmp_path / "cache"),
                    device="cpu", executor="slurm",
                    executor_options={"cluster": "debug", "folder": str(tmp_path / "logs")},
                    progress=False)
    assert code == 0
    assert len(load_results(tmp_path / "run")) == 2


def _entries(cache_root: Path) -> dict[str, float]:
    return {str(p.parent): p.stat().st_mtime_ns for p in cache_root.glob("*/*/*/manifest.json")}


def test_sigkill_and_resume(env, tmp_path):
    root, _ = env
    suite = tmp_path / "kill.yaml"
    suite.write_text(SUITE.replace("name: tiny", "name: kill").replace(
        "grid: {gestures: [none, G1-G3], label_text: [description, index]}",
        "grid: {gestures: [G1-G3]}"))
    cache = tmp_path / "cache"
    envvars = dict(os.environ, GESTUREBENCH_CACHE=str(cache))
    cmd = [sys.executable, "-m", "gesturebench", "run", str(suite), "--out", str(tmp_path / "run"),
           "--no-progress", "--device", "cpu"]
    proc = subprocess.Popen(cmd, env=envvars, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and not list(cache.glob("heads/*/*/manifest.json")):
        if proc.poll() is not None:
            pytest.fail("the run finished before it could be killed")
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _entries(cache)
    assert before, "nothing finished before the kill"
    # a killed run leaves its manifest as it began: "running" (report says it is unfinished)
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["state"] == "running"
    done = subprocess.run(cmd, env=envvars, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert all(c["status"] == "ok" for c in manifest["cells"])
    after = _entries(cache)
    for entry, mtime in before.items():  # finished stages were not recomputed
        assert after[entry] == mtime
    executed = set(manifest["executed_stages"])
    assert executed and not executed & {Path(e).name for e in before}


def test_paper_dry_run_needs_no_data_or_weights(monkeypatch, capsys):
    from gesturebench.cli import main

    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.delenv("RARP45_ROOT", raising=False)
    suite = Path(__file__).resolve().parents[1] / "suites" / "paper.yaml"
    assert main(["run", str(suite), "--dry-run", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["data_available"] is False
    assert info["stages"]["tune"] > 0 and info["gpu_jobs"] > 0
    cells = [c["cell"] for c in info["cells"]]
    assert all(set(c["stages"]) == {"tune", "extract", "fit", "score"} for c in info["cells"])
    # experiment / label / axes... / task / fold / seed
    parts = [(c.split("/")[0], c.split("/")[1], c.split("/")[-3], c.split("/")[-2], c)
             for c in cells]
    assert any(p[:3] == ("table1-jigsaws-encoders", "BP-ViT", "Suturing") for p in parts)
    assert any(p[:4] == ("table2-rarp45-encoders", "I3D", "RARP", "official") for p in parts)
    assert any(p[:2] == ("table3-gesture-subsets", "BP-ViT") and "gestures=G1-G10" in p[4]
               and "label_text=index" in p[4] for p in parts)
    assert any(p[0] == "table3-cross-task" for p in parts)
    assert any(p[:2] == ("table4-rarp45-zero-shot", "BP-ViT") for p in parts)
    # 8 LOUO folds per JIGSAWS task
    assert sum(p[:3] == ("table1-jigsaws-encoders", "CLIP-ViT", "Suturing") for p in parts) == 8


@pytest.mark.slow
def test_torchrun_tune_stage(env, tmp_path):
    """A cell's ``torchrun: 2`` tunes under torchrun (2 CPU processes, gloo); rank 0 writes."""
    suite = tmp_path / "ddp.yaml"
    suite.write_text(SUITE.replace("name: tiny", "name: ddp").replace(
        "epochs: 1, batch_size: 4}", "epochs: 1, batch_size: 2, torchrun: 2}"))
    _, plan = plan_suite(suite, only="cross/*/Suturing/*", device="cpu")
    cache = Cache(tmp_path / "cache")
    assert run_plan(plan, run_dir=tmp_path / "run", cache=cache, device="cpu",
                    progress=False) == 0
    (doc,) = load_results(tmp_path / "run")
    assert doc["tuning"]["stats"]
