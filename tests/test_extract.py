"""The extract stage: streamed, batched features; the feature cache; the ``extract`` command."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from gesturebench import create_encoder, plugins
from gesturebench.cache import Cache
from gesturebench.cli import main
from gesturebench.data.decoder_pool import clip_indices, output_indices
from gesturebench.data.video import read_frames
from gesturebench.errors import GestureBenchError
from gesturebench.hookspecs import hookimpl
from gesturebench.interfaces import UNLABELED, Dataset, Fold, Gesture, Video, Vocabulary
from gesturebench.stages.extract import (
    FeatureStore,
    encoder_key,
    extract_video,
)

NAMES = ("clip-vit-b16", "clip-rn50", "i3d-r50", "resnet3d")
N_FRAMES = 13


def write_video(path: Path, n_frames: int, *, width: int = 48, height: int = 40) -> Path:
    """A small MJPG video whose frames all differ (a moving square on a changing grey)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (width, height))
    assert writer.isOpened()
    for i in range(n_frames):
        frame = np.full((height, width, 3), (20 + 11 * i) % 256, np.uint8)
        x = (3 * i) % (width - 10)
        frame[10:20, x:x + 10] = (255, 40, 10 * i % 256)
        writer.write(frame)
    writer.release()
    return path


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Video:
    path = write_video(tmp_path_factory.mktemp("video") / "Suturing_B001.avi", N_FRAMES)
    return Video("Suturing_B001", "Suturing", "B", "001", path, 30.0, N_FRAMES)


@functools.cache
def tiny(name: str, **options: object):
    return create_encoder(name, weights="random", preset="tiny", **options)


