"""Parallel decoding in the extract stage: several decoder processes, one model, features
identical to one decoder's, memory bounded by workers x depth."""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path

import cv2
import numpy as np
import pytest

from gesturebench import create_encoder
from gesturebench.data.decoder_pool import DECODE_CHUNK
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import Video
from gesturebench.stages import extract as ex
from gesturebench.stages.extract import ExtractStats, extract_video, extract_videos

LENGTHS = (13, 30, 7, 22, 41)


def write_video(path: Path, n_frames: int, width: int = 48, height: int = 40) -> Path:
    """Frames that all differ: a square moving over a changing grey."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (width, height))
    for i in range(n_frames):
        frame = np.full((height, width, 3), (20 + 11 * i) % 256, np.uint8)
        x = (3 * i) % (width - 10)
        frame[10:20, x:x + 10] = (255, 40, 10 * i % 256)
        writer.write(frame)
    writer.release()
    return path


def make_video(root: Path, name: str, n_frames: int, claimed: int | None = None) -> Video:
    path = write_video(root / f"{name}.avi", n_frames)
    return Video(name, "Suturing", "B", "001", path, 30.0, claimed or n_frames)


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> list[Video]:
    root = tmp_path_factory.mktemp("videos")
    return [make_video(root, f"v{k}", n) for k, n in enumerate(LENGTHS)]


@functools.cache
def tiny(name: str):
    return create_encoder(name, weights="random", preset="tiny")


def run(encoder, videos, **options) -> tuple[dict[str, np.ndarray], ExtractStats]:
    stats = ExtractStats()
    out = {v.id: a for v, a in extract_videos(encoder, videos, stats=stats, **options)}
    return out, stats


@pytest.mark.parametrize("name", ["clip-vit-b16", "clip-rn50", "i3d-r50"])
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_features_are_identical_for_any_number_of_workers(name, precision, videos) -> None:
    enc = tiny(name)
    # batch 5 mixes videos in most batches, and each worker count mixes them differently
    one, stats1 = run(enc, videos, stride=2, batch_size=5, precision=precision, workers=1)
    assert stats1.workers == 1 and set(one) == {v.id for v in videos}
    for workers in (2, 3):
        many, stats = run(enc, videos, stride=2, batch_size=5, precision=precision,
                          workers=workers)
        assert stats.workers == workers
        for vid, features in one.items():
            np.testing.assert_array_equal(many[vid], features, err_msg=f"{vid}, {workers}")
    # and one video alone gives the same features as it does among others
    alone = extract_video(enc, videos[1], stride=2, batch_size=5, precision=precision)
    np.testing.assert_array_equal(alone, one[videos[1].id])
    assert alone.shape == (-(-LENGTHS[1] // 2), enc.spec.feature_dim)


def test_every_frame_is_decoded_once_and_batches_are_full(videos) -> None:
    enc = tiny("clip-vit-b16")
    _, stats = run(enc, videos, stride=1, batch_size=8, precision="fp32", workers=2)
    total = sum(LENGTHS)
    assert stats.frames_decoded == total and stats.inputs == total
    assert stats.batches == -(-total // 8) and stats.padded == stats.batches * 8 - total


@pytest.mark.parametrize("name", ["clip-rn50", "i3d-r50"])
def test_memory_is_bounded_by_workers_and_depth_not_video_length(name, tmp_path) -> None:
    enc = tiny(name)
    spec = enc.spec
    peaks = {}
    for n in (40, 400):
        pair = [make_video(tmp_path, f"a{n}", n), make_video(tmp_path, f"b{n}", n)]
        out, stats = run(enc, pair, batch_size=4, precision="fp32", workers=2, depth=2)
        assert all(len(f) == n for f in out.values())
        # what the queues can hold: workers x depth chunks, set before anything is decoded
        assert stats.frames_in_flight == 2 * 2 * DECODE_CHUNK
        peaks[n] = stats.peak_frames_held
    # what this process holds: one batch, and per video a clip's span plus one chunk (how
    # close it comes depends on how the two decoders' messages interleave)
    span = (spec.frames_per_clip - 1) * spec.clip_stride + 1 if spec.frames_per_clip > 1 else 0
    bound = 4 * spec.frames_per_clip + 2 * (span + DECODE_CHUNK)
    assert 0 < peaks[40] <= bound and 0 < peaks[400] <= bound < 400


def test_a_video_that_breaks_is_a_one_line_error_and_the_pool_recovers(videos,
                                                                         tmp_path) -> None:
    enc = tiny("clip-rn50")
    broken = make_video(tmp_path, "broken", 10, claimed=25)  # the header promises more
    with pytest.raises(DataError, match=r"broken\.avi: video ends before frame 10"):
        run(enc, [videos[0], broken, videos[1]], batch_size=4, workers=2)
    again, _ = run(enc, videos[:2], batch_size=4, precision="fp32", workers=2)
    want, _ = run(enc, videos[:2], batch_size=4, precision="fp32", workers=1)
    for vid in want:
        np.testing.assert_array_equal(again[vid], want[vid])


def test_a_bad_encoder_output_stops_the_decoders(videos) -> None:
    class Wrong:
        spec, module, batch_size = tiny("clip-rn50").spec, tiny("clip-rn50").module, 4

        def encode(self, batch):
            return batch[:, :2, 0, 0]

    with pytest.raises(GestureBenchError, match="encode returned"):
        run(Wrong(), videos, workers=2)
    assert decoders_running() == []


def decoders_running() -> list[int]:
    """Pids of this process's decoder children that are still running."""
    import psutil

    out = []
    for child in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.NoSuchProcess, psutil.AccessDenied):
            if child.status() != psutil.STATUS_ZOMBIE and any(
                    "decoder_main" in part for part in child.cmdline()):
                out.append(child.pid)
    return out


