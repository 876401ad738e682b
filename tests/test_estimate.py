"""``run --dry-run --estimate`` and ``gesturebench calibrate``: work counted from the plan's
frames, divided by throughputs from a calibration file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gesturebench.cli import main
from gesturebench.errors import GestureBenchError
from gesturebench.run.runner import plan_suite
from gesturebench.stages.estimate import (
    Calibration,
    estimate_plan,
    gpu_class,
    load_calibration,
    stage_seconds,
    stage_work,
    variant,
)
from gesturebench.testing import write_tiny_suite

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_calibration(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "calibration.json"
    monkeypatch.setenv("GESTUREBENCH_CALIBRATION", str(path))
    return path


def test_paper_estimate_needs_no_data_or_weights(no_calibration, monkeypatch, capsys) -> None:
    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.delenv("RARP45_ROOT", raising=False)
    suite = ROOT / "suites" / "paper.yaml"
    assert main(["run", str(suite), "--dry-run", "--estimate", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (a40,) = doc["estimate"]  # no calibration of this machine: the GPU class only
    assert a40["calibration"] == "a40" and not a40["missing_rates"]
    kinds = a40["kinds"]
    assert set(kinds) == {"tune", "extract", "fit", "score"}
    assert all(kinds[k]["stages"] == doc["stages"][k] for k in kinds)
    assert kinds["tune"]["hours"] > kinds["fit"]["hours"] > kinds["extract"]["hours"] > 0
    assert a40["unshared_hours"] > a40["hours"] > 0
    assert main(["run", str(suite), "--dry-run", "--estimate"]) == 0
    out = capsys.readouterr().out
    assert "expected compute time" in out and "sharing saves" in out
    assert "gesturebench calibrate" in out  # says how to get this machine's column


def test_a40_tuning_rate_is_the_papers_8_hours_and_predicts_its_rarp45_10_hours(
        no_calibration) -> None:
    """The a40 tuning rate is derived from the paper's "each variant about 8 hours on two
    A40s" over the plan's own JIGSAWS tuning set, and its source must say so with the plan's
    figures (so a change in how the plan counts frames shows). The model is then checked on
    a figure the rate was not derived from: the paper's dataset table gives 10 h per RARP-45
    validation (on two A40s), other videos at 60 fps with strides 6/15/30."""
    _, plan = plan_suite(ROOT / "suites" / "paper.yaml", dry_run=True)
    work = stage_work(plan)
    a40 = gpu_class("a40")
    rate = a40.rates["tune:bridge-prompt"]
    bp = [w for w in work.values() if w["kind"] == "tune" and w["mode"] == "bridge-prompt"]
    full = max((w for w in bp if w["dataset"] == "jigsaws"), key=lambda w: w["frames"])
    assert full["epochs"] == 50
    assert "approximately 8 hours using two A40 GPUs" in rate["source"]
    assert f"{full['frames']:,} catalogue frames" in rate["source"]
    assert f"{round(full['window_frames']):,} window frames in 57,600 GPU-seconds" in \
        rate["source"]  # 8 h x 2 GPUs
    assert rate["value"] == pytest.approx(full["window_frames"] / 57_600, rel=1e-4)
    rarp = [w for w in bp if w["dataset"] == "rarp45"]
    assert rarp and all(w["frames"] != full["frames"] for w in rarp)
    for w in rarp:
        hours_on_two = stage_seconds(w, a40)[0] / 3600 / 2
        assert 10 / 1.5 <= hours_on_two <= 10 * 1.5, hours_on_two
    # a tuning of one task's videos costs its share of window frames, past the fixed cost
    one_task = min((w for w in bp if w["dataset"] == "jigsaws"), key=lambda w: w["frames"])
    fixed = float(rate.get("fixed_s") or 0.0)
    assert (stage_seconds(one_task, a40)[0] - fixed) / (stage_seconds(full, a40)[0] - fixed) \
        == pytest.approx(one_task["window_frames"] / full["window_frames"])
    assert one_task["window_frames"] < full["window_frames"] / 2
    # the fit rate likewise: the paper's 5 minutes over the plan's largest JIGSAWS fit
    fit = max((w for w in work.values() if w["kind"] == "fit" and w["dataset"] == "jigsaws"),
              key=lambda w: w["frame_epochs"])
    source = a40.rates["fit:mstcn++"]["source"]
    assert "5 min" in source and f"{fit['frame_epochs']:,.0f} frame-epochs in 300 s" in source


@pytest.fixture
def tiny_plan(tmp_path, tiny_jigsaws_root):
    suite = write_tiny_suite(tmp_path / "suite.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                             dataset={"name": "jigsaws", "root": str(tiny_jigsaws_root),
                                      "tasks": ["Suturing"]}, folds=("B", "C"), head_epochs=3)
    return plan_suite(suite, device="cpu")[1]


def test_work_is_counted_from_the_real_frames(tiny_plan) -> None:
    from gesturebench import create_dataset

    work = stage_work(tiny_plan)
    stage = next(s for s in tiny_plan.stages.values() if s.kind == "extract")
    ds = create_dataset("jigsaws", root=stage.spec.dataset.root, tasks=["Suturing"])
    n = {v.id: v.n_frames for v in ds.videos()}
    assert work[stage.id]["frames"] == sum(n[v] for v in stage.spec.videos) > 0
    for s in tiny_plan.stages.values():
        if s.kind == "fit":
            assert work[s.id]["frame_epochs"] == 3 * sum(n[v] for v in s.spec.train)
        if s.kind == "score":
            assert work[s.id]["frames"] == sum(n[v] for v in s.spec.test)


def test_estimate_divides_work_by_the_calibrated_rates(tiny_plan) -> None:
    rates = {"grab": 1000.0, "decode": 250.0, "encode:clip-vit-b16": 50.0,
             "fit:mstcn++": 2000.0, "predict:mstcn++": 10_000.0}
    cal = Calibration("test", "cpu", 2, {k: {"value": v} for k, v in rates.items()})
    work = stage_work(tiny_plan)
    est = estimate_plan(tiny_plan, cal, work)
    want: dict[str, float] = {}
    for w in work.values():
        if w["kind"] == "extract":
            decode = (w["frames"] / 1000 + w["converted"] * (1 / 250 - 1 / 1000)) / 2
            s = max(decode, w["inputs"] / 50)
        elif w["kind"] == "fit":
            s = w["frame_epochs"] / 2000
        else:
            s = w["frames"] / 10_000
        want[w["kind"]] = want.get(w["kind"], 0.0) + s
    for kind, seconds in want.items():
        assert est.kinds[kind]["hours"] * 3600 == pytest.approx(seconds)
    assert est.hours * 3600 == pytest.approx(sum(want.values()))
    # two folds share one extraction: without sharing each cell would extract again
    extract_s = want["extract"]
    assert est.unshared_hours * 3600 == pytest.approx(sum(want.values()) + extract_s)
    slow = Calibration("slow", "cpu", 2, {**cal.rates, "encode:clip-vit-b16": {"value": 5.0}})
    assert estimate_plan(tiny_plan, slow, work).kinds["extract"]["hours"] > \
        est.kinds["extract"]["hours"]
    missing = Calibration("none", "cpu", 1, {"decode": {"value": 100.0}})
    partial = estimate_plan(tiny_plan, missing, work)
    assert "encode:clip-vit-b16" in partial.missing and partial.kinds["fit"]["unknown"] == 2


def test_bad_calibration_files_are_one_line_errors(tmp_path) -> None:
    bad = tmp_path / "cal.json"
    bad.write_text('{"schema": 1,\n "rates": {"decode": }}')
    with pytest.raises(GestureBenchError, match=r"cal\.json:2: not JSON"):
        load_calibration(bad)
    bad.write_text(json.dumps({"schema": 1, "rates": {"decode": {"value": "fast"}}}))
    with pytest.raises(GestureBenchError, match=r"rates\.decode: needs a numeric"):
        load_calibration(bad)
    with pytest.raises(GestureBenchError, match=r"unknown GPU class 'h900' \(did you mean 'h100'\?\); known: a40, h100"):
        gpu_class("h900")


def test_calibrate_writes_a_file_the_estimate_reads(tmp_path, tiny_jigsaws_root,
                                                    monkeypatch, capsys) -> None:
    bp = {"name": "bridge-prompt-vit-b16", "weights": "random", "preset": "tiny", "epochs": 1,
          "batch_size": 2, "warmup_epochs": 0}
    suite = write_tiny_suite(tmp_path / "suite.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}, bp],
                             dataset={"name": "jigsaws", "root": str(tiny_jigsaws_root),
                                      "tasks": ["Suturing"]}, head_epochs=1)
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(suite), "--device", "cpu", "--seconds", "0.05",
                 "--encoder-option", "preset=tiny", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    # off a terminal: one line per measurement, as it goes
    assert [line.split(":")[1].strip() for line in err.splitlines()
            if line.startswith("calibrate: ") and "encoders," not in line] == [
        "decode", "encoder clip-vit-b16", "tuning clip-vit-b16", "encoder bridge-prompt-vit-b16",
        "tuning bridge-prompt-vit-b16", "head mstcn++"]
    cal = load_calibration(out)
    doc = json.loads(out.read_text())
    assert cal.device == "cpu" and cal.workers >= 1 and doc["complete"] and doc["set"] == "quick"
    assert cal.cores is not None and cal.cores >= 1
    tiny = variant("clip-vit-b16", {"preset": "tiny"})  # the suite's entry, as measured
    tiny_bp = variant("bridge-prompt-vit-b16", {k: v for k, v in bp.items() if k != "name"})
    assert tiny.startswith("clip-vit-b16[") and variant("mstcn++", {"epochs": 1}) == "mstcn++"
    for key in ("grab", "decode", f"encode:{tiny}", f"tune:bridge-prompt:{tiny_bp}",
                "fit:mstcn++", "predict:mstcn++"):
        assert cal.rates[key]["value"] > 0, key
        assert cal.rates[key]["basis"] == "measured" and "measured on" in \
            cal.rates[key]["source"]
    assert not any(k.startswith("train:") for k in cal.rates)  # the image tower alone: gone
    assert cal.rates[f"encode:{tiny}"]["threads"] >= 1  # the model's threads in the stage
    tune = cal.rates[f"tune:bridge-prompt:{tiny_bp}"]
    assert tune["fixed_s"] >= 0 and tune["per_frame_s"] >= 0
    fit = cal.rates["fit:mstcn++"]
    assert {"fixed_s", "per_step_s", "per_frame_s"} <= set(fit)
    assert cal.rates["grab"]["value"] > cal.rates["decode"]["value"]  # grab is part of decode
    monkeypatch.setenv("GESTUREBENCH_CALIBRATION", str(out))
    capsys.readouterr()
    assert main(["run", str(suite), "--dry-run", "--estimate", "--json"]) == 0
    mine, a40 = json.loads(capsys.readouterr().out)["estimate"]
    assert mine["calibration"] == "this machine" and not mine["missing_rates"]
    assert mine["kinds"]["tune"]["hours"] > 0
    assert mine["hours"] > 0 and a40["calibration"] == "a40"
    assert main(["run", str(suite), "--estimate"]) == 2  # only with --dry-run


def test_an_interrupted_calibration_keeps_what_it_measured(tmp_path, tiny_jigsaws_root,
                                                           monkeypatch) -> None:
    from gesturebench.commands import calibrate

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(calibrate, "measure_head", interrupted)
    suite = write_tiny_suite(tmp_path / "suite.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                             dataset={"name": "jigsaws", "root": str(tiny_jigsaws_root),
                                      "tasks": ["Suturing"]}, head_epochs=1)
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(suite), "--device", "cpu", "--seconds", "0.05", "--out",
                 str(out)]) == 130  # Ctrl-C
    doc = json.loads(out.read_text())
    assert doc["complete"] is False and "interrupted" in " ".join(doc["notes"])
    assert {"grab", "decode"} <= set(doc["rates"])
    assert any(k.startswith("encode:clip-vit-b16") for k in doc["rates"])
    assert load_calibration(out).rate("decode") is not None  # --estimate reads it as it is


def test_shipped_gpu_classes_mark_every_figure() -> None:
    from gesturebench.stages.estimate import gpu_classes

    assert {"a40", "h100"} <= set(gpu_classes())
    for name in gpu_classes():
        for key, entry in gpu_class(name).rates.items():
            assert entry.get("basis") in ("measured", "assumed"), (name, key)
            assert len(entry.get("source", "")) > 20, (name, key)
            # an assumed entry marks each of its terms; a measured one (calibrate --class-name)
            # has them all from the one measurement its source describes
            for term in ("fixed", "per_step", "per_epoch", "start", "reading"):
                if (f"{term}_s" in entry or term in entry) and entry["basis"] == "assumed":
                    assert entry.get(f"{term}_basis") in ("measured", "assumed"), (name, key)
                    assert len(entry.get(f"{term}_source", "")) > 20, (name, key)
        assert all("fixed_s" in e for k, e in gpu_class(name).rates.items()
                   if k.split(":")[0] in ("encode", "tune", "fit", "predict")), name
    assert "text tower dominates" not in json.dumps(gpu_class("a40").rates)


def test_paper_estimate_on_the_h100_class(no_calibration) -> None:
    _, plan = plan_suite(ROOT / "suites" / "paper.yaml", dry_run=True)
    work = stage_work(plan)
    a40, h100 = (estimate_plan(plan, gpu_class(n), work) for n in ("a40", "h100"))
    assert not h100.missing and 0 < h100.hours < a40.hours


def test_fit_and_tune_are_modelled_per_step(tiny_plan) -> None:
    """A fixed cost per stage, per optimiser step and per frame: a longer fit costs the
    slope, and a many-video fit pays the per-step cost for each video."""
    cal = Calibration("test", "cpu", 1, {
        "fit:mstcn++": {"value": 1000.0, "fixed_s": 2.0, "per_step_s": 0.5,
                        "per_frame_s": 0.001},
        "predict:mstcn++": {"value": 1.0}, "decode": {"value": 1.0},
        "encode:clip-vit-b16": {"value": 1.0}})
    work = stage_work(tiny_plan)
    for w in work.values():
        if w["kind"] == "fit":
            videos = len(tiny_plan.stages[next(k for k, v in work.items() if v is w)]
                         .spec.train)
            assert w["steps"] == 3 * videos
            assert stage_seconds(w, cal)[0] == pytest.approx(
                2.0 + 0.5 * w["steps"] + 0.001 * w["frame_epochs"])


def test_extract_and_score_pay_a_fixed_cost_per_stage(tiny_plan) -> None:
    """Building the encoder (extract) and the head (score) costs the same whatever the
    stage's size: ``fixed_s`` is added once per stage, the frames cost their rate."""
    rates = {"grab": {"value": 1000.0}, "decode": {"value": 250.0},
             "encode:clip-vit-b16": {"value": 50.0, "fixed_s": 3.0},
             "fit:mstcn++": {"value": 2000.0},
             "predict:mstcn++": {"value": 10_000.0, "fixed_s": 0.5, "per_frame_s": 0.002}}
    cal = Calibration("test", "cpu", 2, rates)
    bare = Calibration("bare", "cpu", 2, {**rates,
                                          "encode:clip-vit-b16": {"value": 50.0},
                                          "predict:mstcn++": {"value": 10_000.0}})
    work = stage_work(tiny_plan)
    kinds = {w["kind"] for w in work.values()}
    assert {"extract", "score"} <= kinds
    for w in work.values():
        got, without = stage_seconds(w, cal)[0], stage_seconds(w, bare)[0]
        if w["kind"] == "extract":
            assert got == pytest.approx(without + 3.0)
        elif w["kind"] == "score":
            assert got == pytest.approx(0.5 + 0.002 * w["frames"])  # the slope, not 1/value
            assert without == pytest.approx(w["frames"] / 10_000)
        else:
            assert got == pytest.approx(without)


