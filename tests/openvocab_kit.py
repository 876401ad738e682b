"""A test kit for text matching: an encoder whose image-to-text geometry is known by design.

The random tiny towers of the demo cannot match a frame to a text, so a test of text matching
needs an encoder that can. Here a gesture is a colour: :func:`write_colour_jigsaws` writes
JIGSAWS-layout videos whose frames are filled with their gesture's colour (plus noise), and
``colour-text`` encodes a frame as its mean colour's direction from grey, while its "text
tower" maps a gesture's description to the direction of the colour that the videos give it.
Frames and texts then meet in one space, as CLIP's do, without anyone learning anything.
``geometry: scrambled`` maps each text to a random direction (drawn from the text and
``seed``) instead: the same features, no relation between image and text. ``geometry:
shuffled`` gives gesture ``i``'s text the direction of gesture ``τ((i + shift) mod C)``, ``τ`` a
permutation drawn from ``seed``: a decoder that treats classes alike then predicts the
permuted class of what it would predict with the true texts, and over the C shifts each frame
is right under exactly one, so the mean over the shifts is exactly the chance level 1 / C,
whatever the features (the control averages them: one shuffle alone can be lucky).

Register it in a test with :func:`kit_host` (an in-process plugin on a fresh host). ``spy``
is a head that records the labels its ``fit`` receives, for the no-leak test.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.errors import GestureBenchError
from gesturebench.hookspecs import hookimpl
from gesturebench.interfaces import Encoder, EncoderSpec, Gesture, Head
from gesturebench_jigsaws.gestures import JIGSAWS_DESCRIPTIONS

#: The gestures the colour videos show, each with its colour (RGB in [0, 1]): directions
#: from grey (0.5, 0.5, 0.5) that are far apart (cube corners and face centres).
COLOURS: dict[str, tuple[float, float, float]] = {
    "G1": (0.9, 0.1, 0.1), "G2": (0.1, 0.9, 0.1), "G3": (0.1, 0.1, 0.9),
    "G4": (0.9, 0.9, 0.1), "G5": (0.9, 0.1, 0.9), "G6": (0.1, 0.9, 0.9),
    "G8": (0.9, 0.9, 0.9), "G9": (0.1, 0.1, 0.1),
}
#: what the fake text tower knows: a description's colour (texts, not gesture ids)
TEXT_COLOURS: dict[str, tuple[float, float, float]] = {
    JIGSAWS_DESCRIPTIONS[g].lower(): c for g, c in COLOURS.items()}
LEAD_IN = (0.5, 0.5, 0.5)  #: unlabeled frames are grey: no direction at all
USERS = "BCDE"


def _random_unit(text: str, dim: int) -> np.ndarray:
    seed = int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")
    v = np.random.default_rng(seed).normal(size=dim)
    return v / np.linalg.norm(v)


class ColourText(Encoder):
    """Mean colour of a frame, as a direction in ``dim`` dimensions; texts through a table."""

    def __init__(self, geometry: str = "aligned", dim: int = 16, seed: int = 0,
                 shift: int = 0) -> None:
        import torch

        if geometry not in ("aligned", "scrambled", "shuffled"):
            raise GestureBenchError(f"colour-text: geometry is aligned|scrambled|shuffled, "
                                    f"not {geometry!r}")
        self.geometry, self.dim, self.seed, self.shift = geometry, int(dim), int(seed), int(shift)
        q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(dim, 3)))
        self.basis = q.astype(np.float32)  # (dim, 3), orthonormal columns

        class Mean(torch.nn.Module):
            def __init__(self, basis: np.ndarray) -> None:
                super().__init__()
                self.register_buffer("basis", torch.from_numpy(basis))

            def forward(self, x: torch.Tensor) -> torch.Tensor:
                return (x.mean(dim=(2, 3)) - 0.5) @ self.basis.T

        self._module = Mean(self.basis).eval()
        self.spec = EncoderSpec(name="colour-text", feature_dim=self.dim, input_size=16,
                                mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0), weights="none")

    @property
    def module(self) -> Any:
        return self._module

    def encode(self, batch: Any) -> Any:
        return self._module(batch)

    def config(self) -> dict[str, Any]:
        return {"geometry": self.geometry, "dim": self.dim, "seed": self.seed,
                "shift": self.shift}

    def embed_texts(self, gestures: Sequence[Gesture], *,
                    label_text: str = "description") -> np.ndarray:
        rows = []
        ids = list(COLOURS)
        tau = np.random.default_rng(self.seed).permutation(len(ids))
        drawn = {g: ids[tau[(i + self.shift) % len(ids)]] for i, g in enumerate(ids)}
        for g in gestures:
            text = g.text(label_text)  # type: ignore[arg-type]
            if self.geometry == "shuffled" and g.id in drawn:
                rows.append(self.basis @ (np.asarray(COLOURS[drawn[g.id]]) - 0.5))
            elif self.geometry == "aligned" and text in TEXT_COLOURS:
                rows.append(self.basis @ (np.asarray(TEXT_COLOURS[text]) - 0.5))
            else:
                rows.append(_random_unit(f"{self.seed}:{text}", self.dim))
        out = np.asarray(rows, dtype=np.float32)
        return out / np.linalg.norm(out, axis=1, keepdims=True)


class SpyHead(Head):
    """Records the label values ``fit`` is given (its statistics carry them); predicts 0."""

    def __init__(self, in_dim: int, num_classes: int) -> None:
        self.in_dim, self.num_classes = in_dim, num_classes
        self.seen_labels: list[int] = []

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        self.seen_labels = sorted({int(v) for y in labels for v in np.unique(y)})
        return {"labels_received": self.seen_labels}

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu"
                ) -> list[np.ndarray]:
        return [np.zeros(len(f), dtype=np.int64) for f in features]

    def save(self, path: Path) -> None:
        Path(path).write_text(",".join(map(str, self.seen_labels)))

    def load(self, path: Path) -> None:
        text = Path(path).read_text()
        self.seen_labels = [int(v) for v in text.split(",") if v]


class KitPlugin:
    @hookimpl
    def gesturebench_register_encoders(self, register: Any) -> None:
        register("colour-text", ColourText, capabilities=("text",),
                 summary="test kit: mean colour; a text table of the same directions")
        register("colour", ColourText, summary="test kit: colour-text, not declared as text")

    @hookimpl
    def gesturebench_register_heads(self, register: Any) -> None:
        register("spy", SpyHead, summary="test kit: records the labels fit receives")


def kit_host() -> Iterator[None]:
    """Install the built-ins plus the kit on a fresh plugin host (a generator for fixtures)."""
    from gesturebench import plugins

    host = plugins.PluginHost()
    host.register(KitPlugin(), name="openvocab-kit")
    plugins.reset(host)
    try:
        yield
    finally:
        plugins.reset(None)


def write_colour_jigsaws(root: Path, *, seed: int = 0, users: str = USERS, fps: float = 10.0,
                         segment: tuple[int, int] = (8, 14), repeats: int = 2,
                         noise: float = 0.04) -> Path:
    """Suturing videos in the JIGSAWS layout, one per user: a grey lead-in, then every
    gesture of :data:`COLOURS` ``repeats`` times in a random order (no gesture twice in a
    row), each a run of ``segment`` frames of its colour with Gaussian noise."""
    import cv2

    rng = np.random.default_rng(seed)
    video_dir = root / "Suturing" / "video"
    text_dir = root / "Suturing" / "transcriptions"
    video_dir.mkdir(parents=True, exist_ok=True)
    text_dir.mkdir(parents=True, exist_ok=True)
    ids = list(COLOURS)
    for user in users:
        order: list[str] = []
        for _ in range(repeats):  # rounds of every gesture, shuffled, none twice in a row
            round_ = [str(g) for g in rng.permutation(ids)]
            if order and round_[0] == order[-1]:
                round_.reverse()
            order += round_
        frames = [LEAD_IN] * 4
        lines, start = [], len(frames)
        for g in order:
            n = int(rng.integers(segment[0], segment[1] + 1))
            frames += [COLOURS[g]] * n
            lines.append(f"{start + 1} {start + n} {g}")  # 1-based, inclusive
            start += n
        frames += [LEAD_IN] * 3
        writer = cv2.VideoWriter(str(video_dir / f"Suturing_{user}001_capture1.avi"),
                                 cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 24))
        for colour in frames:
            rgb = np.clip(np.asarray(colour) + rng.normal(0, noise, (24, 32, 3)), 0, 1)
            writer.write((rgb[..., ::-1] * 255).astype(np.uint8))  # BGR
        writer.release()
        (text_dir / f"Suturing_{user}001.txt").write_text("\n".join(lines) + "\n")
    return root


def write_colour_variant(root: Path, unseen: Sequence[str], variant: str, *, seed: int = 0,
                         users: str = USERS, changed: str = USERS[1:], fps: float = 10.0,
                         noise: float = 0.04) -> Path:
    """The videos of :func:`write_colour_jigsaws`' kind in which every frame's noise is
    drawn from its own seed, so a frame keeps its pixels wherever it goes; ``variant`` then
    changes only the ``unseen`` gestures' segments of the ``changed`` users' videos: ``same``
    (none), ``moved`` (to the video's end), ``deleted``, or ``relabelled`` (each to the next
    unseen gesture)."""
    import cv2

    if variant not in ("same", "moved", "deleted", "relabelled"):
        raise ValueError(variant)
    rng = np.random.default_rng(seed)
    video_dir = root / "Suturing" / "video"
    text_dir = root / "Suturing" / "transcriptions"
    video_dir.mkdir(parents=True, exist_ok=True)
    text_dir.mkdir(parents=True, exist_ok=True)
    ids = list(COLOURS)
    hidden = list(unseen)
    for u, user in enumerate(users):
        segments = []  # (gesture, colour, first frame's noise seed, length)
        counter = 100_000 * (u + 1)
        for _ in range(2):
            for g in (str(g) for g in rng.permutation(ids)):
                n = int(rng.integers(8, 15))
                segments.append((g, COLOURS[g], counter, n))
                counter += n
        if user not in changed:
            pass
        elif variant == "moved":
            segments = [s for s in segments if s[0] not in hidden] + \
                [s for s in segments if s[0] in hidden]
        elif variant == "deleted":
            segments = [s for s in segments if s[0] not in hidden]
        elif variant == "relabelled":
            segments = [(hidden[(hidden.index(g) + 1) % len(hidden)] if g in hidden else g,
                         c, k, n) for g, c, k, n in segments]
        frames = [(LEAD_IN, u * 10 + i) for i in range(4)]
        lines, start = [], len(frames)
        for g, colour, first, n in segments:
            frames += [(colour, first + i) for i in range(n)]
            lines.append(f"{start + 1} {start + n} {g}")
            start += n
        frames += [(LEAD_IN, u * 10 + 5 + i) for i in range(3)]
        writer = cv2.VideoWriter(str(video_dir / f"Suturing_{user}001_capture1.avi"),
                                 cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 24))
        for colour, frame_seed in frames:
            jitter = np.random.default_rng(frame_seed).normal(0, noise, (24, 32, 3))
            rgb = np.clip(np.asarray(colour) + jitter, 0, 1)
            writer.write((rgb[..., ::-1] * 255).astype(np.uint8))  # BGR
        writer.release()
        (text_dir / f"Suturing_{user}001.txt").write_text("\n".join(lines) + "\n")
    return root