def test_no_decoder_process_outlives_its_extraction(videos, tmp_path) -> None:
    enc = tiny("clip-rn50")
    run(enc, videos[:2], batch_size=4, precision="fp32", workers=2)
    assert decoders_running() == []  # a finished extraction
    broken = make_video(tmp_path, "broken", 10, claimed=25)
    with pytest.raises(DataError):
        run(enc, [videos[0], broken], batch_size=4, precision="fp32", workers=2)
    assert decoders_running() == []  # one that failed on its data
    stream = ex.extract_videos(enc, videos, batch_size=4, precision="fp32", workers=2)
    next(stream)
    assert decoders_running()  # while it runs, its decoders do
    stream.close()
    assert decoders_running() == []  # one abandoned half-way


def test_empty_videos_and_more_workers_than_videos(videos, tmp_path) -> None:
    enc = tiny("clip-rn50")
    empty = Video("empty", "Suturing", "B", "001", videos[0].path, 30.0, 0)
    out, stats = run(enc, [empty, videos[2]], workers=8, precision="fp32")
    assert out["empty"].shape == (0, 64) and out[videos[2].id].shape == (LENGTHS[2], 64)
    assert stats.workers == 1  # one video to decode: one decoder


def test_default_workers_follow_cores_and_device(monkeypatch) -> None:
    monkeypatch.setattr(ex.os, "sched_getaffinity", lambda pid: set(range(16)), raising=False)
    assert ex.default_workers("cuda") == 8 and ex.default_workers("cuda:1") == 8
    assert ex.default_workers("cpu") == 4
    monkeypatch.setattr(ex.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert ex.default_workers("cuda") == 1 and ex.default_workers("cpu") == 2
    monkeypatch.setattr(ex.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert ex.default_workers("cpu") == 1


def test_suite_extract_workers_is_validated(tmp_path) -> None:
    from gesturebench.suite import ExtractConfig, SuiteError, load_suite

    assert ExtractConfig().workers is None and ExtractConfig(workers=3).workers == 3
    suite = tmp_path / "s.yaml"
    suite.write_text("name: s\ndataset: {name: synthetic, root: auto}\n"
                     "extract: {stride: 1,\n          workers: 0}\n"
                     "experiments:\n  - {name: e, protocol: within-task, encoders: [x]}\n")
    with pytest.raises(SuiteError, match=r"s\.yaml:4: extract\.workers"):
        load_suite(suite)



def test_a_small_model_runs_on_one_thread_beside_the_decoders(videos) -> None:
    import torch

    from gesturebench.stages.extract import SMALL_MODEL_PARAMETERS, model_threads

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        big = torch.nn.Linear(SMALL_MODEL_PARAMETERS // 1000, 1000)
        assert model_threads(big, "cpu") == 2 and model_threads(big, "cuda") == 2
        assert model_threads(tiny("clip-rn50").module, "cpu") == 1
        _, stats = run(tiny("clip-rn50"), videos[:2], workers=2, precision="fp32")
        assert stats.model_threads == 1 and torch.get_num_threads() == 2  # restored
    finally:
        torch.set_num_threads(before)
