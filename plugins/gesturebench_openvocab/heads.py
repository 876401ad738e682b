"""The open-vocabulary heads: ``text-match`` (trained on nothing) and ``gzsl`` (stacked).

Both read the classes' label-text embeddings (:class:`gesturebench.interfaces.LabelTexts`)
that the extract stage made with the encoder's text tower, and compare them with the frame
features by cosine: the features must be in the texts' space (CLIP-like encoders:
``feature: proj``).

``text-match`` predicts each frame's class as the most similar label text, decoded over time
(:mod:`.decode`). Its fit reads nothing but the lengths of the training users' visible
segments, for the duration prior and the smoothing window.

``gzsl`` is generalised zero-shot by calibrated stacking (Chao et al., 2016): a supervised
head (MS-TCN++ by default) is trained on the seen gestures' labels only; a frame goes to an
unseen gesture (the most similar unseen text) when its best unseen text score beats its best
seen one by more than a constant γ, and otherwise keeps the supervised head's label. γ is
chosen on the training users, who carry labels of the seen gestures only: it balances
(harmonic mean) keeping their seen-labelled frames with the seen gestures and sending their
other frames (unlabeled, or of gestures nobody labelled) to the unseen ones.
"""

from __future__ import annotations

import hashlib
import io
import json
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import UNLABELED, Head, LabelTexts

from .decode import DurationPrior, decode, duration_prior, log_posteriors, moving_average
from .options import GzslOptions, TextMatchOptions

TEXT_MATCH_FORMAT = "gesturebench-text-match/1"
GZSL_FORMAT = "gesturebench-gzsl/1"


def _texts_sha256(texts: LabelTexts) -> str:
    h = hashlib.sha256(np.ascontiguousarray(texts.embeddings, dtype=np.float32).tobytes())
    h.update(json.dumps([list(texts.ids), list(texts.seen)]).encode())
    return h.hexdigest()


def _prior_of(doc: dict[str, Any]) -> DurationPrior:
    return DurationPrior(**doc)


class _TextHead(Head):
    """What both heads share: the texts, their checks, and per-frame text scores."""

    name = ""

    def __init__(self, in_dim: int, num_classes: int) -> None:
        if in_dim < 1 or num_classes < 1:
            raise GestureBenchError(f"{self.name}: in_dim and num_classes must be positive")
        self.in_dim, self.num_classes = int(in_dim), int(num_classes)
        self.texts: LabelTexts | None = None
        self.prior: DurationPrior | None = None

    def use_label_texts(self, texts: LabelTexts) -> None:
        emb = np.asarray(texts.embeddings)
        if emb.ndim != 2 or emb.shape[0] != self.num_classes:
            raise GestureBenchError(f"{self.name}: {emb.shape[0] if emb.ndim else 0} label "
                                    f"texts for {self.num_classes} classes")
        if emb.shape[1] != self.in_dim:
            raise GestureBenchError(
                f"{self.name}: label texts are {emb.shape[1]}-D and frame features "
                f"{self.in_dim}-D: they are not in one space (CLIP-like encoders: feature: "
                "proj)")
        self.texts = texts

    def _require_texts(self) -> LabelTexts:
        if self.texts is None:
            raise GestureBenchError(f"{self.name}: no label texts (use_label_texts first; "
                                    "the head is registered with the capability "
                                    "'label-texts', which makes the runner give them)")
        return self.texts

    def _check(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray] | None
               ) -> None:
        for i, f in enumerate(features):
            f = np.asarray(f)
            if f.ndim != 2 or f.shape[1] != self.in_dim:
                raise DataError(f"{self.name}: video {i}: features must be (T, {self.in_dim}),"
                                f" got {f.shape}")
            if labels is not None:
                y = np.asarray(labels[i])
                if y.shape != (f.shape[0],):
                    raise DataError(f"{self.name}: video {i}: labels of shape {y.shape} for "
                                    f"{f.shape[0]} feature frames")
                bad = (y != UNLABELED) & ((y < 0) | (y >= self.num_classes))
                if bad.any():
                    raise DataError(f"{self.name}: video {i}: labels must be in 0.."
                                    f"{self.num_classes - 1} or UNLABELED")

    def scores(self, features: np.ndarray) -> np.ndarray:
        """``(T, C)`` log-probabilities of each class from the text similarities."""
        texts = self._require_texts()
        return log_posteriors(features, texts.embeddings, self._config["logit_scale"])

    def config(self) -> dict[str, Any]:
        return dict(self._config)

    def _write(self, path: Path, doc: dict[str, Any], extra: dict[str, np.ndarray]) -> None:
        buffer = io.BytesIO()
        np.savez(buffer, meta=np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8),
                 **extra)
        atomic_write_bytes(Path(path), buffer.getvalue())

    def _read(self, path: Path, fmt: str) -> tuple[dict[str, Any], Any]:
        path = Path(path)
        try:
            arrays = np.load(path, allow_pickle=False)
            doc = json.loads(arrays["meta"].tobytes().decode())
        except FileNotFoundError:
            raise GestureBenchError(f"{path}: head state not found") from None
        except Exception as exc:
            raise GestureBenchError(f"{path}: not a {self.name} state ({exc})") from None
        if doc.get("format") != fmt:
            raise GestureBenchError(f"{path}: not a {self.name} state")
        if doc.get("config") != json.loads(json.dumps(self._config)):
            raise GestureBenchError(f"{path}: the state is of another {self.name} "
                                    f"configuration ({doc.get('config')})")
        if self.texts is not None and doc.get("texts_sha256") not in (None,
                                                                      _texts_sha256(self.texts)):
            raise GestureBenchError(f"{path}: the state was fitted with other label texts")
        return doc, arrays