def test_on_a_cpu_decoders_and_the_model_share_the_cores(tiny_plan) -> None:
    """Two decoders and a model on two cores cannot each have a core: a CPU calibration
    that says how many cores it had counts the stage's CPU seconds over them; a GPU class
    (the model on the GPU) and an older file without ``cores`` take the longer of the two."""
    work = stage_work(tiny_plan)
    w = next(w for w in work.values() if w["kind"] == "extract")
    rates = {"grab": {"value": 1000.0}, "decode": {"value": 250.0}}
    decode = w["frames"] / 1000 + w["converted"] * (1 / 250 - 1 / 1000)
    model = 0.4 * decode  # each alone fits in its own core's time; together they do not
    alone = max(decode / 2, model)

    def seconds(device: str, cores: int | None, threads: int = 1) -> float:
        r = {**rates, "encode:clip-vit-b16": {"value": w["inputs"] / model,
                                              "threads": threads}}
        return stage_seconds(w, Calibration("t", device, 2, r, cores=cores))[0]

    assert seconds("cpu", None) == pytest.approx(alone)
    assert seconds("cuda", 2) == pytest.approx(alone)
    assert seconds("cpu", 2) == pytest.approx(max(alone, (decode + model) / 2))
    assert seconds("cpu", 2) > alone  # the tiny plan's stage needs both cores' worth
    assert seconds("cpu", 1) == pytest.approx(decode + model)
    assert seconds("cpu", 2, threads=2) == pytest.approx(max(alone, (decode + 2 * model) / 2))
    assert seconds("cpu", 64) == pytest.approx(alone)  # enough cores: the longer of the two


