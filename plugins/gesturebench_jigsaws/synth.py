"""A synthetic surgical-gesture video generator that writes the JIGSAWS layout.

Why: the real datasets cannot be downloaded here, yet every code path (decode, tune, extract,
fit, score, report) must run end to end. The videos are made to be *learnable but not
trivial*: each JIGSAWS gesture id is a distinct motion primitive of two instrument-like shapes
(reach, push through, pull left/right, loop, ...), gestures follow a plausible grammar per
task, and each user has a style (speed, colours, background texture, noise, camera shake), so
leave-one-user-out is a real generalisation test. Gesture boundaries blend smoothly from one
pose into the next, so frames near a boundary are ambiguous, as in real data.

The output is deterministic for a given seed and parameters. It is written into a temporary
folder and renamed into place, so an interrupted run leaves nothing half-written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gesturebench.cache import atomic_folder
from gesturebench.errors import GestureBenchError

from . import layouts
from .synth_params import GRAMMARS, SynthParams

#: nominal duration of each gesture in seconds (scaled by the user's speed and per instance)
BASE_SECONDS: dict[str, float] = {
    "G1": 2.0, "G2": 1.6, "G3": 2.0, "G4": 1.6, "G5": 1.3, "G6": 2.0, "G7": 1.8, "G8": 1.3,
    "G9": 1.6, "G10": 1.6, "G11": 2.0, "G12": 1.8, "G13": 2.2, "G14": 1.6, "G15": 2.0,
}


# ---- styles -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class UserStyle:
    """How one synthetic user looks and moves."""

    speed: float  #: > 1 is slower (durations are multiplied by it)
    background: np.ndarray = field(repr=False)  #: (H, W, 3) uint8 BGR texture
    tissue: tuple[int, int, int]
    shaft: tuple[tuple[int, int, int], tuple[int, int, int]]  #: left, right
    jaw: tuple[int, int, int]
    thread: tuple[int, int, int]
    thickness: float  #: shaft width as a fraction of the frame width
    noise: float  #: per-pixel Gaussian noise sigma (grey levels)
    shake: float  #: camera shake amplitude as a fraction of the frame width
    offset: tuple[float, float]  #: the user's habitual displacement of both hands
    gain: float  #: brightness


def _colour(rng: np.random.Generator, lo: Sequence[int], hi: Sequence[int]) -> tuple[int, int, int]:
    return tuple(int(rng.integers(a, b + 1)) for a, b in zip(lo, hi, strict=True))  # type: ignore[return-value]


def _texture(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A drape-like background: a base colour, low-frequency blotches and a woven pattern."""
    palettes = [((90, 110, 40), (140, 160, 90)),   # teal-green drape (BGR)
                ((120, 90, 40), (170, 130, 80)),   # blue drape
                ((80, 120, 80), (120, 160, 120)),  # green
                ((110, 110, 110), (150, 150, 150)),  # grey
                ((120, 140, 150), (160, 175, 190)),  # beige
                ((130, 80, 90), (170, 110, 130))]  # violet
    lo, hi = palettes[int(rng.integers(len(palettes)))]
    base = np.array(_colour(rng, lo, hi), dtype=np.float32)
    blotch = cv2.resize(rng.normal(0, 1, (4, 5, 3)).astype(np.float32), (width, height),
                        interpolation=cv2.INTER_CUBIC)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    angle = rng.uniform(0, np.pi)
    freq = rng.uniform(0.15, 0.6)
    weave = np.sin((xx * np.cos(angle) + yy * np.sin(angle)) * freq)
    if rng.random() < 0.5:
        weave = weave * np.sin((-xx * np.sin(angle) + yy * np.cos(angle)) * freq)
    img = base + blotch * rng.uniform(6, 18) + weave[..., None] * rng.uniform(4, 14)
    return np.clip(img, 0, 255).astype(np.uint8)