class CountingEncoder:
    """Wraps an encoder and counts ``encode`` calls (the model runs)."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0
        self.spec, self.batch_size = inner.spec, getattr(inner, "batch_size", 64)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def encode(self, batch):
        self.calls += 1
        return self.inner.encode(batch)


def expected_features(encoder, video: Video, frames: list[int]) -> np.ndarray:
    """What one feature should be, computed the slow way: decode, normalise, encode."""
    spec = encoder.spec
    mean = torch.tensor(spec.mean).view(3, 1, 1)
    std = torch.tensor(spec.std).view(3, 1, 1)
    rows = []
    for t in frames:
        if spec.frames_per_clip == 1:
            idx = [t]
        else:
            idx = clip_indices(np.array([t]), video.n_frames, spec.frames_per_clip,
                               spec.clip_stride)[0].tolist()
        pixels = torch.from_numpy(read_frames(video.path, idx, spec.input_size)).float() / 255
        x = (pixels.permute(0, 3, 1, 2) - mean) / std  # (T, 3, S, S)
        x = x[:1] if spec.frames_per_clip == 1 else x.permute(1, 0, 2, 3).unsqueeze(0)
        with torch.inference_mode():
            rows.append(encoder.encode(x.contiguous()).float().numpy()[0])
    return np.stack(rows)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = a.astype(np.float64), b.astype(np.float64)
    return (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)


# ---- indices -------------------------------------------------------------------------------


def test_output_and_clip_indices() -> None:
    assert output_indices(10, 3).tolist() == [0, 3, 6, 9]
    assert len(output_indices(N_FRAMES, 4)) == math.ceil(N_FRAMES / 4)
    clips = clip_indices(np.array([0, 5, 9]), 10, 4, 2)
    assert clips.tolist() == [[0, 0, 0, 2], [1, 3, 5, 7], [5, 7, 9, 9]]  # centred, clamped
    with pytest.raises(GestureBenchError):
        output_indices(10, 0)


# ---- extraction ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_extract_video_matches_frame_by_frame_encoding(name: str, video: Video) -> None:
    enc = tiny(name)
    feats = extract_video(enc, video, stride=1, batch_size=4, precision="fp32")
    assert feats.shape == (N_FRAMES, enc.spec.feature_dim) and feats.dtype == np.float16
    assert np.isfinite(feats).all()
    probe = [0, 1, 7, N_FRAMES - 1]  # both ends exercise the clamped clips
    want = expected_features(enc, video, probe)
    np.testing.assert_allclose(feats[probe].astype(np.float32), want, rtol=2e-2, atol=2e-2)
    assert cosine(feats[probe], want).min() > 0.999
    strided = extract_video(enc, video, stride=3, batch_size=5, precision="fp32")
    assert strided.shape == (math.ceil(N_FRAMES / 3), enc.spec.feature_dim)
    np.testing.assert_allclose(strided.astype(np.float32), feats[::3].astype(np.float32),
                               rtol=1e-2, atol=1e-2)


@pytest.mark.parametrize("name", NAMES)
def test_bf16_and_fp32_features_agree(name: str, video: Video) -> None:
    enc = tiny(name)
    fp32 = extract_video(enc, video, stride=2, precision="fp32")
    bf16 = extract_video(enc, video, stride=2, precision="bf16")
    assert cosine(fp32, bf16).min() > 0.99


def test_video_modes_extract_per_frame(video: Video) -> None:
    for temporal in ("single", "repeat"):
        enc = tiny("i3d-r50", temporal=temporal)
        feats = extract_video(enc, video, stride=4, precision="fp32")
        assert feats.shape == (math.ceil(N_FRAMES / 4), 256)
        want = expected_features(enc, video, [4])
        assert cosine(feats[1:2], want).min() > 0.999


def test_bad_device_and_precision_are_one_line_errors(video: Video,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    enc = tiny("clip-rn50")
    with pytest.raises(GestureBenchError, match="precision"):
        extract_video(enc, video, precision="fp8")
    with pytest.raises(GestureBenchError, match="unknown device 'tpu'"):
        extract_video(enc, video, device="tpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # any machine, GPU or not
    with pytest.raises(GestureBenchError, match="'cuda' requested but no CUDA GPU is visible"):
        extract_video(enc, video, device="cuda")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_extraction_on_a_gpu_gives_the_cpu_features(video: Video) -> None:
    enc = tiny("clip-rn50")
    cpu = extract_video(enc, video, precision="fp32")
    gpu = extract_video(enc, video, device="cuda", precision="fp32")
    assert gpu.shape == cpu.shape and np.isfinite(gpu).all()
    assert cosine(gpu, cpu).min() > 0.999


def test_empty_video_gives_no_rows(video: Video) -> None:
    empty = Video(video.id, video.task, video.user, video.trial, video.path, 30.0, 0)
    assert extract_video(tiny("clip-rn50"), empty).shape == (0, 64)


# ---- keys and cache ------------------------------------------------------------------------


def test_encoder_key_follows_content_not_names(tmp_path: Path) -> None:
    a = tiny("clip-rn50")
    assert encoder_key(a) == encoder_key(tiny("clip-rn50", feature="proj"))  # same features
    assert encoder_key(a) != encoder_key(tiny("clip-rn50", seed=1))
    assert encoder_key(a) != encoder_key(tiny("clip-vit-b16"))
    state = a.model.state_dict()
    p1, p2 = tmp_path / "one" / "w.pt", tmp_path / "two" / "w.pt"
    for p in (p1, p2):
        p.parent.mkdir()
        torch.save(state, p)
    k1 = encoder_key(create_encoder("clip-rn50", weights=str(p1), preset="tiny"))
    k2 = encoder_key(create_encoder("clip-rn50", weights=str(p2), preset="tiny"))
    assert k1 == k2  # the same file in two places
    assert k1 != encoder_key(a)  # random:0 and the file are told apart by sha256


@pytest.mark.parametrize("name", NAMES)
def test_second_extraction_is_served_from_the_cache(name: str, video: Video,
                                                    tmp_path: Path) -> None:
    enc = CountingEncoder(tiny(name))
    store = FeatureStore(Cache(tmp_path / "cache"))
    first = store.get_or_extract(enc, video, stride=2)
    runs = enc.calls
    assert runs > 0 and store.encoder_calls == 1
    second = FeatureStore(Cache(tmp_path / "cache")).get_or_extract(enc, video, stride=2)
    assert enc.calls == runs  # no model run
    np.testing.assert_array_equal(first, second)
    assert second.shape == (math.ceil(N_FRAMES / 2), enc.spec.feature_dim)
    third = store.get_or_extract(enc, video, stride=3)  # another stride is another entry
    assert store.encoder_calls == 2 and third.shape[0] == math.ceil(N_FRAMES / 3)


def test_corrupted_cache_entry_is_detected_and_recomputed(video: Video, tmp_path: Path) -> None:
    enc = CountingEncoder(tiny("clip-vit-b16"))
    cache = Cache(tmp_path / "cache")
    store = FeatureStore(cache)
    first = store.get_or_extract(enc, video)
    (entry,) = list((tmp_path / "cache" / "features").glob("*/*"))
    array_file = entry / "array.npy"
    raw = bytearray(array_file.read_bytes())
    raw[-7] ^= 0xFF  # flip bits in the last feature
    array_file.write_bytes(bytes(raw))
    runs = enc.calls
    again = store.get_or_extract(enc, video)
    assert cache.stats["features.corrupt"] == 1
    assert enc.calls > runs and store.encoder_calls == 2
    np.testing.assert_array_equal(first, again)
    assert FeatureStore(cache).get_or_extract(enc, video) is not None and cache.stats[
        "features.hit"] == 1


# ---- the extract command ---------------------------------------------------------------------

VOCAB = Vocabulary((Gesture("G1", "reaching for needle with right hand", "Gesture 1"),
                    Gesture("G2", "positioning needle", "Gesture 2")))


class TinyDataset(Dataset):
    """Three users' videos of one task, with unlabeled lead-in and tail frames."""

    name = "tiny-test"

    def __init__(self, root: str, unlabeled: str = "drop") -> None:
        self.root = Path(root)
        self.unlabeled = unlabeled
        self._videos = []
        for k, user in enumerate("BCD"):
            n = 12 + k
            path = self.root / f"Suturing_{user}001.avi"
            if not path.exists():
                write_video(path, n)
            self._videos.append(Video(f"Suturing_{user}001", "Suturing", user, "001", path,
                                      30.0, n))

    @property
    def tasks(self) -> tuple[str, ...]:
        return ("Suturing",)

    def videos(self) -> list[Video]:
        return list(self._videos)

    def labels(self, video: Video) -> np.ndarray:
        y = np.full(video.n_frames, UNLABELED, dtype=np.int64)
        y[2:7] = 0
        y[7:video.n_frames - 2] = 1
        return y

    def vocabulary(self, task: str) -> Vocabulary:
        return VOCAB

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        ids = [v.id for v in self._videos]
        return [Fold(v.user, task, tuple(i for i in ids if i != v.id), (v.id,))
                for v in self._videos]


