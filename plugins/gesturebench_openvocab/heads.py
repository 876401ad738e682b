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
chosen, as calibrated stacking prescribes, on held-out data within the seen gestures: one
training user is held out, the seen gestures are split into pseudo-seen and pseudo-unseen
ones, a copy of the supervised head is trained on the other users' pseudo-seen labels, and γ
maximises the harmonic mean of the held-out user's per-class recall on the pseudo-seen and
the pseudo-unseen gestures under the stacked decision. No frame of a real unseen gesture (nor
where one was) takes part: the fit stage gives every head only the frames it may see. One
limit stays: the encoder was tuned on every seen gesture, the pseudo-unseen ones too, so the
pseudo-unseen texts are easier than the real unseen ones.

Both heads refuse empty label texts, and warn of a text shared by two classes (one of them
can never be predicted by it); the ``open-vocabulary`` protocol refuses those at plan time
unless the suite allows them (``shared_texts: allow``).
"""

from __future__ import annotations

import hashlib
import io
import json
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import DataError, GestureBenchError, GestureBenchWarning
from gesturebench.interfaces import UNLABELED, Head, LabelTexts

from .decode import DurationPrior, decode, duration_prior, log_posteriors, moving_average
from .options import GzslOptions, TextMatchOptions

TEXT_MATCH_FORMAT = "gesturebench-text-match/1"
GZSL_FORMAT = "gesturebench-gzsl/2"


def _texts_sha256(texts: LabelTexts) -> str:
    h = hashlib.sha256(np.ascontiguousarray(texts.embeddings, dtype=np.float32).tobytes())
    h.update(json.dumps([list(texts.ids), list(texts.seen)]).encode())
    return h.hexdigest()


def shared_label_texts(ids: Sequence[str], texts: Sequence[str]) -> str | None:
    """Which classes share one label text (case and spacing aside), naming them; ``None``
    when no two do. Of such classes one can never be predicted by its text."""
    by_text: dict[str, tuple[str, list[str]]] = {}
    for g, t in zip(ids, texts, strict=True):
        by_text.setdefault(" ".join(str(t).lower().split()), (str(t), []))[1].append(g)
    shared = [(t, gs) for t, gs in by_text.values() if len(gs) > 1]
    if not shared:
        return None
    return "; ".join(f"{' and '.join(gs)} share the label text {t!r}"
                     for t, gs in shared) + " (one of them could never be predicted)"


def label_text_problem(ids: Sequence[str], texts: Sequence[str], *,
                       allow_shared: bool = False) -> str | None:
    """Why these classes' label texts cannot be told apart (empty, or, unless
    ``allow_shared``, one text for two classes), naming the gestures; ``None`` when they
    can."""
    empty = [g for g, t in zip(ids, texts, strict=True) if not str(t).strip()]
    if empty:
        return f"empty label text for {', '.join(empty)}"
    return None if allow_shared else shared_label_texts(ids, texts)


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
        if texts.texts:
            problem = label_text_problem(texts.ids, texts.texts, allow_shared=True)
            if problem:
                raise DataError(f"{self.name}: {problem} ({texts.label_text} texts)")
            shared = shared_label_texts(texts.ids, texts.texts)
            if shared:  # refused at plan time unless the suite allowed it: said, not silent
                warnings.warn(f"{self.name}: {shared} ({texts.label_text} texts)",
                              GestureBenchWarning, stacklevel=2)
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


def stacked_gamma(margins: np.ndarray, sent_to: np.ndarray, kept: np.ndarray,
                  truth: np.ndarray, seen: Sequence[int], unseen: Sequence[int],
                  candidates: int = 201) -> tuple[float, dict[str, Any]]:
    """The stacking constant γ of calibrated stacking on held-out frames: per frame, the
    margin (best unseen minus best seen text score), the unseen class it would go to, the
    label it keeps otherwise, and its true label. γ maximises the harmonic mean H of the mean
    per-class recall on the ``seen`` classes (S) and on the ``unseen`` ones (U) of the
    stacked decision ``unseen if margin > γ else kept``."""
    margins = np.asarray(margins, dtype=np.float64)
    truth = np.asarray(truth)
    grid = np.unique(np.quantile(margins, np.linspace(0, 1, candidates)))
    grid = np.concatenate([[grid[0] - 1.0], grid])  # below every margin: send all
    best = (-1.0, 0.0, 0.0, 0.0)
    for gamma in grid:
        pred = np.where(margins > gamma, sent_to, kept)
        s = float(np.mean([np.mean(pred[truth == c] == c) for c in seen]))
        u = float(np.mean([np.mean(pred[truth == c] == c) for c in unseen]))
        h = 2 * s * u / (s + u) if s + u > 0 else 0.0
        if h > best[0]:
            best = (h, float(gamma), s, u)
    h, gamma, s, u = best
    return gamma, {"S": 100 * s, "U": 100 * u, "H": 100 * h}


class GzslHead(_TextHead):
    """A supervised head for the seen gestures, text matching for the unseen ones."""

    name = "gzsl"

    def __init__(self, in_dim: int, num_classes: int, **options: Any) -> None:
        super().__init__(in_dim, num_classes)
        try:
            opts = GzslOptions(**options)
        except Exception as exc:
            raise GestureBenchError(f"gzsl: {' '.join(str(exc).split())}") from None
        inner = dict(opts.seen_head)
        self._inner_name = inner.pop("name")
        self._inner_options = inner
        self.inner = self._new_inner()
        inner_config = {k: v for k, v in self.inner.config().items()
                        if k not in ("in_dim", "num_classes")}
        self._config = {"head": self.name, "in_dim": self.in_dim,
                        "num_classes": self.num_classes,
                        "seen_head": {"name": self._inner_name, **inner_config},
                        "calibration": opts.calibration,
                        "calibration_splits": opts.calibration_splits,
                        "window": opts.window, "logit_scale": opts.logit_scale}
        self.gamma: float | None = None
        self.users: list[str] | None = None

    def _new_inner(self) -> Head:
        from gesturebench import create_head

        return create_head(self._inner_name, in_dim=self.in_dim, num_classes=self.num_classes,
                           **self._inner_options)

    def use_video_users(self, users: Sequence[str]) -> None:
        self.users = [str(u) for u in users]

    def _margins(self, features: np.ndarray, unseen_idx: np.ndarray | None = None,
                 seen_idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per frame: best unseen minus best seen (smoothed) text score, and the best
        unseen class (by default the texts' unseen and seen classes)."""
        texts = self._require_texts()
        seen = np.asarray(texts.seen, dtype=bool)
        unseen_idx = np.flatnonzero(~seen) if unseen_idx is None else unseen_idx
        seen_idx = np.flatnonzero(seen) if seen_idx is None else seen_idx
        scores = self.scores(features)
        prior = self.prior or duration_prior([])
        window = self._config["window"] or prior.window(len(scores), self.num_classes)
        scores = moving_average(scores, window)
        best_unseen = unseen_idx[scores[:, unseen_idx].argmax(axis=1)]
        margin = scores[:, unseen_idx].max(axis=1) - scores[:, seen_idx].max(axis=1)
        return margin, best_unseen.astype(np.int64)

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        """The supervised head on the frames with a seen label (as every other head gets
        them); γ by calibrated stacking on a held-out training user (module docstring)."""
        self._check(features, labels)
        texts = self._require_texts()
        seen_classes = np.flatnonzero(np.asarray(texts.seen, dtype=bool))
        inner_f, inner_y = _labelled(features, labels)
        for y in inner_y:
            if np.isin(y, seen_classes, invert=True).any():
                raise DataError("gzsl: a training label of an unseen gesture was given")
        if not inner_f:
            raise GestureBenchError("gzsl: no training frame carries a seen gesture's label")
        self.prior = duration_prior(labels)
        stats = {"seen_head": self.inner.fit(inner_f, inner_y, seed=seed, device=device,
                                             progress=progress) or {}}
        if len(seen_classes) == self.num_classes:
            self.gamma = None
            stats["calibration"] = {"calibrated": False, "reason": "no unseen gesture: "
                                    "every frame keeps the supervised head's label"}
            warnings.warn("gzsl: no unseen gesture, so no calibration: the head is its "
                          "supervised head alone", GestureBenchWarning, stacklevel=2)
        elif self._config["calibration"] is not None:
            self.gamma = float(self._config["calibration"])
            stats["calibration"] = {"calibrated": False, "reason": "given"}
        else:
            self.gamma, stats["calibration"] = self._calibrate(features, labels, seed, device)
        stats["gamma"] = self.gamma
        stats["labels_given"] = sorted({int(v) for y in inner_y for v in np.unique(y)})
        return stats

    def _calibrate(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray],
                   seed: int, device: str) -> tuple[float, dict[str, Any]]:
        """γ from ``calibration_splits`` (held-out user, pseudo-unseen subset) draws, the
        mean of their γs; 0 (no shift) where the training data cannot be split so."""
        texts = self._require_texts()
        users = self.users if self.users is not None else \
            [f"video {i}" for i in range(len(features))]
        if len(users) != len(features):
            raise GestureBenchError(f"gzsl: {len(users)} video users for {len(features)} "
                                    "training videos")
        gestures = [c for c in np.flatnonzero(np.asarray(texts.seen, dtype=bool))
                    if texts.ids[c] != "unlabeled"]
        n_unseen = int(np.sum(~np.asarray(texts.seen, dtype=bool)))
        rng = np.random.default_rng(seed)
        draws, tried = [], 0
        while len(draws) < self._config["calibration_splits"] and tried < 50:
            tried += 1
            draw = self._draw(features, labels, users, gestures, n_unseen, rng)
            if draw is not None:
                draws.append(draw)
        if not draws:
            warnings.warn("gzsl: the training users cannot be split into a held-out user "
                          "with pseudo-seen and pseudo-unseen gestures; γ = 0 (uncalibrated)",
                          GestureBenchWarning, stacklevel=3)
            return 0.0, {"calibrated": False, "reason": "no held-out user with both "
                         "pseudo-seen and pseudo-unseen gestures (too few users or gestures)"}
        splits = []
        for held, pseudo_unseen in draws:
            gamma, found = self._pseudo_gamma(features, labels, users, held, pseudo_unseen,
                                              seed, device)
            splits.append({"held_out_user": held,
                           "pseudo_unseen": [texts.ids[c] for c in pseudo_unseen],
                           "gamma": gamma, **found})
        gamma = float(np.mean([s["gamma"] for s in splits]))
        return gamma, {"calibrated": True, "method": "calibrated stacking on a held-out "
                       "training user, seen gestures split into pseudo-seen and "
                       "pseudo-unseen", "splits": splits}

    @staticmethod
    def _draw(features: Sequence[np.ndarray], labels: Sequence[np.ndarray],
              users: Sequence[str], gestures: Sequence[int], n_unseen: int,
              rng: np.random.Generator) -> tuple[str, list[int]] | None:
        """One held-out user and pseudo-unseen subset (in the real unseen share), or None
        where the draw leaves a side with no frame."""
        names = sorted(set(users))
        if len(names) < 2 or len(gestures) < 2:
            return None
        held = names[int(rng.integers(len(names)))]
        k = int(np.clip(round(len(gestures) * n_unseen / (n_unseen + len(gestures))), 1,
                        len(gestures) - 1))
        pseudo_unseen = sorted(int(c) for c in rng.choice(gestures, k, replace=False))
        held_y = np.concatenate([y for y, u in zip(labels, users, strict=True) if u == held])
        rest_y = np.concatenate([y for y, u in zip(labels, users, strict=True) if u != held])
        pseudo_seen = [c for c in gestures if c not in pseudo_unseen]
        if not np.isin(held_y, pseudo_unseen).any() or not np.isin(held_y, pseudo_seen).any() \
                or not np.isin(rest_y, pseudo_seen).any():
            return None
        return held, pseudo_unseen

    def _pseudo_gamma(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray],
                      users: Sequence[str], held: str, pseudo_unseen: list[int], seed: int,
                      device: str) -> tuple[float, dict[str, Any]]:
        """γ of one draw: a copy of the supervised head on the other users' pseudo-seen
        labels, stacked with the pseudo-unseen texts on the held-out user's frames."""
        texts = self._require_texts()
        seen = np.flatnonzero(np.asarray(texts.seen, dtype=bool))
        pseudo_seen = np.array([c for c in seen if c not in pseudo_unseen], dtype=np.int64)
        hidden = np.asarray(pseudo_unseen, dtype=np.int64)
        train_f, train_y = _labelled(
            [f for f, u in zip(features, users, strict=True) if u != held],
            [np.where(np.isin(y, hidden), UNLABELED, y)
             for y, u in zip(labels, users, strict=True) if u != held])
        aux = self._new_inner()
        aux.fit(train_f, train_y, seed=seed, device=device)
        calib = [(np.asarray(f), np.asarray(y)) for f, y, u in zip(features, labels, users,
                                                                   strict=True)
                 if u == held and len(f)]
        kept = aux.predict([f for f, _ in calib], device=device)
        margins, sent = zip(*(self._margins(f, hidden, pseudo_seen) for f, _ in calib),
                            strict=True)
        truth = np.concatenate([y for _, y in calib])
        classes_seen = [int(c) for c in pseudo_seen if (truth == c).any()]
        classes_unseen = [int(c) for c in hidden if (truth == c).any()]
        return stacked_gamma(np.concatenate(margins), np.concatenate(sent),
                             np.concatenate(kept), truth, classes_seen, classes_unseen)

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu"
                ) -> list[np.ndarray]:
        self._check(features, None)
        if self.prior is None:
            raise GestureBenchError("gzsl: predict before fit or load")
        supervised = self.inner.predict(features, device=device)
        if self.gamma is None:  # no unseen gesture: nothing to stack
            return [np.asarray(p, dtype=np.int64) for p in supervised]
        out = []
        for f, pred in zip(features, supervised, strict=True):
            if len(f) == 0:
                out.append(np.zeros(0, dtype=np.int64))
                continue
            margin, unseen = self._margins(np.asarray(f))
            out.append(np.where(margin > self.gamma, unseen, pred).astype(np.int64))
        return out

    def save(self, path: Path) -> None:
        if self.prior is None:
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
        self.gamma = None if doc["gamma"] is None else float(doc["gamma"])
        self.prior = _prior_of(doc["prior"])


def _labelled(features: Sequence[np.ndarray], labels: Sequence[np.ndarray]
              ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Each video's frames that carry a label (videos with none left out)."""
    out_f, out_y = [], []
    for f, y in zip(features, labels, strict=True):
        y = np.asarray(y)
        keep = y != UNLABELED
        if keep.any():
            out_f.append(np.asarray(f)[keep])
            out_y.append(y[keep].astype(np.int64))
    return out_f, out_y