def user_style(params: SynthParams, user_index: int) -> UserStyle:
    rng = np.random.default_rng(np.random.SeedSequence([params.seed, 7919, user_index]))
    grey_l = int(rng.integers(35, 85))
    grey_r = int(np.clip(grey_l + rng.integers(-15, 16), 25, 95))
    tint = rng.integers(-12, 13, 3)
    return UserStyle(
        speed=float(rng.uniform(0.75, 1.3)),
        background=_texture(rng, params.width, params.height),
        tissue=_colour(rng, (110, 100, 170), (150, 140, 225)),
        shaft=(tuple(int(np.clip(grey_l + t, 0, 255)) for t in tint),  # type: ignore[arg-type]
               tuple(int(np.clip(grey_r + t, 0, 255)) for t in tint)),
        jaw=_colour(rng, (170, 170, 170), (230, 230, 230)),
        thread=_colour(rng, (20, 20, 20), (80, 60, 60)) if rng.random() < 0.5
        else _colour(rng, (120, 40, 10), (200, 90, 40)),
        thickness=float(rng.uniform(0.022, 0.038)),
        noise=float(rng.uniform(2.0, 9.0)),
        shake=float(rng.uniform(0.0, 0.015)),
        offset=(float(rng.uniform(-0.035, 0.035)), float(rng.uniform(-0.035, 0.035))),
        gain=float(rng.uniform(0.85, 1.15)),
    )


# ---- gesture primitives -------------------------------------------------------------------------


@dataclass
class Pose:
    """Where the two instrument tips are (normalised x, y; y down) and what they hold."""

    left: np.ndarray
    right: np.ndarray
    needle: str | None = None  #: "L", "R", "spot" (lying, waiting), "tissue"; None: as before
    angle: float = 0.0  #: needle orientation (radians)
    thread: str = ""  #: "", "L", "R" or "LR": which tips the suture runs to
    jaw_left: float = 0.2  #: 0 closed .. 1 open
    jaw_right: float = 0.2
    depth: float = 1.0  #: how close the instruments are to the camera (shaft width scales)
    tension: float = 0.0  #: tissue tension, -1 (slack, darker) .. 1 (stretched, lighter)


#: What each gesture does to the whole picture, (depth, tension): some gestures work close to
#: the camera or stretch the tissue, others far away or slack. These coarse cues are what a
#: small random encoder sees (its features follow large areas of colour, hardly a 3-pixel tip),
#: so that the demo's features carry the gesture and its encoders can differ. They are
#: blended across boundaries and jittered per instance, and users differ in gain and noise.
GESTURE_LOOK: dict[str, tuple[float, float]] = {
    "G1": (1.0, 0.0), "G2": (1.6, -0.5), "G3": (2.0, 0.8), "G4": (1.3, -0.9), "G5": (0.8, 0.4),
    "G6": (1.8, -0.2), "G7": (1.1, 0.7), "G8": (2.2, -0.7), "G9": (0.7, 0.9), "G10": (1.4, 0.3),
    "G11": (0.6, -0.4), "G12": (1.7, 0.6), "G13": (2.1, -0.1), "G14": (0.9, -0.8),
    "G15": (1.5, 1.0),
}
IDLE_LOOK = (0.8, 0.0)
#: grey levels that tension ±1 adds to the tissue
TENSION_LEVELS = 70.0


def _p(x: float, y: float) -> np.ndarray:
    return np.array([x, y], dtype=np.float64)


def _ease(t: float) -> float:
    t = min(max(t, 0.0), 1.0)
    return t * t * (3 - 2 * t)


def _path(points: Sequence[tuple[float, float]], u: float) -> np.ndarray:
    """Position at ``u`` in [0, 1] along a polyline, eased at both ends."""
    u = _ease(u) * (len(points) - 1)
    i = min(int(u), len(points) - 2)
    t = u - i
    a, b = np.array(points[i], float), np.array(points[i + 1], float)
    return a + (b - a) * t


NEEDLE_SPOT = (0.64, 0.30)
ENTRY = (0.50, 0.52)  # where the suture leaves the tissue


def _g1(u: float) -> Pose:  # reaching for needle with right hand
    return Pose(_p(0.24, 0.70) + _p(0, 0.02 * math.sin(2 * math.pi * u)),
                _path([(0.86, 0.78), (0.80, 0.52), NEEDLE_SPOT], u),
                needle="spot", jaw_right=0.9 if 0.45 < u < 0.9 else 0.2)


def _g2(u: float) -> Pose:  # positioning needle
    c = _p(0.62, 0.40)
    r = c + _p(0.05 * math.cos(4 * math.pi * u), 0.03 * math.sin(4 * math.pi * u))
    return Pose(_p(0.26, 0.66), r, needle="R", angle=0.6 * math.sin(2 * math.pi * u))