class TextMatchHead(_TextHead):
    """Each frame is the gesture whose label text is most similar; decoded over time."""

    name = "text-match"

    def __init__(self, in_dim: int, num_classes: int, **options: Any) -> None:
        super().__init__(in_dim, num_classes)
        try:
            opts = TextMatchOptions(**options)
        except Exception as exc:
            raise GestureBenchError(f"text-match: {' '.join(str(exc).split())}") from None
        self._config = {"head": self.name, "in_dim": self.in_dim,
                        "num_classes": self.num_classes, **opts.model_dump(mode="json")}

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        """Nothing is trained: only the visible segments' lengths set the duration prior
        (labels' classes are never read)."""
        self._check(features, labels)
        self.prior = duration_prior(labels, states=self._config["states"])
        given = sorted({int(v) for y in labels for v in np.unique(y) if v != UNLABELED})
        return {"prior": self.prior.to_json(), "videos": len(features),
                "labels_given": given, "trained_parameters": 0}

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu"
                ) -> list[np.ndarray]:
        self._check(features, None)
        prior = self.prior or duration_prior([], states=self._config["states"])
        out = []
        for f in features:
            if len(f) == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            out.append(decode(self.scores(f), self._config["decode"], prior,
                              self._config["window"]))
        return out

    def save(self, path: Path) -> None:
        if self.prior is None:
            raise GestureBenchError("text-match: save before fit")
        self._write(path, {"format": TEXT_MATCH_FORMAT, "config": self._config,
                           "prior": self.prior.to_json(),
                           "texts_sha256": None if self.texts is None
                           else _texts_sha256(self.texts)}, {})

    def load(self, path: Path) -> None:
        doc, _ = self._read(path, TEXT_MATCH_FORMAT)
        self.prior = _prior_of(doc["prior"])


def calibrate(margins: np.ndarray, seen: np.ndarray) -> tuple[float, dict[str, Any]]:
    """The stacking constant γ on training frames: ``margins`` (best unseen minus best seen
    text score per frame) and ``seen`` (the frame carries a seen gesture's label). γ
    maximises the harmonic mean of the seen frames kept with the seen gestures
    (margin ≤ γ) and the other frames sent to the unseen ones (margin > γ)."""
    margins = np.asarray(margins, dtype=np.float64)
    seen = np.asarray(seen, dtype=bool)
    if not seen.any() or seen.all():
        return 0.0, {"calibrated": False, "reason": "the training users have no "
                     + ("seen-labelled" if not seen.any() else "unlabeled") + " frames"}
    candidates = np.unique(np.quantile(margins, np.linspace(0, 1, 201)))
    ms, mo = np.sort(margins[seen]), np.sort(margins[~seen])
    keep = np.searchsorted(ms, candidates, side="right") / ms.size  # seen with margin <= γ
    send = 1.0 - np.searchsorted(mo, candidates, side="right") / mo.size  # other, > γ
    harmonic = np.where(keep + send > 0, 2 * keep * send / np.maximum(keep + send, 1e-12), 0)
    best = int(np.argmax(harmonic))
    return float(candidates[best]), {"calibrated": True, "seen_kept": float(keep[best]),
                                     "other_sent": float(send[best]),
                                     "harmonic": float(harmonic[best]),
                                     "frames_seen": int(seen.sum()),
                                     "frames_other": int((~seen).sum())}


