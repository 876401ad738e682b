"""What each stage kind does. A stage reads its inputs from the cache and writes one entry.

Workers are created from plain data (paths and strings) so an executor can ship them to
another process or a Slurm job; the datasets and plugin objects are opened lazily there.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gesturebench import create_dataset, create_encoder, create_head, metrics
from gesturebench.cache import Cache, atomic_write_json
from gesturebench.device import resolve_device
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import (
    UNLABELED,
    Dataset,
    Gesture,
    LabelTexts,
    Vocabulary,
)
from gesturebench.stages import checks
from gesturebench.stages.combine import join_features
from gesturebench.stages.ddp import launch, read_stage
from gesturebench.stages.plan import check_tuning_leak
from gesturebench.stages.specs import (
    CACHE_KIND,
    CombineSpec,
    DatasetRef,
    EncoderRef,
    ExtractSpec,
    FitSpec,
    HeadRef,
    ScoreSpec,
    Stage,
    TextsRef,
    TextsToEmbed,
    TuneSpec,
)


def head_labels(labels: np.ndarray, policy: str, n_classes: int) -> np.ndarray:
    """Unlabeled frames become one extra class under ``class``; ``drop`` is handled by masks."""
    if policy == "class":
        return np.where(labels == UNLABELED, n_classes, labels)
    return labels


def visible_labels(labels: np.ndarray, visible: Collection[int] | None, policy: str,
                   n_classes: int) -> np.ndarray:
    """The head labels a head may see (:func:`head_labels`): frames of gestures outside
    ``visible`` (label values; ``None``: all are visible) become :data:`UNLABELED` and are
    never fitted on, whatever the unlabeled policy (under ``class`` they do not join the
    unlabeled class: that would tell the head where they are)."""
    out = head_labels(labels, policy, n_classes)
    if visible is None:
        return out
    hidden = (labels != UNLABELED) & ~np.isin(labels, np.fromiter(visible, dtype=np.int64))
    return np.where(hidden, UNLABELED, out)


@dataclass
class StageWorker:
    """Runs stages by kind; picklable (paths and strings only) for out-of-process executors."""

    cache_root: str
    device: str = "cpu"
    _datasets: dict[str, Dataset] = field(default_factory=dict, repr=False)
    progress: Any = field(default=None, repr=False)
    executed: list[str] = field(default_factory=list, repr=False)  #: stages computed here

    def __getstate__(self) -> dict[str, Any]:
        return {"cache_root": self.cache_root, "device": self.device,
                "_datasets": {}, "progress": None, "executed": []}

    @property
    def cache(self) -> Cache:
        return Cache(self.cache_root)

    def dataset(self, ref: DatasetRef) -> Dataset:
        if ref.key not in self._datasets:
            self._datasets[ref.key] = create_dataset(ref.name, root=ref.root,
                                                     **ref.plugin_options())
        return self._datasets[ref.key]

    def device_for(self, stage: Stage) -> str:
        """The device asked for, resolved in the process that runs ``stage`` (a Slurm job
        resolves ``auto`` on its own node). A stage that needs no GPU (``score``) runs on the
        CPU of a node that has none, whatever was asked."""
        if not stage.gpu and self.device.startswith("cuda") and resolve_device() == "cpu":
            return "cpu"
        return resolve_device(self.device)

    def __call__(self, stage: Stage) -> bool:
        """Run ``stage`` unless its entry is cached; True when it was computed."""
        cache = self.cache
        if cache.get(CACHE_KIND[stage.kind], stage.id) is not None:
            return False
        spec = stage.spec
        if isinstance(spec, TuneSpec):
            self._tune(stage, spec, cache)
        elif isinstance(spec, ExtractSpec):
            self._extract(stage, spec, cache)
        elif isinstance(spec, CombineSpec):  # a combined encoder: its parts' features, joined
            join_features(stage, spec, cache)
        elif isinstance(spec, FitSpec):
            self._fit(stage, spec, cache)
        elif isinstance(spec, ScoreSpec):
            self._score(stage, spec, cache)
        else:  # pragma: no cover - the spec union is closed
            raise TypeError(f"{stage.label}: no worker for {type(spec).__name__}")
        if stage.inputs:
            write_key_inputs(cache, stage, self.device_for(stage))
        self.executed.append(stage.id)
        return True

    # ---- stages ------------------------------------------------------------------------

    @staticmethod
    def _encoder(ref: EncoderRef) -> Any:
        return create_encoder(ref.name, **ref.options)

    def _tune(self, stage: Stage, spec: TuneSpec, cache: Cache) -> None:
        from gesturebench.data.clips import make_tuning_data

        nproc = spec.encoder.torchrun or 1
        if nproc > 1 and "WORLD_SIZE" not in os.environ:
            launch(stage, self.cache_root, self.device_for(stage), nproc)
            if cache.get("tuned", stage.id) is None:
                raise GestureBenchError(f"{stage.label}: torchrun finished without weights")
            return
        t0 = time.perf_counter()
        dataset = self.dataset(spec.dataset)
        plan = spec.plan
        leaked = set(plan.video_ids) & set(plan.held_out)
        if leaked:
            raise GestureBenchError(f"tuning set contains held-out videos: {sorted(leaked)}")
        encoder = self._encoder(spec.encoder)
        data = make_tuning_data(dataset, plan, size=encoder.spec.input_size, seed=spec.seed)
        workdir = cache.root / "work" / "tune" / stage.id
        stats = encoder.tune(data, workdir, device=self.device_for(stage),
                             progress=self.progress) or {}
        users = sorted({dataset.video(v).user for v in plan.video_ids})
        meta = {"stats": stats, "split_hash": plan.split_hash, "video_ids": list(plan.video_ids),
                "users": users,
                "gestures": None if plan.gestures is None else list(plan.gestures),
                "label_text": plan.label_text, "n_clips": len(data.clips),
                "seconds": time.perf_counter() - t0}
        if int(os.environ.get("RANK", "0")) != 0:
            return  # under torchrun only rank 0 writes
        with cache.writer("tuned", stage.id, meta) as d:
            encoder.save_tuned(d / "weights.pt")
        shutil.rmtree(workdir, ignore_errors=True)  # resume checkpoints are no longer needed

    def _extract(self, stage: Stage, spec: ExtractSpec, cache: Cache) -> None:
        from gesturebench.stages.direct import reads_pixels
        from gesturebench.stages.extract import ExtractStats, default_workers, encoder_features

        t0 = time.perf_counter()
        dataset = self.dataset(spec.dataset)
        name = spec.encoder.name
        # verified, so that a damaged feature file is recomputed here, not failed on later
        todo = [v for v in spec.videos if cache.get("features", spec.features[v]) is None]
        texts = spec.texts
        embed = texts is not None and cache.get("texts", texts.key) is None
        ex = spec.extract
        stats = ExtractStats(workers=0)
        if todo or embed:
            encoder = self._encoder(spec.encoder)
            if spec.tune:
                entry = cache.get("tuned", spec.tune)
                if entry is None:
                    raise GestureBenchError(f"tuned weights {spec.tune[:12]} are missing")
                encoder.load_tuned(entry / "weights.pt")
            if todo and reads_pixels(name):  # the kit's checks, on a sample
                checks.encoder_sample(encoder, name)
            # Several videos decode at once; each is cached as soon as its features are
            # complete, so a killed stage keeps the videos it finished.
            workers = ex.workers or default_workers(self.device_for(stage))
            for video, array in encoder_features(
                    encoder, [dataset.video(v) for v in todo], name=name, stride=ex.stride,
                    batch_size=ex.batch_size, device=self.device_for(stage),
                    precision=ex.precision, workers=workers, progress=self.progress,
                    stats=stats):
                cache.put_array("features", spec.features[video.id], array,
                                {"video": video.id, "encoder_key": spec.encoder_key,
                                 "stride": ex.stride, "shape": list(array.shape)},
                                refs=[("tuned", spec.tune)] if spec.tune else ())
            if texts is not None and embed:
                embed_label_texts(encoder, texts, cache, spec)
        refs = [("features", k) for k in spec.features.values()]
        if texts is not None:
            refs.append(("texts", texts.key))
        with cache.writer("extracted", stage.id, {"videos": spec.features, "computed": len(todo),
                                                   "workers": stats.workers,
                                                   "frames_decoded": stats.frames_decoded,
                                                   "texts": None if texts is None
                                                   else texts.key,
                                                   "seconds": time.perf_counter() - t0},
                          refs=refs):
            pass

    def _load(self, cache: Cache, dataset: Dataset, keys: dict[str, str], stride: int,
              n_classes: int, *, visible: Collection[int] | None = None
              ) -> tuple[list[np.ndarray], list[np.ndarray], list[str]]:
        """Features and head labels per video: only the frames with a label the head may
        see (``visible``: label values; ``None``: all)."""
        feats, labels, ids = [], [], []
        for vid, key in keys.items():
            array = cache.get_array("features", key)
            if array is None:
                raise GestureBenchError(f"features of {vid} ({key[:12]}) are missing or damaged")
            video = dataset.video(vid)
            y = checks.labels_fit(dataset.labels(video), video, dataset.name)[::stride]
            if len(y) != len(array):
                raise GestureBenchError(f"{vid}: {len(array)} features for {len(y)} labels")
            y = visible_labels(y, visible, dataset.unlabeled, n_classes)
            keep = y != UNLABELED
            if not keep.any():
                continue
            feats.append(np.asarray(array[keep], dtype=np.float32))
            labels.append(y[keep].astype(np.int64))
            ids.append(vid)
        return feats, labels, ids

    @staticmethod
    def _feature_dim(cache: Cache, keys: dict[str, str]) -> int:
        """The features' width, read from the first training video's features."""
        for vid, key in keys.items():
            array = cache.get_array("features", key)
            if array is None:
                raise GestureBenchError(f"features of {vid} ({key[:12]}) are missing or damaged")
            return int(array.shape[1])
        raise GestureBenchError("no training videos")

    @staticmethod
    def _head(ref: HeadRef, in_dim: int, n_classes: int) -> Any:
        return create_head(ref.name, in_dim=in_dim, num_classes=n_classes, **ref.options)

    @staticmethod
    def _n_classes(dataset: Dataset, task: str, classes: str = "task"
                   ) -> tuple[Vocabulary, int]:
        """The task's vocabulary and the head's class count: the task's gestures (and the
        unlabeled class), or at least the dataset's whole label space (``scoring: {classes:
        dataset}``, the paper code's 15 JIGSAWS classes; the classes past the task's are
        never a target)."""
        vocab = dataset.vocabulary(task)
        n = len(vocab) + (1 if dataset.unlabeled == "class" else 0)
        if classes == "dataset":
            n = max(n, len(dataset.full_vocabulary()) + (1 if dataset.unlabeled == "class"
                                                           else 0))
        return vocab, n

    @staticmethod
    def _visible(vocab: Vocabulary, head_gestures: Collection[str] | None) -> set[int] | None:
        if head_gestures is None:
            return None
        allowed = set(head_gestures)
        return {i for i, g in enumerate(vocab.ids) if g in allowed}

    @staticmethod
    def _label_texts(cache: Cache, spec: FitSpec | ScoreSpec, vocab: Vocabulary,
                     n_classes: int) -> LabelTexts:
        """The classes' label-text embeddings (made by the extract stage) for the head."""
        ref: TextsRef | None = spec.texts
        if ref is None:
            raise GestureBenchError(f"head {spec.head.name!r} reads label texts, and this "
                                    "stage has none")
        array = cache.get_array("texts", ref.key)
        if array is None:
            raise GestureBenchError(f"label-text embeddings {ref.key[:12]} are missing or "
                                    "damaged")
        ids = list(vocab.ids) + (["unlabeled"] if n_classes > len(vocab) else [])
        if array.shape[0] != n_classes:
            raise GestureBenchError(f"label-text embeddings {ref.key[:12]} have "
                                    f"{array.shape[0]} rows for {n_classes} classes")
        visible = spec.head_gestures
        seen = tuple(visible is None or g in visible or g == "unlabeled" for g in ids)
        words = [g.text(ref.label_text) for g in vocab.gestures]
        if n_classes > len(vocab):
            words.append(Gesture("unlabeled", vocab.lead_in or "unlabeled", "Gesture 0")
                         .text(ref.label_text))  # as the plan embeds it
        return LabelTexts(np.asarray(array, dtype=np.float32), tuple(ids), seen,
                          ref.label_text, tuple(words))

    def _fit(self, stage: Stage, spec: FitSpec, cache: Cache) -> None:
        t0 = time.perf_counter()
        dataset = self.dataset(spec.dataset)
        vocab, n_classes = self._n_classes(dataset, spec.task, spec.scoring.classes)
        if spec.reads_texts and spec.scoring.classes != "task":
            raise GestureBenchError(f"{stage.label}: scoring classes: dataset sizes a head by "
                                    "the dataset's labels; a head matching label texts has "
                                    "one class per text of the task")
        # Labels of gestures outside head_gestures are unlabeled for the head, and every head
        # (text-matching ones too) gets only the frames whose label it may see: nothing of
        # an unseen gesture's frames, not even where they are, reaches a fit.
        feats, labels, ids = self._load(cache, dataset, spec.features, spec.stride, len(vocab),
                                        visible=self._visible(vocab, spec.head_gestures))
        if not feats and not spec.reads_texts:  # text matching can be fitted on nothing
            raise GestureBenchError(f"{stage.label}: no labelled training frames")
        in_dim = int(feats[0].shape[1]) if feats else self._feature_dim(cache, spec.features)
        head = self._head(spec.head, in_dim, n_classes)
        if spec.reads_texts:
            head.use_label_texts(self._label_texts(cache, spec, vocab, n_classes))
        if spec.video_users:
            head.use_video_users([dataset.video(v).user for v in ids])
        stats = checks.fit_result(head.fit(feats, labels, seed=spec.seed,
                                           device=self.device_for(stage),
                                           progress=self.progress), spec.head.name)
        shown = sorted({int(v) for y in labels for v in np.unique(y) if v != UNLABELED})
        meta = {"stats": stats, "train": ids, "in_dim": in_dim, "num_classes": n_classes,
                "head_gestures": None if spec.head_gestures is None
                else list(spec.head_gestures),
                "labels_given": shown, "seconds": time.perf_counter() - t0}
        refs = [("features", k) for k in spec.features.values()]
        if spec.texts is not None:
            refs.append(("texts", spec.texts.key))
        with cache.writer("heads", stage.id, meta, refs=refs) as d:
            head.save(d / "head.pt")

    def _score(self, stage: Stage, spec: ScoreSpec, cache: Cache) -> None:
        t0 = time.perf_counter()
        for tune in spec.tunes:  # what was really tuned on, as its entry records it
            check_tuning_leak((tuned_meta(cache, tune) or {}).get("video_ids", ()), spec.test,
                              stage.label)
        dataset = self.dataset(spec.dataset)
        vocab, n_classes = self._n_classes(dataset, spec.task, spec.scoring.classes)
        end, empty = spec.scoring.segment_end, spec.scoring.empty
        fit_entry = cache.get("heads", spec.fit)
        if fit_entry is None:
            raise GestureBenchError(f"head {spec.fit[:12]} is missing")
        fit_meta = json.loads((fit_entry / "manifest.json").read_text())["meta"]
        feats, labels, ids = self._load(cache, dataset, spec.features, spec.stride, len(vocab))
        if not feats:
            raise GestureBenchError(f"{stage.label}: no labelled test frames")
        head = self._head(spec.head, fit_meta["in_dim"], n_classes)
        if spec.reads_texts:
            head.use_label_texts(self._label_texts(cache, spec, vocab, n_classes))
        head.load(fit_entry / "head.pt")
        preds = head.predict(feats, device=self.device_for(stage))
        names = list(vocab.ids) + (["unlabeled"] if n_classes > len(vocab) else [])
        # Both per-gesture scores, for every gesture of the task (None: the gesture is in
        # neither the fold's test frames nor the predictions): the segmental F1@10, and the
        # frame-wise F1 that the paper's per-gesture tables print.
        segmental = metrics.per_class_f1(preds, labels, k=0.10, classes=range(len(names)),
                                         segment_end=end)
        frame = metrics.per_class_frame_f1(preds, labels, classes=range(len(names)))
        recall = metrics.per_class_recall(preds, labels, classes=range(len(names)))
        doc = {"pooled": metrics.score(preds, labels, pooling="pooled", segment_end=end,
                                       empty=empty),
               "per_video": metrics.score(preds, labels, pooling="per_video",
                                          segment_end=end, empty=empty),
               "per_gesture_f1@10": {g: segmental.get(c) for c, g in enumerate(names)},
               "per_gesture_frame_f1": {g: frame[c] for c, g in enumerate(names)},
               "per_gesture_recall": {g: recall[c] for c, g in enumerate(names)},
               # each test video's own scores: a per-video spread, and challenges that rank
               # on per-video means (SAR-RARP50) read them
               "by_video": {vid: metrics.score([pr], [y], segment_end=end, empty=empty)
                            for vid, pr, y in zip(ids, preds, labels, strict=True)},
               "videos": ids, "seconds": time.perf_counter() - t0}
        with cache.writer("scores", stage.id, doc, refs=[("heads", spec.fit)] + [
                ("features", k) for k in spec.features.values()]) as d:
            np.savez_compressed(d / "predictions.npz",
                                **{vid: pr.astype(np.int16) for vid, pr in zip(ids, preds,
                                                                               strict=True)})
            (d / "metrics.json").write_text(json.dumps(doc, indent=2))