def _g3(u: float) -> Pose:  # pushing needle through tissue
    return Pose(_p(0.24, 0.62), _path([(0.64, 0.42), (0.50, 0.50), (0.40, 0.57)], u),
                needle="R", angle=-1.4 * u)


def _g4(u: float) -> Pose:  # transferring needle from left to right
    return Pose(_path([(0.36, 0.58), (0.48, 0.46)], min(1.0, u * 1.6)),
                _path([(0.74, 0.56), (0.54, 0.46)], min(1.0, u * 1.6)),
                needle="L" if u < 0.55 else "R", angle=0.8,
                jaw_left=0.2 if u < 0.55 else 0.9, jaw_right=0.9 if u < 0.55 else 0.2)


def _g5(u: float) -> Pose:  # moving to center with needle in grip
    return Pose(_path([(0.30, 0.72), (0.34, 0.62)], u),
                _path([(0.84, 0.64), (0.70, 0.50), (0.55, 0.44)], u), needle="R", angle=0.3)


def _g6(u: float) -> Pose:  # pulling suture with left hand
    return Pose(_path([(0.42, 0.56), (0.28, 0.42), (0.10, 0.25)], u), _p(0.70, 0.62),
                needle="L", angle=-0.5, thread="L")


def _g7(u: float) -> Pose:  # pulling suture with right hand
    return Pose(_p(0.28, 0.66), _path([(0.56, 0.52), (0.74, 0.40), (0.92, 0.25)], u),
                needle="R", angle=0.5, thread="R")


def _g8(u: float) -> Pose:  # orienting needle
    touch = math.sin(math.pi * u)
    return Pose(_p(0.34, 0.52) + touch * _p(0.16, -0.12),
                _p(0.60, 0.38) + _p(0, 0.015 * math.sin(6 * math.pi * u)),
                needle="R", angle=math.pi * u, jaw_left=0.6 * touch)


def _g9(u: float) -> Pose:  # using right hand to help tighten suture
    return Pose(_p(0.14, 0.30), _p(0.40, 0.46 + 0.10 * math.sin(4 * math.pi * u)),
                needle="L", angle=-0.5, thread="L", jaw_right=0.5)


def _g10(u: float) -> Pose:  # loosening more suture
    base = _path([(0.12, 0.28), (0.34, 0.50)], u)
    return Pose(base + _p(0.04, -0.04) * math.sin(6 * math.pi * u), _p(0.74, 0.66),
                needle="L", angle=-0.5, thread="L")


def _g11(u: float) -> Pose:  # dropping suture at end and moving to end points
    return Pose(_path([(0.36, 0.52), (0.06, 0.92)], u), _path([(0.62, 0.48), (0.94, 0.92)], u),
                needle="tissue", angle=1.1, jaw_left=0.9, jaw_right=0.9)


def _g12(u: float) -> Pose:  # reaching for needle with left hand
    return Pose(_path([(0.14, 0.80), (0.20, 0.52), (0.38, 0.30)], u), _p(0.72, 0.64),
                thread="R", jaw_left=0.9 if 0.45 < u < 0.9 else 0.2)


def _g13(u: float) -> Pose:  # making C loop around right hand
    theta = math.pi + 2 * math.pi * _ease(u)
    right = _p(0.60, 0.50)
    return Pose(right + _p(0.15 * math.cos(theta), 0.11 * math.sin(theta)), right,
                thread="L")


def _g14(u: float) -> Pose:  # reaching for needle with right hand (knot tying: the suture end)
    return Pose(_p(0.44, 0.42), _path([(0.72, 0.40), (0.64, 0.56), (0.50, 0.70)], u),
                thread="L", jaw_right=0.9 if u > 0.5 else 0.2)


def _g15(u: float) -> Pose:  # pulling suture with both hands
    return Pose(_path([(0.44, 0.52), (0.10, 0.44)], u), _path([(0.56, 0.52), (0.90, 0.44)], u),
                thread="LR")


PRIMITIVES: dict[str, Callable[[float], Pose]] = {
    "G1": _g1, "G2": _g2, "G3": _g3, "G4": _g4, "G5": _g5, "G6": _g6, "G7": _g7, "G8": _g8,
    "G9": _g9, "G10": _g10, "G11": _g11, "G12": _g12, "G13": _g13, "G14": _g14, "G15": _g15,
}


