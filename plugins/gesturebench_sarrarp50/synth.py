"""Generated data in the SAR-RARP50 layout (``gesturebench data synth OUT --dataset
sar-rarp50``), so that suites and the demo can run the dataset's code paths without the data.

Each video is a suturing cycle: "other", then 2-3 rounds of pick-up / position / push /
pull-out, then knot, cut and return, then "other". Each gesture is a distinct motion of two
instrument tips (and the needle they hold) over a per-video background, with per-video speed
and jitter, so the labels are learnable but not given away by one pixel. Labels are written as
the release writes them: one ``frame,class`` row every ``round(fps / 10)`` frames. Videos go
into ``train1/``, ``train2/`` and ``test/``. The tree is written into a scratch folder and
renamed into place, and carries ``synthetic.json`` so that results on it are marked synthetic.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gesturebench.cache import atomic_folder
from gesturebench.errors import GestureBenchError
from gesturebench_jigsaws.base import GENERATED_MARKER, check_int, reject_unknown_options
from gesturebench_jigsaws.synth_params import MAX_SECONDS, MAX_SIDE

from .labels import annotation_period
from .layout import LABELS_FILE, VIDEO_FILE

GENERATOR_VERSION = "sar-synth-v1"
DEFAULTS: dict[str, Any] = {"seed": 0, "train": 8, "test": 2, "min_seconds": 10.0,
                            "max_seconds": 16.0, "fps": 60.0, "width": 64, "height": 48}
SECONDS = {0: 1.0, 1: 1.4, 2: 1.2, 3: 1.4, 4: 1.2, 5: 2.0, 6: 0.9, 7: 1.0}

Tip = tuple[float, float]


def _lerp(a: Tip, b: Tip, u: float) -> Tip:
    u = u * u * (3 - 2 * u)
    return (a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u)


#: class id -> (left tip, right tip, needle held by: 0 none, 1 left, 2 right) at phase u
MOTIONS: dict[int, Callable[[float], tuple[Tip, Tip, int]]] = {
    0: lambda u: ((0.25 + 0.02 * math.sin(6 * u), 0.75), (0.75, 0.75 - 0.02 * math.sin(6 * u)), 0),
    1: lambda u: ((0.25, 0.7), _lerp((0.8, 0.8), (0.62, 0.3), u), 2 if u > 0.7 else 0),
    2: lambda u: ((0.3, 0.65), (0.6 + 0.05 * math.cos(4 * math.pi * u),
                                0.4 + 0.03 * math.sin(4 * math.pi * u)), 2),
    3: lambda u: ((0.3, 0.6), _lerp((0.62, 0.42), (0.4, 0.58), u), 2),
    4: lambda u: (_lerp((0.42, 0.56), (0.12, 0.3), u), (0.7, 0.62), 1),
    5: lambda u: ((0.5 + 0.15 * math.cos(2 * math.pi * u), 0.5 + 0.1 * math.sin(2 * math.pi * u)),
                  (0.55, 0.5), 0),
    6: lambda u: ((0.35, 0.45), (0.5 + 0.04 * math.sin(10 * u), 0.45), 0),
    7: lambda u: (_lerp((0.4, 0.5), (0.1, 0.9), u), _lerp((0.6, 0.5), (0.9, 0.9), u), 0),
}


def _sequence(rng: np.random.Generator) -> list[int]:
    seq = [0]
    for _ in range(int(rng.integers(2, 4))):
        seq += [1, 2, 3, 4]
        if rng.random() < 0.3:
            seq.append(0)
    return seq + [5, 6, 7, 0]


def _plan(rng: np.random.Generator, fps: float, seconds: float) -> list[tuple[int, int]]:
    """``(class id, frames)`` per gesture, scaled to the video's length."""
    seq = _sequence(rng)
    secs = np.array([SECONDS[c] * rng.uniform(0.8, 1.25) for c in seq])
    frames = np.maximum(3, np.round(secs * seconds / secs.sum() * fps)).astype(int)
    return list(zip(seq, frames.tolist(), strict=True))