def embed_label_texts(encoder: Any, texts: TextsToEmbed, cache: Cache,
                      spec: ExtractSpec) -> np.ndarray:
    """Embed a cell's label texts with ``encoder`` (:meth:`Encoder.embed_texts`) and store
    them: one unit row per class, in the space of the encoder's frame features."""
    gestures = [Gesture(*g) for g in texts.gestures]
    name = encoder.spec.name
    array = np.asarray(encoder.embed_texts(gestures, label_text=texts.label_text),
                       dtype=np.float32)
    dim = encoder.spec.feature_dim
    if array.shape != (len(gestures), dim):
        raise GestureBenchError(
            f"{name}: embed_texts gave {array.shape} for {len(gestures)} texts; frame "
            f"features are {dim}-D, and texts must be in the same space (CLIP-like encoders: "
            "feature: proj)")
    if not np.isfinite(array).all():
        raise GestureBenchError(f"{name}: non-finite label-text embeddings")
    norms = np.linalg.norm(array, axis=1, keepdims=True)
    array = array / np.maximum(norms, 1e-12)
    cache.put_array("texts", texts.key, array,
                    {"ids": [g.id for g in gestures], "label_text": texts.label_text,
                     "encoder_key": spec.encoder_key},
                    refs=[("tuned", spec.tune)] if spec.tune else ())
    return array