def _idle(u: float, start: Pose, phase: float) -> Pose:
    """Unlabeled lead-in/tail: the hands drift slowly around a pose."""
    wobble = _p(0.015 * math.sin(2 * math.pi * (u + phase)), 0.012 * math.cos(2 * math.pi * u))
    return Pose(start.left + wobble, start.right - wobble, needle=start.needle, angle=start.angle,
                jaw_left=start.jaw_left, jaw_right=start.jaw_right,
                depth=start.depth + (IDLE_LOOK[0] - start.depth) * _ease(u),
                tension=start.tension * (1 - _ease(u)))


# ---- grammar ----------------------------------------------------------------------------------


def task_sequence(task: str, rng: np.random.Generator, cycles: int) -> list[str]:
    """One trial's gesture order: a fixed frame around ``cycles`` repeats of the task's cycle.
    Every gesture of the task's grammar appears (``cycles`` is raised to make sure)."""
    seq: list[str]
    if task == "Knot_Tying":
        seq = ["G1"]
        for k in range(max(1, cycles)):
            if k == 0 or rng.random() < 0.5:
                seq.append("G12")
            seq += ["G13", "G14", "G15"]
    else:
        cycles = max(2, cycles)
        seq = ["G1", "G5"]
        for k in range(cycles):
            if k == 0 or rng.random() < 0.35:
                seq.append("G8")
            seq += ["G2", "G3", "G6"]
            if task == "Suturing":
                if k == 0 or rng.random() < 0.3:
                    seq.append("G9")
                if k == 1 or rng.random() < 0.2:
                    seq.append("G10")
            if k < cycles - 1:
                seq.append("G4")
    seq.append("G11")
    return seq


# ---- one video --------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialPlan:
    """Frame-level script of one generated trial."""

    gestures: tuple[tuple[str, int, int], ...]  #: (gesture, start, end) 0-based half-open
    n_frames: int


def plan_trial(params: SynthParams, style: UserStyle, rng: np.random.Generator,
               task: str) -> TrialPlan:
    fps = params.fps
    total = rng.uniform(params.min_seconds, params.max_seconds)
    lead = rng.uniform(0.04, 0.09) * total + 0.5
    tail = rng.uniform(0.03, 0.07) * total + 0.5
    budget = max(total - lead - tail, 1.0)
    best: tuple[float, list[str], list[float]] | None = None
    for cycles in range(1, 10_000):  # stops once the budget is exceeded
        seq = task_sequence(task, np.random.default_rng(rng.integers(2**63)), cycles)
        secs = [BASE_SECONDS[g] * style.speed * rng.uniform(0.8, 1.25) for g in seq]
        miss = abs(sum(secs) - budget)
        if best is None or miss < best[0]:
            best = (miss, seq, secs)
        if sum(secs) > budget:
            break
    assert best is not None
    _, seq, secs = best
    scale = budget / sum(secs)
    frames = [max(3, round(s * scale * fps)) for s in secs]
    start = max(1, round(lead * fps))
    out = []
    for g, n in zip(seq, frames, strict=True):
        out.append((g, start, start + n))
        start += n
    return TrialPlan(tuple(out), start + max(1, round(tail * fps)))


def _poses(plan: TrialPlan, style: UserStyle, rng: np.random.Generator) -> list[Pose]:
    """One pose per frame: primitives with per-instance jitter, blended across boundaries."""
    user_off = _p(*style.offset)
    rest = Pose(_p(0.22, 0.80), _p(0.78, 0.80), needle="spot", angle=0.0, depth=IDLE_LOOK[0],
                tension=IDLE_LOOK[1])
    poses: list[Pose] = []
    for f in range(plan.gestures[0][1]):  # lead-in
        poses.append(_shifted(_idle(f / max(1, plan.gestures[0][1]), rest, 0.0), user_off))
    prev = poses[-1] if poses else _shifted(rest, user_off)
    for g, start, end in plan.gestures:
        jitter = _p(*rng.uniform(-0.03, 0.03, 2)) + user_off
        warp = rng.uniform(0.8, 1.25)
        scale = rng.uniform(0.9, 1.1)
        depth = GESTURE_LOOK[g][0] * rng.uniform(0.9, 1.1)
        tension = GESTURE_LOOK[g][1] + rng.uniform(-0.15, 0.15)
        blend = max(1, round(0.2 * (end - start)))
        for f in range(start, end):
            u = ((f - start + 0.5) / (end - start)) ** warp
            pose = PRIMITIVES[g](u)
            pose.left = 0.5 + (pose.left - 0.5) * scale + jitter
            pose.right = 0.5 + (pose.right - 0.5) * scale + jitter
            pose.depth, pose.tension = depth, tension
            k = f - start
            if k < blend:  # ease out of the previous gesture's last pose
                t = _ease((k + 1) / (blend + 1))
                pose.left = prev.left + (pose.left - prev.left) * t
                pose.right = prev.right + (pose.right - prev.right) * t
                pose.depth = prev.depth + (pose.depth - prev.depth) * t
                pose.tension = prev.tension + (pose.tension - prev.tension) * t
            poses.append(pose)
        prev = poses[-1]
    tail = plan.n_frames - len(poses)
    for f in range(tail):
        poses.append(_idle(f / max(1, tail), prev, 0.25))
    return poses


