"""Frame folders as videos: a folder of numbered images, or a printf pattern, decodes, counts,
probes and fingerprints like a video file, in batches and through clip reading."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from data_fixtures import decoded_index, frame_value

from gesturebench.data import video as V


def write_frames(folder: Path, n: int, *, name: str = "img_{:05d}.png", start: int = 1,
                 width: int = 32, height: int = 24) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        frame = np.full((height, width, 3), frame_value(i), np.uint8)
        assert cv2.imwrite(str(folder / name.format(i + start)), frame)
    return folder


@pytest.fixture
def frames(tmp_path: Path) -> Path:
    return write_frames(tmp_path / "Suturing_B001_capture1", 12)


def test_a_folder_counts_probes_and_decodes_in_numeric_order(tmp_path: Path) -> None:
    # unpadded numbers: 10 sorts after 9, not after 1
    folder = write_frames(tmp_path / "v", 12, name="frame{}.png", start=0)
    assert V.is_frame_source(folder)
    assert V.count_frames(folder) == 12
    assert V.probe(folder) == V.VideoInfo(fps=0.0, n_frames=12, width=32, height=24)
    assert [decoded_index(f) for _, f in V.iter_frames(folder)] == list(range(12))
    assert [i for i, _ in V.iter_frames(folder, stride=5)] == [0, 5, 10]
    assert [decoded_index(f) for _, f in V.iter_frames(folder, indices=[3, 3, 11])] == [3, 3, 11]


def test_a_printf_pattern_names_the_same_frames(frames: Path) -> None:
    pattern = frames / "img_%05d.png"
    assert V.is_frame_source(pattern) and not V.is_frame_source(frames / "img_00001.png")
    assert V.count_frames(pattern) == 12
    assert V.video_fingerprint(pattern) == V.video_fingerprint(frames)
    got = V.read_frames(pattern, [7, 0, 2], 16)  # how tuning clips are read
    assert got.shape == (3, 16, 16, 3) and [decoded_index(f) for f in got] == [7, 0, 2]


@pytest.mark.parametrize("workers", [1, 2])
def test_batches_and_clip_reading(frames: Path, workers: int) -> None:
    batches = list(V.iter_frame_batches(frames, size=8, batch_size=5, workers=workers))
    assert [ids for ids, _ in batches] == [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11]]
    assert [decoded_index(f) for _, b in batches for f in b] == list(range(12))


def test_the_fingerprint_follows_the_frames(frames: Path) -> None:
    before = V.video_fingerprint(frames)
    assert V.video_fingerprint(frames) == before
    cv2.imwrite(str(frames / "img_00007.png"), np.zeros((24, 32, 3), np.uint8))
    changed = V.video_fingerprint(frames)  # a middle frame replaced: its size moves
    assert changed != before
    (frames / "img_00013.png").write_bytes((frames / "img_00001.png").read_bytes())
    assert V.video_fingerprint(frames) not in (before, changed)  # one frame more


def test_mistakes_name_the_folder(tmp_path: Path, frames: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(V.VideoDecodeError, match="holds no numbered image frames"):
        V.count_frames(empty)
    with pytest.raises(V.VideoDecodeError, match="no file matches the frame pattern"):
        V.count_frames(frames / "frame_%04d.jpg")
    with pytest.raises(V.VideoDecodeError, match="frame folder not found"):
        V.probe(tmp_path / "gone" / "%05d.png")
    with pytest.raises(V.VideoDecodeError, match="video ends before frame 12.*last good frame 11"):
        list(V.iter_frames(frames, indices=[12]))
    (frames / "img_00005.png").write_bytes(b"not a png")
    with pytest.raises(V.VideoDecodeError, match=r"frame 4 \(img_00005.png\) does not decode"):
        list(V.iter_frames(frames))
    write_frames(frames, 2, name="flow_{:05d}.png")
    with pytest.raises(V.VideoDecodeError, match="mixes frame namings"):
        V.count_frames(frames)