def _render(path: Path, plan: list[tuple[int, int]], rng: np.random.Generator, fps: float,
            width: int, height: int) -> np.ndarray:
    """Write the video; returns each frame's class id."""
    background = np.clip(rng.normal(rng.uniform(60, 160, 3), 12, (height, width, 3)), 0, 255)
    background = cv2.GaussianBlur(background.astype(np.uint8), (5, 5), 0)
    colours = [tuple(int(c) for c in rng.integers(150, 255, 3)) for _ in range(2)]
    jitter = rng.uniform(-0.03, 0.03, 2)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    if not writer.isOpened():
        raise GestureBenchError(f"synth: OpenCV cannot write MJPG video {path}")
    classes: list[int] = []

    def px(p: Tip) -> tuple[int, int]:
        return int((p[0] + jitter[0]) * width), int((p[1] + jitter[1]) * height)

    try:
        for cid, n in plan:
            for k in range(n):
                left, right, held = MOTIONS[cid]((k + 0.5) / n)
                img = background.copy()
                for tip, anchor, colour in ((left, (0.0, 1.1), colours[0]),
                                            (right, (1.0, 1.1), colours[1])):
                    cv2.line(img, px(anchor), px(tip), colour, max(1, width // 24), cv2.LINE_AA)
                    cv2.circle(img, px(tip), max(1, width // 32), (235, 235, 235), -1)
                needle = (left, right)[held - 1] if held else (0.62, 0.3)
                cv2.ellipse(img, px(needle), (max(2, width // 16), max(1, width // 32)), 30,
                            0, 180, (250, 250, 250), 1, cv2.LINE_AA)
                noise = rng.normal(0, 4, img.shape)
                writer.write(np.clip(img + noise, 0, 255).astype(np.uint8))
                classes.append(cid)
    finally:
        writer.release()
    return np.asarray(classes, dtype=np.int64)


def _params(options: dict[str, Any]) -> dict[str, Any]:
    reject_unknown_options("sar-rarp50 generator", {k: v for k, v in options.items()
                                                    if k not in DEFAULTS}, DEFAULTS)
    p = {**DEFAULTS, **options}
    for key in ("seed", "train", "test", "width", "height"):
        p[key] = check_int("sar-rarp50 generator", key, p[key], 0 if key == "seed" else 1)
    for key in ("min_seconds", "max_seconds", "fps"):
        try:
            p[key] = float(p[key])
        except (TypeError, ValueError):
            raise GestureBenchError(f"sar-rarp50 generator: {key} must be a number, got "
                                    f"{p[key]!r}") from None
    if not 0 < p["min_seconds"] <= p["max_seconds"] <= MAX_SECONDS or not 1 <= p["fps"] <= 120:
        raise GestureBenchError(f"sar-rarp50 generator: need 0 < min_seconds <= max_seconds <= "
                                f"{MAX_SECONDS:g} and 1 <= fps <= 120")
    if (p["train"] + p["test"] > 99 or not 32 <= p["width"] <= MAX_SIDE
            or not 24 <= p["height"] <= MAX_SIDE):
        raise GestureBenchError(f"sar-rarp50 generator: at most 99 videos of 32x24 to "
                                f"{MAX_SIDE}x{MAX_SIDE}")
    return p


def write_tree(dest: Path, p: dict[str, Any]) -> dict[str, Any]:
    period = annotation_period(p["fps"])
    summary: dict[str, Any] = {"params": {**p, "generator": GENERATOR_VERSION}, "videos": []}
    for i in range(1, p["train"] + p["test"] + 1):
        split = "test" if i > p["train"] else ("train1" if i % 2 else "train2")
        folder = dest / split / f"video_{i:02d}"
        folder.mkdir(parents=True)
        rng = np.random.default_rng(np.random.SeedSequence([p["seed"], 5003, i]))
        plan = _plan(rng, p["fps"], rng.uniform(p["min_seconds"], p["max_seconds"]))
        classes = _render(folder / VIDEO_FILE, plan, rng, p["fps"], p["width"], p["height"])
        rows = range(0, len(classes), period)
        (folder / LABELS_FILE).write_text("".join(f"{f:09d},{classes[f]}\n" for f in rows))
        summary["videos"].append({"id": folder.name, "split": split,
                                  "n_frames": int(len(classes))})
    (dest / GENERATED_MARKER).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def generate(out: Path, options: dict[str, Any], *, progress: bool = False,
             overwrite: bool = False) -> str:
    """Write the tree at ``out`` atomically; returns a one-line summary."""
    p = _params(options)
    out = Path(out).expanduser()
    with atomic_folder(out, overwrite=overwrite, what="synth",
                       hint="choose another folder or pass --overwrite") as scratch:
        summary = write_tree(scratch, p)
    frames = sum(v["n_frames"] for v in summary["videos"])
    return (f"wrote {p['train']} training and {p['test']} test videos in the SAR-RARP50 layout "
            f"({frames / p['fps'] / 60:.1f} min at {p['fps']:g} fps) to {out}")