def test_calibration_cores_must_be_a_whole_number(tmp_path) -> None:
    bad = tmp_path / "cal.json"
    for cores in (0, 1.5, "2", True):
        bad.write_text(json.dumps({"schema": 1, "cores": cores,
                                   "rates": {"decode": {"value": 1.0}}}))
        with pytest.raises(GestureBenchError, match=r"cal\.json: \"cores\" must be"):
            load_calibration(bad)
    bad.write_text(json.dumps({"schema": 1, "cores": 2, "rates": {"decode": {"value": 1.0}}}))
    assert load_calibration(bad).cores == 2


def test_decoding_is_scaled_to_the_datasets_frame_size(tiny_plan) -> None:
    """Decode rates measured at one frame size, with a cost per pixel, are counted at the
    size of the dataset's own videos (read from a video's header)."""
    from gesturebench import create_dataset
    from gesturebench.data.video import probe

    work = stage_work(tiny_plan)
    stage = next(s for s in tiny_plan.stages.values() if s.kind == "extract")
    w = work[stage.id]
    ds = create_dataset("jigsaws", root=stage.spec.dataset.root, tasks=["Suturing"])
    info = probe(ds.video(stage.spec.videos[0]).path)
    assert w["pixels"] == info.width * info.height != 307_200
    flat = {"grab": {"value": 1000.0}, "decode": {"value": 250.0},
            "encode:clip-vit-b16": {"value": 1e9}}
    sized = {"grab": {"value": 1000.0, "pixels": 307_200, "per_pixel_s": 1e-9},
             "decode": {"value": 250.0, "pixels": 307_200, "per_pixel_s": 4e-9},
             "encode:clip-vit-b16": {"value": 1e9}}
    at = {name: stage_seconds(w, Calibration(name, "cpu", 1, rates))[0]
          for name, rates in (("flat", flat), ("sized", sized))}
    d = w["pixels"] - 307_200
    grab, decode = 1 / 1000 + 1e-9 * d, 1 / 250 + 4e-9 * d
    assert at["flat"] == pytest.approx(w["frames"] / 1000 + w["converted"] * (1 / 250 - 1 / 1000))
    assert at["sized"] == pytest.approx(w["frames"] * grab + w["converted"] * (decode - grab))
    assert at["sized"] != pytest.approx(at["flat"])