def _shifted(pose: Pose, offset: np.ndarray) -> Pose:
    return Pose(pose.left + offset, pose.right + offset, pose.needle, pose.angle, pose.thread,
                pose.jaw_left, pose.jaw_right, pose.depth, pose.tension)


class _Renderer:
    """Draws poses into BGR frames with OpenCV primitives."""

    def __init__(self, params: SynthParams, style: UserStyle, rng: np.random.Generator) -> None:
        self.w, self.h = params.width, params.height
        self.style = style
        self.scene = style.background.copy()
        centre = (0.5 + rng.uniform(-0.03, 0.03), 0.52 + rng.uniform(-0.03, 0.03))
        axes = (rng.uniform(0.2, 0.25) * self.w, rng.uniform(0.12, 0.16) * self.h)
        cv2.ellipse(self.scene, self._px(centre), (int(axes[0]), int(axes[1])), 0, 0, 360,
                    style.tissue, -1, cv2.LINE_AA)
        mask = np.zeros((self.h, self.w), np.uint8)  # the tissue, which tension lightens
        cv2.ellipse(mask, self._px(centre), (int(axes[0] * 1.15), int(axes[1] * 1.15)), 0, 0,
                    360, 255, -1, cv2.LINE_AA)
        self.tissue = cv2.GaussianBlur(mask, (0, 0), max(1.0, 0.04 * self.w)
                                       ).astype(np.float32)[..., None] / 255.0
        darker = tuple(int(c * 0.75) for c in style.tissue)
        for k in range(3):  # the incision / tissue folds
            y = centre[1] + (k - 1) * 0.05
            cv2.line(self.scene, self._px((centre[0] - 0.12, y)), self._px((centre[0] + 0.12, y)),
                     darker, 1, cv2.LINE_AA)
        self.entry = (centre[0], centre[1])
        self.thick = max(2, round(style.thickness * self.w))
        self.needle_at = _p(*NEEDLE_SPOT)
        self.noise_bank = [rng.normal(0, style.noise, (self.h, self.w, 3)).astype(np.float32)
                           for _ in range(8)]
        self.shake = np.zeros(2)

    def _px(self, p: Any) -> tuple[int, int]:
        return int(round(float(p[0]) * self.w)), int(round(float(p[1]) * self.h))

    def _instrument(self, img: np.ndarray, tip: np.ndarray, anchor: tuple[float, float],
                    colour: tuple[int, int, int], jaw: float, depth: float = 1.0) -> None:
        """A shaft from ``anchor`` (off-frame) to ``tip`` with two jaws; ``depth`` > 1 is closer
        to the camera: a wider shaft and longer jaws."""
        a, t = np.array(anchor), tip
        thick = max(2, round(self.thick * depth))
        cv2.line(img, self._px(a), self._px(t), colour, thick, cv2.LINE_AA)
        d = t - a
        d = d / (np.linalg.norm(d) + 1e-9)
        n = np.array([-d[1], d[0]])
        length = 0.06 * depth
        spread = 0.15 + 0.6 * jaw
        for sign in (-1, 1):
            end = t + length * (d + sign * spread * n)
            cv2.line(img, self._px(t), self._px(end), self.style.jaw,
                     max(1, thick // 2), cv2.LINE_AA)
        cv2.circle(img, self._px(t), max(1, thick // 2 + 1), self.style.jaw, -1,
                   cv2.LINE_AA)

    def draw(self, pose: Pose) -> np.ndarray:
        img = self.scene.copy()
        if pose.tension:
            shifted = img.astype(np.float32) + self.tissue * (pose.tension * TENSION_LEVELS)
            img = np.clip(shifted, 0, 255).astype(np.uint8)
        s = self.style
        if pose.needle == "L":
            self.needle_at = pose.left + _p(0.0, -0.02)
        elif pose.needle == "R":
            self.needle_at = pose.right + _p(0.0, -0.02)
        elif pose.needle == "spot":
            self.needle_at = _p(*NEEDLE_SPOT)
        elif pose.needle == "tissue":
            self.needle_at = _p(*self.entry) + _p(0.05, 0.02)
        for hand, tip in (("L", pose.left), ("R", pose.right)):
            if hand in pose.thread:
                cv2.line(img, self._px(self.entry), self._px(tip), s.thread, 1, cv2.LINE_AA)
        r = (max(2, int(0.05 * self.w)), max(1, int(0.03 * self.w)))
        cv2.ellipse(img, self._px(self.needle_at), r, math.degrees(pose.angle), 0, 180,
                    (235, 235, 235), max(1, self.thick // 3), cv2.LINE_AA)
        self._instrument(img, pose.left, (-0.15, 1.15), s.shaft[0], pose.jaw_left, pose.depth)
        self._instrument(img, pose.right, (1.15, 1.15), s.shaft[1], pose.jaw_right, pose.depth)
        return img

    def camera(self, clean: np.ndarray, rng: np.random.Generator, dx: float) -> np.ndarray:
        """Shake (a smoothed random walk shared by both cameras), viewpoint shift, gain, noise."""
        m = np.array([[1, 0, (self.shake[0] + dx) * self.w], [0, 1, self.shake[1] * self.h]],
                     dtype=np.float32)
        img = cv2.warpAffine(clean, m, (self.w, self.h), borderMode=cv2.BORDER_REFLECT)
        noise = self.noise_bank[int(rng.integers(len(self.noise_bank)))]
        out = img.astype(np.float32) * self.style.gain + noise
        return np.clip(out, 0, 255).astype(np.uint8)

    def step_shake(self, rng: np.random.Generator) -> None:
        self.shake = 0.85 * self.shake + rng.normal(0, self.style.shake, 2)


def render_trial(out_dir: Path, task: str, user: str, trial: str, params: SynthParams,
                 style: UserStyle, rng: np.random.Generator) -> TrialPlan:
    """Write both cameras and the transcription of one trial into the JIGSAWS layout."""
    plan = plan_trial(params, style, rng, task)
    poses = _poses(plan, style, rng)
    renderer = _Renderer(params, style, rng)
    fourcc = cv2.VideoWriter_fourcc(*params.codec)
    writers = []
    for capture in (1, 2):
        path = layouts.jigsaws_video_path(out_dir, task, user, trial, capture)
        path.parent.mkdir(parents=True, exist_ok=True)
        writer = cv2.VideoWriter(str(path), fourcc, params.fps, (params.width, params.height))
        if not writer.isOpened():
            raise GestureBenchError(f"synth: OpenCV cannot write {params.codec} video {path}")
        writers.append(writer)
    try:
        for pose in poses:
            clean = renderer.draw(pose)
            renderer.step_shake(rng)
            writers[0].write(renderer.camera(clean, rng, 0.0))
            writers[1].write(renderer.camera(clean, rng, 0.04))
    finally:
        for writer in writers:
            writer.release()
    lines = [f"{start + 1} {end} {g} " for g, start, end in plan.gestures]  # 1-based, inclusive
    path = layouts.jigsaws_transcription_path(out_dir, task, user, trial)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    noise = np.random.default_rng(np.random.SeedSequence(  # its own stream: videos unchanged
        [params.seed, 104729, list(GRAMMARS).index(task), int(trial), ord(user)]))
    kin = kinematics_path(out_dir, task, user, trial)
    kin.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(kin, kinematics_rows(poses, params.fps, noise), fmt="%.6f", delimiter="  ")
    return plan


# ---- kinematics -------------------------------------------------------------------------------


def kinematics_path(root: Path, task: str, user: str, trial: str) -> Path:
    """``<root>/<Task>/kinematics/AllGestures/<Task>_<U><NNN>.txt``, as JIGSAWS ships them."""
    return Path(root) / task / "kinematics" / "AllGestures" / f"{task}_{user}{trial}.txt"


def kinematics_rows(poses: Sequence[Pose], fps: float, rng: np.random.Generator) -> np.ndarray:
    """The 76 JIGSAWS columns of each frame, from the poses the video is drawn from, so that
    they carry the gestures: per manipulator (master left, master right, instrument left,
    instrument right) the tip position (3), rotation matrix (9), linear and angular velocity
    (3 + 3) and gripper angle (1). Instruments move in a 10 cm field; masters move 3x as far."""
    n = len(poses)
    arms = np.zeros((2, n, 19))
    for a, (side, anchor) in enumerate((("left", (-0.15, 1.15)), ("right", (1.15, 1.15)))):
        tip = np.array([getattr(q, side) for q in poses])
        jaw = np.array([q.jaw_left if a == 0 else q.jaw_right for q in poses])
        holds = np.array([q.needle == ("L", "R")[a] for q in poses])
        roll = np.where(holds, [q.angle for q in poses], 0.0)
        yaw = np.arctan2(tip[:, 1] - anchor[1], tip[:, 0] - anchor[0])
        pos = np.stack([(tip[:, 0] - 0.5) * 0.1, (0.5 - tip[:, 1]) * 0.1, 0.03 * jaw], axis=1)
        cy, sy, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll)
        rot = np.stack([cy, -sy * cr, sy * sr, sy, cy * cr, -cy * sr,
                        np.zeros(n), sr, cr], axis=1)  # Rz(yaw) @ Rx(roll)
        lin = np.gradient(pos, axis=0) * fps if n > 1 else np.zeros((n, 3))
        ang = np.stack([np.gradient(roll), np.zeros(n), np.gradient(yaw)], axis=1) * fps \
            if n > 1 else np.zeros((n, 3))
        arms[a] = np.concatenate([pos, rot, lin, ang, (1.2 * jaw - 0.2)[:, None]], axis=1)
    arms[:, :, :3] += rng.normal(0, 0.0005, (2, n, 3))  # sensor noise
    masters = arms.copy()
    masters[:, :, :3] = arms[:, :, :3] * 3 + np.array([0.0, 0.1, -0.05])
    masters[:, :, 12:15] *= 3
    return np.concatenate([masters[0], masters[1], arms[0], arms[1]], axis=1)


# ---- the whole tree ---------------------------------------------------------------------------


def write_tree(dest: Path, params: SynthParams, *, progress: bool = False) -> dict[str, Any]:
    """Generate every video and transcription into the (empty) directory ``dest``.

    Not atomic by itself: :func:`generate` and the ``synthetic`` dataset call it on a scratch
    directory that is renamed into place afterwards. Returns a summary (also written as
    ``synthetic.json``).
    """
    dest = Path(dest)
    jobs = [(task, ui, user, f"{t:03d}") for task in params.tasks
            for ui, user in enumerate(params.user_letters) for t in range(1, params.trials + 1)]
    styles: dict[int, UserStyle] = {}
    summary: dict[str, Any] = {"params": params.to_json(), "videos": []}
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task_id = bar.add_task("synth: rendering", total=len(jobs))
    try:
        for task, ui, user, trial in jobs:
            style = styles.get(ui) or styles.setdefault(ui, user_style(params, ui))
            rng = np.random.default_rng(np.random.SeedSequence(
                [params.seed, list(GRAMMARS).index(task), ui, int(trial)]))
            plan = render_trial(dest, task, user, trial, params, style, rng)
            summary["videos"].append({"id": layouts.jigsaws_video_id(task, user, trial),
                                      "n_frames": plan.n_frames,
                                      "gestures": len(plan.gestures)})
            if bar is not None:
                bar.advance(task_id)
    finally:
        if bar is not None:
            bar.stop()
    (dest / "synthetic.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    for task in params.tasks:  # a task folder copied on its own stays marked as generated
        (dest / task / "synthetic.json").write_text(json.dumps(
            {"params": summary["params"], "task": task}, indent=2, sort_keys=True) + "\n")
    return summary


def generate(out: Path | str, params: SynthParams, *, progress: bool = False,
             overwrite: bool = False) -> dict[str, Any]:
    """Write a synthetic JIGSAWS tree at ``out``, atomically (temp folder, then rename).

    ``out`` must not exist or be an empty folder, unless ``overwrite`` replaces it.
    """
    with atomic_folder(Path(out), overwrite=overwrite, what="synth",
                       hint="choose another folder or pass --overwrite") as scratch:
        return write_tree(scratch, params, progress=progress)