class _TestPlugin:
    @hookimpl
    def gesturebench_register_datasets(self, register) -> None:
        register("tiny-test", TinyDataset, summary="test videos")


@pytest.fixture
def with_test_dataset():
    host = plugins.PluginHost()
    host.register(_TestPlugin(), name="tiny-test-plugin")
    plugins.reset(host)
    yield
    plugins.reset(None)


def run_cli(*argv: str) -> int:
    return main(["extract", *argv, "--quiet"])


def test_extract_command_exports_the_mstcn_layout(with_test_dataset, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    common = ["--encoder", "clip-rn50", "--weights", "random", "--option", "preset=tiny",
              "--dataset", "tiny-test", "--root", str(tmp_path / "data"),
              "--cache", str(tmp_path / "cache")]
    out = tmp_path / "mstcn"
    assert run_cli(*common, "--export", str(out), "--format", "mstcn") == 0
    assert "3 extracted, 0 from the cache" in capsys.readouterr().err
    assert (out / "mapping.txt").read_text() == ("0 reaching_for_needle_with_right_hand\n"
                                                 "1 positioning_needle\n")
    for k, user in enumerate("BCD"):
        vid, n = f"Suturing_{user}001", 12 + k
        feats = np.load(out / "features" / f"{vid}.npy")
        gt = (out / "groundTruth" / f"{vid}.txt").read_text().splitlines()
        assert feats.shape == (64, n - 4)  # (D, T) with the 4 unlabeled frames dropped
        assert gt == ["reaching_for_needle_with_right_hand"] * 5 + ["positioning_needle"] * (n - 9)
        test = (out / "splits" / f"test.split.Suturing.LOUO.{user}.bundle").read_text()
        train = (out / "splits" / f"train.split.Suturing.LOUO.{user}.bundle").read_text()
        assert test == f"{vid}.txt\n"
        assert sorted(train.splitlines()) == sorted(f"Suturing_{u}001.txt" for u in "BCD"
                                                    if u != user)
    # the features are the cached per-frame ones, labelled frames only
    npy = tmp_path / "npy"
    assert run_cli(*common, "--export", str(npy)) == 0
    assert "0 extracted, 3 from the cache" in capsys.readouterr().err
    full = np.load(npy / "Suturing_B001.npy")
    assert full.shape == (12, 64) and full.dtype == np.float16
    np.testing.assert_allclose(np.load(out / "features" / "Suturing_B001.npy"),
                               full[2:10].T.astype(np.float32))


def test_extract_command_unlabeled_as_a_class_and_stride(with_test_dataset,
                                                         tmp_path: Path) -> None:
    out = tmp_path / "mstcn"
    assert run_cli("--encoder", "clip-rn50", "--weights", "random", "--option", "preset=tiny",
                   "--dataset", "tiny-test", "--root", str(tmp_path / "data"),
                   "--dataset-option", "unlabeled=class", "--stride", "2",
                   "--cache", str(tmp_path / "cache"), "--export", str(out),
                   "--format", "mstcn") == 0
    assert (out / "mapping.txt").read_text().splitlines()[-1] == "2 background"
    gt = (out / "groundTruth" / "Suturing_B001.txt").read_text().splitlines()
    assert np.load(out / "features" / "Suturing_B001.npy").shape == (64, 6)
    assert gt[0] == "background" and gt[-1] == "background" and len(gt) == 6


def test_extract_command_offline_tag_is_one_line(with_test_dataset, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("GESTUREBENCH_OFFLINE", "1")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    code = run_cli("--encoder", "i3d-r50", "--dataset", "tiny-test", "--root",
                   str(tmp_path / "data"), "--cache", str(tmp_path / "cache"))
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    assert "I3D_8x8_R50.pyth" in err and str(tmp_path / "torch" / "hub" / "checkpoints") in err


def test_extract_command_rejects_unknown_tasks(with_test_dataset, tmp_path: Path) -> None:
    assert run_cli("--encoder", "clip-rn50", "--weights", "random", "--option", "preset=tiny",
                   "--dataset", "tiny-test", "--root", str(tmp_path / "data"),
                   "--task", "Knot_Tying", "--cache", str(tmp_path / "cache")) == 2


def test_progress_reports_every_frame(video: Video) -> None:
    from rich.progress import Progress

    from gesturebench.stages.extract import FramesPerSecondColumn, extraction_progress

    class Recorder(Progress):
        def __init__(self) -> None:
            super().__init__(disable=True)
            self.advanced = 0

        def advance(self, task_id, advance: float = 1) -> None:
            self.advanced += advance
            super().advance(task_id, advance)

    progress = Recorder()
    extract_video(tiny("clip-rn50"), video, stride=2, batch_size=4, progress=progress)
    assert progress.advanced == math.ceil(N_FRAMES / 2)
    assert not progress.tasks  # the per-video line is removed when done
    with extraction_progress(disable=True) as p:
        task = p.add_task("x", total=10)
        p.advance(task, 5)
        assert "frames/s" in str(FramesPerSecondColumn().render(p.tasks[0]))


@pytest.mark.parametrize(("argv", "message"), [
    (["--weights", "randon"], "option weights: unknown weights 'randon' (did you mean 'random'?)"),
    (["--weights", "random", "--option", "preset=tiy"], "option preset: Input should be 'tiny'"),
    (["--weights", "random", "--dataset-option", "user=3"],
     "unknown dataset 'synthetic' option 'user' (did you mean 'users'?)"),
])
def test_extract_checks_its_options_before_reading_data(tmp_path, capsys, argv, message):
    """The same check a suite's options get: the root below does not exist, and the option
    is what the one-line error names."""
    code = main(["extract", "--encoder", "clip-vit-b16", "--dataset", "synthetic", "--root",
                 str(tmp_path / "absent"), "--cache", str(tmp_path / "cache"), *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize(("flag", "value"), [("--stride", "0"), ("--stride", "-1"),
                                             ("--batch-size", "0"), ("--batch-size", "-5")])
def test_extract_refuses_a_count_below_one(tmp_path, capsys, flag, value):
    code = main(["extract", "--encoder", "clip-vit-b16", "--option", "preset=tiny",
                 "--weights", "random", "--dataset", "synthetic", "--root", "auto",
                 "--cache", str(tmp_path / "cache"), flag, value])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [f"error: {flag} must be >= 1, got {value}"]
    assert not (tmp_path / "cache").exists()