def test_tuning_counts_reading_its_clips(tiny_plan, tmp_path,
                                                                tiny_jigsaws_root) -> None:
    """Each clip seeks to its first frame (after one hashing pass over its video), so
    reading grows with a video's length: counted at the decode rates (added on a CPU), left
    out of a rate marked ``"reading": "not counted"``."""
    from gesturebench.stages.estimate import _clip_grabs, _windows

    bp = {"name": "bridge-prompt-vit-b16", "weights": "random", "preset": "tiny", "epochs": 2,
          "warmup_epochs": 0}
    suite = write_tiny_suite(tmp_path / "suite.yaml", [bp],
                             dataset={"name": "jigsaws", "root": str(tiny_jigsaws_root),
                                      "tasks": ["Suturing"]}, folds=("B",), head_epochs=1)
    work = stage_work(plan_suite(suite, device="cpu")[1])
    (w,) = [w for w in work.values() if w["kind"] == "tune"]
    assert w["grabs"] > w["window_frames"] > 0 and w["pixels"]
    assert w["hashed"] == w["frames"]
    assert _clip_grabs(4000, 4) == pytest.approx(2 * _clip_grabs(2000, 4), rel=0.05)
    step = {"value": 100.0, "fixed_s": 1.0, "per_epoch_s": 0.5}
    rates = {"grab": {"value": 1000.0}, "decode": {"value": 250.0}}
    cpu = Calibration("cpu", "cpu", 2, {**rates, "tune:bridge-prompt": step})
    whole = Calibration("paper", "cuda", 2, {**rates, "tune:bridge-prompt":
                                             {**step, "reading": "not counted"}})
    steps = 1.0 + 0.5 * w["epochs"] + w["window_frames"] / 100
    reading = (w["grabs"] / 1000 + w["window_frames"] * (1 / 250 - 1 / 1000)
               + w["hashed"] / 250)
    assert w["readers"] == 2  # Bridge-Prompt reads the next batch in 2 threads by default
    alone = {**w, "readers": 0}  # an encoder that reads its clips inside the step
    assert stage_seconds(alone, cpu)[0] == pytest.approx(steps + reading)
    # without the cores it had, a calibration cannot share them: added, as before
    assert stage_seconds(w, cpu)[0] == pytest.approx(steps + reading)
    for cores, threads in ((2, 1), (2, 2), (1, 1), (16, 1)):
        shared = Calibration("cpu", "cpu", 2, cpu.rates, cores=cores, threads=threads)
        want = 1.0 + max(steps - 1.0, reading / 2,
                         ((steps - 1.0) * threads + reading) / cores)
        assert stage_seconds(w, shared)[0] == pytest.approx(want), (cores, threads)
        assert stage_seconds(alone, shared)[0] == pytest.approx(steps + reading)
    assert stage_seconds(w, whole)[0] == pytest.approx(steps)
    # windows as the sampler places them: one every 16 x stride frames, the last padded
    assert _windows(256, 16) == 1 and _windows(257, 16) == 2 and _windows(0, 4) == 0
    # the first from the video's start (it starts within NEAR_START), the second after a seek
    assert _clip_grabs(100, 4) == 61 + 36  # windows 0-60 and 64-99 (the last padded)