def write_key_inputs(cache: Cache, stage: Stage, device: str | None = None) -> None:
    """Keep what a stage's key was computed from beside the cache, for ``cache explain``,
    and the device it ran on (never in the key)."""
    atomic_write_json(key_inputs_path(cache, stage.id),
                      {"key": stage.id, "kind": stage.kind, "label": stage.label,
                       "inputs": stage.inputs, "device": device})


def key_inputs_path(cache: Cache, key: str) -> Path:
    return cache.root / "explain" / key[:2] / f"{key}.json"


def stage_seconds(cache: Cache, stage_kind: str, key: str | None) -> float:
    if not key or not cache.exists(CACHE_KIND[stage_kind], key):
        return 0.0
    return float(cache.meta(CACHE_KIND[stage_kind], key).get("seconds", 0.0))


def read_score(cache: Cache, key: str) -> dict[str, Any] | None:
    entry = cache.get("scores", key)
    if entry is None:
        return None
    return json.loads((entry / "metrics.json").read_text())


def tuned_meta(cache: Cache, key: str | None) -> dict[str, Any] | None:
    if not key or not cache.exists("tuned", key):
        return None
    return cache.meta("tuned", key)


__all__ = ["StageWorker", "read_score", "stage_seconds", "tuned_meta"]


def main(argv: list[str]) -> None:
    """One ``torchrun`` rank of a tune stage (:mod:`gesturebench.stages.ddp`)."""
    path, cache_root, device = argv
    stage = read_stage(path)
    assert isinstance(stage.spec, TuneSpec)
    StageWorker(cache_root, device)._tune(stage, stage.spec, Cache(cache_root))


if __name__ == "__main__":
    main(sys.argv[1:])