class GzslHead(_TextHead):
    """A supervised head for the seen gestures, text matching for the unseen ones."""

    name = "gzsl"

    def __init__(self, in_dim: int, num_classes: int, **options: Any) -> None:
        super().__init__(in_dim, num_classes)
        try:
            opts = GzslOptions(**options)
        except Exception as exc:
            raise GestureBenchError(f"gzsl: {' '.join(str(exc).split())}") from None
        from gesturebench import create_head

        inner = dict(opts.seen_head)
        inner_name = inner.pop("name")
        self.inner = create_head(inner_name, in_dim=self.in_dim, num_classes=self.num_classes,
                                 **inner)
        inner_config = {k: v for k, v in self.inner.config().items()
                        if k not in ("in_dim", "num_classes")}
        self._config = {"head": self.name, "in_dim": self.in_dim,
                        "num_classes": self.num_classes,
                        "seen_head": {"name": inner_name, **inner_config},
                        "calibration": opts.calibration, "window": opts.window,
                        "logit_scale": opts.logit_scale}
        self.gamma: float | None = None

    def _margins(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per frame: best unseen minus best seen (smoothed) text score, and the best
        unseen class."""
        texts = self._require_texts()
        seen = np.asarray(texts.seen, dtype=bool)
        scores = self.scores(features)
        prior = self.prior or duration_prior([])
        window = self._config["window"] or prior.window(len(scores), self.num_classes)
        scores = moving_average(scores, window)
        unseen_idx = np.flatnonzero(~seen)
        if unseen_idx.size == 0 or not seen.any():
            fill = np.inf if not seen.any() else -np.inf
            best = unseen_idx[0] if unseen_idx.size else 0
            return np.full(len(scores), fill), np.full(len(scores), best, dtype=np.int64)
        best_unseen = unseen_idx[scores[:, unseen_idx].argmax(axis=1)]
        margin = scores[:, unseen_idx].max(axis=1) - scores[:, seen].max(axis=1)
        return margin, best_unseen.astype(np.int64)

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        """The supervised head on the frames with a seen label (as every other head gets
        them); γ on every training frame, from the text scores and whether it is labelled."""
        self._check(features, labels)
        texts = self._require_texts()
        seen_classes = np.flatnonzero(np.asarray(texts.seen, dtype=bool))
        inner_f, inner_y = [], []
        for f, y in zip(features, labels, strict=True):
            y = np.asarray(y)
            keep = y != UNLABELED
            if np.isin(y[keep], seen_classes, invert=True).any():
                raise DataError("gzsl: a training label of an unseen gesture was given")
            if keep.any():
                inner_f.append(np.asarray(f)[keep])
                inner_y.append(y[keep].astype(np.int64))
        if not inner_f:
            raise GestureBenchError("gzsl: no training frame carries a seen gesture's label")
        self.prior = duration_prior(labels)
        stats = {"seen_head": self.inner.fit(inner_f, inner_y, seed=seed, device=device,
                                             progress=progress) or {}}
        if self._config["calibration"] is not None:
            self.gamma = float(self._config["calibration"])
            stats["calibration"] = {"calibrated": False, "reason": "given"}
        else:
            margins, is_seen = [], []
            for f, y in zip(features, labels, strict=True):
                if len(f):
                    margins.append(self._margins(np.asarray(f))[0])
                    is_seen.append(np.asarray(y) != UNLABELED)
            self.gamma, stats["calibration"] = calibrate(np.concatenate(margins),
                                                         np.concatenate(is_seen))
        stats["gamma"] = self.gamma
        stats["labels_given"] = sorted({int(v) for y in inner_y for v in np.unique(y)})
        return stats

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu"
                ) -> list[np.ndarray]:
        self._check(features, None)
        if self.gamma is None:
            raise GestureBenchError("gzsl: predict before fit or load")
        supervised = self.inner.predict(features, device=device)
        out = []
        for f, pred in zip(features, supervised, strict=True):
            if len(f) == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            margin, unseen = self._margins(np.asarray(f))
            out.append(np.where(margin > self.gamma, unseen, pred).astype(np.int64))
        return out

    def save(self, path: Path) -> None:
        if self.gamma is None or self.prior is None:
            raise GestureBenchError("gzsl: save before fit")
        with tempfile.TemporaryDirectory(prefix="gzsl-") as tmp:
            inner = Path(tmp) / "seen_head"
            self.inner.save(inner)
            blob = np.frombuffer(inner.read_bytes(), dtype=np.uint8)
        self._write(path, {"format": GZSL_FORMAT, "config": self._config, "gamma": self.gamma,
                           "prior": self.prior.to_json(),
                           "texts_sha256": None if self.texts is None
                           else _texts_sha256(self.texts)}, {"seen_head": blob})

    def load(self, path: Path) -> None:
        doc, arrays = self._read(path, GZSL_FORMAT)
        with tempfile.TemporaryDirectory(prefix="gzsl-") as tmp:
            inner = Path(tmp) / "seen_head"
            inner.write_bytes(arrays["seen_head"].tobytes())
            self.inner.load(inner)
        self.gamma = float(doc["gamma"])
        self.prior = _prior_of(doc["prior"])