def test_calibrate_says_why_an_encoder_without_pixels_is_not_timed() -> None:
    """An encoder that reads no pixels has no batch path for calibrate to time: the line
    that ``calibrate`` prints as skipped says so, rather than an empty NotImplementedError."""
    from gesturebench.commands.calibrate import measure_encoder, measure_tune

    with pytest.raises(GestureBenchError, match="jigsaws-kinematics reads no pixels"):
        measure_encoder("jigsaws-kinematics", "cpu", "fp32", 0.01)
    with pytest.raises(GestureBenchError, match=r"reads no pixels: its tuning \(standardise\)"):
        measure_tune("jigsaws-kinematics", "cpu")
    assert measure_tune("jigsaws-kinematics", "cpu", {"standardise": "none"}) == {}


@pytest.mark.parametrize(("args", "message"), [
    (["--dry-run", "--estimate", "a4O"], "unknown GPU class 'a4O' (did you mean 'a40'?); known: "
                                          "a40, h100"),
    (["--json"], "--json goes with --dry-run"),
    (["--estimate", "a40"], "--estimate goes with --dry-run"),
])
def test_dry_run_flags_are_checked_before_anything_is_printed(tmp_path, tiny_jigsaws_root,
                                                              capsys, args, message) -> None:
    suite = write_tiny_suite(tmp_path / "suite.yaml",
                             [{"name": "clip-vit-b16", "weights": "random", "preset": "tiny"}],
                             dataset={"name": "jigsaws", "root": str(tiny_jigsaws_root),
                                      "tasks": ["Suturing"]}, folds=("B",), head_epochs=1)
    assert main(["run", str(suite), "--out", str(tmp_path / "run"), *args]) == 2
    out = capsys.readouterr()
    assert out.out == "" and out.err.strip() == f"error: {message}"
    assert not (tmp_path / "run").exists()
