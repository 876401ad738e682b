"""The plugin interfaces (Encoder, Head, Dataset, Protocol, Executor) and the records they exchange.

Everything here is plain Python and numpy: importing this module must never import torch, so
that listing plugins stays cheap. Frames are always 0-based and segment ends are exclusive.
"""

from __future__ import annotations

import abc
import hashlib
import json
import re
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    import torch

#: Per-frame label value for frames that no transcription line covers (lead-in, tail, gaps).
UNLABELED: int = -1

LabelText = Literal["description", "index"]


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Video:
    """One video of a dataset, as the loader found it on disk."""

    id: str  #: unique within the dataset, e.g. ``Suturing_B001``
    task: str  #: e.g. ``Suturing``
    user: str  #: e.g. ``B``
    trial: str  #: e.g. ``001``
    path: Path  #: the video file that frames are decoded from
    fps: float
    n_frames: int  #: frames that really decode (the label arrays have exactly this length)


@dataclass(frozen=True)
class Gesture:
    """One label of a vocabulary: ``G3`` with its description and its index-only text."""

    id: str  #: e.g. ``G3``
    description: str  #: e.g. ``pushing needle through tissue``
    index_text: str  #: e.g. ``Gesture 3`` (the paper's "ind" ablation)

    def text(self, mode: LabelText) -> str:
        return self.description if mode == "description" else self.index_text


@dataclass(frozen=True)
class Vocabulary:
    """The label space of a task. Label value ``i`` in a label array means ``gestures[i]``.

    ``lead_in`` and ``tail`` are the texts used for unlabeled frames before the first and after
    the last gesture (JIGSAWS); they are ``None`` where a dataset has none.
    """

    gestures: tuple[Gesture, ...]
    lead_in: str | None = None
    tail: str | None = None

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(g.id for g in self.gestures)

    def __len__(self) -> int:
        return len(self.gestures)

    def index(self, gesture_id: str) -> int:
        """Label value of ``gesture_id``; ``KeyError`` naming the known ids otherwise."""
        for i, g in enumerate(self.gestures):
            if g.id == gesture_id:
                return i
        raise KeyError(f"unknown gesture {gesture_id!r}; known: {', '.join(self.ids)}")

    def subset(self, gesture_ids: Sequence[str]) -> Vocabulary:
        keep = set(gesture_ids)
        return Vocabulary(tuple(g for g in self.gestures if g.id in keep), self.lead_in, self.tail)


@dataclass(frozen=True)
class Segment:
    """A run of one label: frames ``[start, end)``."""

    start: int
    end: int
    label: str  #: gesture id, e.g. ``G3``

    def __len__(self) -> int:
        return self.end - self.start


@dataclass(frozen=True)
class Fold:
    """One cross-validation fold: which videos train and which test.

    ``split_hash`` is a stable sha256 of the task and the sorted video ids of both sides, so a
    result can prove which split it saw.
    """

    name: str  #: e.g. ``B`` for leave-one-user-out with user B tested
    task: str
    train: tuple[str, ...]
    test: tuple[str, ...]
    scheme: str = "louo"

    @property
    def split_hash(self) -> str:
        return split_hash(self.task, self.train, self.test)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "task": self.task, "scheme": self.scheme,
                "train": list(self.train), "test": list(self.test),
                "split_hash": self.split_hash}


def split_hash(task: str, train: Sequence[str], test: Sequence[str]) -> str:
    """sha256 of a split, independent of the order the ids were listed in."""
    payload = json.dumps({"task": task, "train": sorted(train), "test": sorted(test)},
                         sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode()).hexdigest()


def labels_to_segments(labels: np.ndarray, vocabulary: Vocabulary) -> list[Segment]:
    """Run-length encode a label array; unlabeled runs are left out."""
    labels = np.asarray(labels)
    if labels.size == 0:
        return []
    change = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [labels.size]])
    return [Segment(int(s), int(e), vocabulary.gestures[int(labels[s])].id)
            for s, e in zip(starts, ends, strict=True) if labels[s] != UNLABELED]


# --------------------------------------------------------------------------------------------
# Dataset
# --------------------------------------------------------------------------------------------


class Dataset(abc.ABC):
    """A labelled video collection on disk, with its vocabularies and folds.

    A dataset plugin must never load a whole video into memory: frames are decoded on demand
    through :mod:`gesturebench.data.video`. A malformed file raises
    :class:`~gesturebench.errors.DataError` naming the file and line.
    """

    #: dataset name as registered (``jigsaws``, ``rarp45``, ...)
    name: str = ""
    #: frame strides that tuning clips are sampled at (the paper's code: 4, 8, 16 at 30 fps)
    default_strides: tuple[int, ...] = (4, 8, 16)
    #: where subclasses collect :attr:`warnings` (a list they append to)
    _warnings: Sequence[str] = ()
    #: the folder the data was read from (``None`` for a catalogue); a generator's marker
    #: file there marks results synthetic whatever loader read them
    root: Path | None = None
    #: True for generated data; results carry it so reports can mark synthetic numbers.
    synthetic: bool = False
    #: What the head does with :data:`UNLABELED` frames: ``drop`` them (the paper) or treat
    #: them as one extra ``class`` appended after the vocabulary.
    unlabeled: str = "drop"

    @property
    @abc.abstractmethod
    def tasks(self) -> tuple[str, ...]:
        """The tasks this instance serves (after any ``tasks:`` filter), in a stable order."""

    @abc.abstractmethod
    def videos(self) -> list[Video]:
        """All usable videos, sorted by id. Videos that cannot be used are skipped and
        reported through :attr:`warnings`, never silently."""

    @abc.abstractmethod
    def labels(self, video: Video) -> np.ndarray:
        """Per-frame int64 label values of length ``video.n_frames``: an index into
        ``vocabulary(video.task)``, or :data:`UNLABELED`."""

    @abc.abstractmethod
    def vocabulary(self, task: str) -> Vocabulary:
        """The full label space of ``task``, whatever subset an encoder was tuned on."""

    @abc.abstractmethod
    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        """The folds of ``task`` under ``scheme`` (``None``: the dataset's standard scheme).
        A fold with an empty test or train side is never returned."""

    @property
    def warnings(self) -> list[str]:
        """Human-readable notes about skipped videos, clamped frames and the like."""
        return list(self._warnings)

    def derived_dir(self, *parts: str) -> Path:
        """Where this dataset keeps files it derives from its data (decoded label files,
        frame indexes, extracted frames): ``<cache>/derived/<name>/<parts...>`` under the
        cache the command uses (``run --cache``, else ``$GESTUREBENCH_CACHE``, else
        ``~/.cache/gesturebench``), never inside the data's folder. Name what goes there
        by the content it is made from (:func:`gesturebench.cache.content_key` of the source
        files' fingerprints and your code's version), so a changed source is derived anew;
        write with :func:`gesturebench.cache.atomic_write_bytes` (or ``atomic_write_text``)."""
        from gesturebench.cache import default_root

        return default_root() / "derived" / (self.name or type(self).__name__) / Path(*parts)

    def load(self, *, progress: bool = False) -> Any:
        """Read every video's metadata now rather than on first use (``data inspect`` calls
        it, with a progress bar on a real dataset, where frame counting takes a while)."""
        return None

    def video(self, video_id: str) -> Video:
        """The video of ``video_id``, else ``KeyError``. The default searches :meth:`videos`;
        a dataset whose :meth:`pool_videos` adds videos accepts those too."""
        for v in self.videos():
            if v.id == video_id:
                return v
        raise KeyError(f"{self.name}: no video {video_id!r}")

    def segments(self, video: Video) -> list[Segment]:
        """The video's runs of one label, unlabeled runs left out."""
        return labels_to_segments(self.labels(video), self.vocabulary(video.task))

    def full_vocabulary(self) -> Vocabulary:
        """The dataset's whole label space over every task (JIGSAWS: all 15 gestures, the
        paper code's MS-TCN++ classes, G7 included though no transcription uses it); a
        suite's ``scoring: {classes: dataset}`` sizes the head by it. Default: the union of
        the tasks' vocabularies, in natural id order."""
        return union_vocabulary(self, sorted({v.task for v in self.pool_videos()}))

    def config(self) -> dict[str, Any]:
        """What identifies this dataset instance in cache keys (never its root path alone)."""
        return {"name": self.name}

    # ---- optional: tuning pools, label cut-offs, generated data ----------------------------

    def pool_videos(self) -> list[Video]:
        """Every video a tuning stage may pool (a protocol's ``tuning_tasks: all``), sorted by
        id: :meth:`videos` plus those of tasks on disk that this instance does not serve (its
        ``tasks:`` filter). :meth:`video`, :meth:`labels` and :meth:`vocabulary` accept them."""
        return self.videos()

    def keep_labels(self, k: int) -> tuple[str, ...]:
        """The gesture ids that a label-number cut-off ``k`` keeps (label numbers below
        ``k``, in the dataset's own numbering, where the number of unlabeled frames counts):
        how a suite's ``keep_labels: k`` maps onto this dataset's gestures."""
        raise NotImplementedError(f"{self.name or type(self).__name__} does not define "
                                  "keep_labels")

    @classmethod
    def generate(cls, out: Path, options: Mapping[str, Any], *, progress: bool = False,
                 overwrite: bool = False) -> str:
        """Write a generated dataset into ``out`` (a dataset registered with the capability
        ``"generate"``; ``gesturebench data synth`` runs this). ``options`` are the
        generator's; bad ones raise :class:`~gesturebench.errors.GestureBenchError`. Returns a
        one-line summary of what was written."""
        raise NotImplementedError(f"{cls.__name__} cannot generate data")


# --------------------------------------------------------------------------------------------
# Encoder
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EncoderSpec:
    """What an encoder declares about its input and output, so the core can feed it.

    ``frames_per_clip == 1`` means an image encoder: :meth:`Encoder.encode` takes ``(N, 3, H, W)``.
    Otherwise a clip encoder: ``(N, 3, T, H, W)`` with ``T = frames_per_clip`` frames taken
    ``clip_stride`` apart and centred on the frame being described.
    """

    name: str
    feature_dim: int
    input_size: int  #: square side after resizing the shorter side and centre-cropping
    mean: tuple[float, float, float]  #: per channel, applied to pixels scaled to ``[0, 1]``
    std: tuple[float, float, float]  #: per channel, applied after ``mean``
    weights: str  #: ``random``, a tag such as ``openai``, or a file path
    frames_per_clip: int = 1
    clip_stride: int = 1
    tuning: str = "none"  #: the registered tuning mode (``bridge-prompt``, ...); ``none``: untuned
    channels_last: bool = False  #: a CNN that runs faster in channels_last memory format
    #: how a frame becomes the ``input_size`` square: ``resize`` (shorter side resized, centre
    #: crop) or ``native`` (the centre square at the video's own resolution, scaled up only
    #: when the shorter side is under ``input_size + 2``: the I3D code's input)
    frame_crop: str = "resize"

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        if out["frame_crop"] == "resize":  # as every spec was before the field: keys unchanged
            del out["frame_crop"]
        return out


@dataclass(frozen=True)
class Clip:
    """A window of frames sampled for tuning, with the label of each sampled frame."""

    video_id: str
    frames: tuple[int, ...]  #: 0-based frame indices, in order (may skip excluded frames)
    labels: tuple[int, ...]  #: label value per sampled frame (may be :data:`UNLABELED`)
    stride: int


@dataclass
class TuningData:
    """Everything a tuning stage may see: the tuning videos only, never a fold's test users.

    ``clips`` are already restricted to the gesture subset; ``read_clip`` decodes one clip to a
    ``(T, H, W, 3)`` uint8 RGB array at ``size`` (shorter side resized, centre crop), or with
    ``size=None`` to whole frames at the video's own resolution.
    """

    dataset: str
    task: str
    vocabulary: Vocabulary  #: the labels the text may name (the tuning subset)
    full_vocabulary: Vocabulary  #: the task's whole label space (label values index into it)
    clips: list[Clip]
    label_text: LabelText
    video_ids: tuple[str, ...]
    split_hash: str  #: hash of the tuning videos (train) against the fold's held-out videos
    read_clip: Any = field(repr=False, default=None)  #: Callable[[Clip, int | None], np.ndarray]
    seed: int = 0
    meta: dict[str, Any] = field(default_factory=dict)


class Encoder(abc.ABC):
    """A frame (or clip) feature extractor, optionally with a tuning phase.

    The core decodes, resizes, centre-crops and normalises frames with :attr:`spec`, then calls
    :meth:`encode` on batches. Plugins import torch and build models in ``__init__``, never at
    plugin-list time.
    """

    spec: EncoderSpec
    #: frames (or clips) per forward pass this encoder prefers; ``None``: the suite's
    #: ``extract.batch_size`` decides. Speed only, never part of the features' key.
    batch_size: int | None = None

    @abc.abstractmethod
    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        """Map a normalised float batch to ``(N, spec.feature_dim)`` features.

        Must be deterministic in eval mode and independent of how frames are batched.
        """

    @abc.abstractmethod
    def config(self) -> dict[str, Any]:
        """Every option that changes the features, as JSON-able values (it keys the cache)."""

    @property
    def module(self) -> torch.nn.Module:
        """The torch module that :meth:`encode` runs (moved to devices, switched to eval)."""
        raise NotImplementedError

    def encode_video(self, video: Video, *, stride: int = 1) -> np.ndarray:
        """Only for encoders registered with the capability ``no-pixels`` (kinematics, ...):
        the ``(ceil(n_frames / stride), feature_dim)`` features of ``video`` from the
        encoder's own per-video signal, aligned to ``video.n_frames``. Nothing is decoded."""
        raise NotImplementedError(f"{self.spec.name} reads pixels: it has no encode_video")

    def files_read(self, video: Video) -> Sequence[Path]:
        """Only for encoders registered with the capability ``reads-files``: every file
        besides the video's frames that this encoder reads for ``video`` (its kinematics,
        say). The planner keys each stage that reads them by their content
        (:func:`gesturebench.stages.keys.files_fingerprint`), wherever they are."""
        raise NotImplementedError(f"{self.spec.name} reads no file besides the frames")

    def weights_sha256(self) -> str:
        """What the features' key knows of the weights. Where ``spec.weights`` names a file,
        the sha256 of its *content* (memoised on path, size and mtime, so a replaced file
        re-keys its features and a 600 MB file is hashed once); otherwise (``random``, a
        tag) the sha256 of the string. Override it where the string does not determine the
        weights, e.g. a tag resolved to a file: hash that file
        (:func:`gesturebench.weights.weights_file_sha256`)."""
        from gesturebench.weights import weights_file_sha256, weights_kind

        weights = self.spec.weights
        if weights_kind(weights) == "path" and Path(weights).expanduser().is_file():
            return weights_file_sha256(Path(weights).expanduser())
        return hashlib.sha256(weights.encode()).hexdigest()

    # ---- tuning (only for ``spec.tuning != "none"``) -------------------------------------

    def tune(self, data: TuningData, workdir: Path, *, device: str = "cpu",
             progress: Any = None) -> dict[str, Any]:
        """Train on ``data`` (the fold's tuning videos only), checkpointing into the folder
        ``workdir`` each epoch so that a killed run resumes there
        (:func:`gesturebench.checkpoints.save_torch_checkpoint` / ``load_torch_checkpoint``:
        atomic, checksummed, and a damaged checkpoint is never resumed from). ``device`` is a torch
        device string (``"cpu"``, ``"cuda:1"``); ``progress`` a ``rich.progress.Progress``
        under an in-process executor, else ``None``. Returns training statistics (losses,
        steps, the ``precision`` used). Afterwards the encoder encodes with the tuned
        weights."""
        raise NotImplementedError(f"{self.spec.name} has no tuning phase")

    def save_tuned(self, path: Path) -> None:
        """Write the tuned weights that :meth:`encode` uses to the file ``path`` (the tune
        stage's cache entry)."""
        raise NotImplementedError

    def load_tuned(self, path: Path) -> None:
        """Load weights written by :meth:`save_tuned`."""
        raise NotImplementedError

    # ---- label texts (only for encoders registered with the capability ``"text"``) -----

    def embed_texts(self, gestures: Sequence[Gesture], *,
                    label_text: LabelText = "description") -> np.ndarray:
        """Joint-space embeddings of label texts: ``(len(gestures), D)`` float32 rows of unit
        length, comparable by cosine with the frame features that :meth:`encode` gives (so
        ``D == spec.feature_dim``; CLIP-like encoders need ``feature: proj``). Each row is the
        normalised mean over the encoder's own prompt templates (those its tuning used) of
        ``gesture.text(label_text)``, so that a head can match frames to gestures, also to
        gestures no trained part saw labelled. After :meth:`load_tuned`, the tuned text tower.
        Register the encoder with ``capabilities=("text",)``; the core asks the registry, not
        the object, whether it can."""
        raise NotImplementedError(f"{self.spec.name} cannot embed label texts")


# --------------------------------------------------------------------------------------------
# Head
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LabelTexts:
    """The label texts of a head's classes, embedded by the encoder (:meth:`Encoder.
    embed_texts`): what a head registered with the capability ``"label-texts"`` reads.

    Row ``c`` of ``embeddings`` is class ``c`` (the task's vocabulary, then the unlabeled
    class under ``unlabeled: class``). ``seen[c]`` says whether the head may see labels of
    class ``c``; texts of unseen classes are given (they are names, not labels).
    """

    embeddings: np.ndarray  #: ``(num_classes, D)`` float32, unit rows
    ids: tuple[str, ...]  #: class ids (gesture ids; ``unlabeled`` for the extra class)
    seen: tuple[bool, ...]
    label_text: LabelText = "description"
    #: the texts themselves, one per class (empty where the caller did not give them)
    texts: tuple[str, ...] = ()


class Head(abc.ABC):
    """A temporal model trained on frozen per-frame features of one fold.

    Built-in heads are also ``torch.nn.Module`` subclasses. Training uses a fixed number of
    epochs: a head must never select a model on the test videos.

    Its options are checked by the options model it is registered with, before any work and
    without importing the head: a combination of options that no single field can refuse is
    a ``model_validator`` of that model, so ``validate`` reports it at the head's file:line.
    """

    #: the resolved hyper-parameters that :meth:`config` reports (subclasses set it)
    _config: Mapping[str, Any] = {}

    @abc.abstractmethod
    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        """Train on one ``(T_i, D)`` float32 array of features and one ``(T_i,)`` int64 array
        of labels in ``0..num_classes-1`` per training video (its labelled frames at the
        suite's stride), for a fixed number of epochs. Deterministic on the CPU for a given
        seed. ``device`` is a torch device string, ``progress`` a ``rich.progress.Progress``
        or ``None``. Returns training statistics, a dict."""

    @abc.abstractmethod
    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        """One ``(T_i,)`` int64 prediction per input, exactly as long as its features."""

    @abc.abstractmethod
    def save(self, path: Path) -> None:
        """Write the trained state to the file ``path`` (the fit stage's cache entry)."""

    @abc.abstractmethod
    def load(self, path: Path) -> None:
        """Restore a state written by :meth:`save`, exactly, into a freshly built head."""

    def config(self) -> dict[str, Any]:
        """Every hyper-parameter, defaults included, as JSON: it keys the fit stage."""
        return dict(self._config)

    def use_label_texts(self, texts: LabelTexts) -> None:
        """Receive the classes' label-text embeddings; only heads registered with the
        capability ``"label-texts"`` are called, before :meth:`fit` and before :meth:`load`.
        Its :meth:`fit` gets what every head gets: the frames whose label it may see, and
        nothing of the others (unlabeled frames, gestures outside
        :attr:`FoldPlan.head_gestures`), not even where they were, so nothing it learns can
        depend on an unseen gesture's frames."""
        raise NotImplementedError(f"{type(self).__name__} does not read label texts")

    def use_video_users(self, users: Sequence[str]) -> None:
        """Receive the user of each training video, in :meth:`fit`'s order (to hold a user
        out of a calibration, say); only heads registered with the capability
        ``"video-users"`` are called, before :meth:`fit`."""
        raise NotImplementedError(f"{type(self).__name__} does not read video users")


# --------------------------------------------------------------------------------------------
# Protocol
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TuningPlan:
    """What the encoder is tuned on for one fold (a protocol makes it; the core turns it into
    a :class:`TuningData` of clips from these videos only)."""

    task: str  #: the task tuned for (a cross-task protocol: the source task)
    video_ids: tuple[str, ...]  #: the tuning videos (any task); never one of ``held_out``
    gestures: tuple[str, ...] | None  #: the gesture subset tuned on; ``None``: every gesture
    label_text: LabelText = "description"  #: the texts a text-tuned encoder reads
    held_out: tuple[str, ...] = ()  #: the fold's test videos; recorded to prove no leakage

    @property
    def split_hash(self) -> str:
        return split_hash(self.task, self.video_ids, self.held_out)


@dataclass(frozen=True)
class FoldPlan:
    """One fold of one protocol: tuning data (``None`` = untuned) and head train/test videos."""

    name: str  #: e.g. ``Suturing/B``: ``<task>/<fold name>``, unique within one plan
    task: str  #: the task the head is trained and tested on
    fold: Fold  #: the head's train and test videos (``fold.name`` is what ``folds:`` selects)
    tuning: TuningPlan | None  #: ``None`` when the encoder does not tune (``tunes=False``)
    unseen: tuple[str, ...] = ()  #: gestures of the task absent from tuning (zero-shot)
    #: the cell's axis values as JSON, as the protocol resolved them (they name the cell)
    axes: Mapping[str, Any] = field(default_factory=dict)
    #: the gestures whose labels the head may see (``None``: all). The fit stage treats the
    #: labels of the others as unlabeled, so no trained head learns them (open vocabulary);
    #: the test fold is still scored on every gesture.
    head_gestures: tuple[str, ...] | None = None


class ProtocolOptions(Mapping[str, Any]):
    """What :meth:`Protocol.plan` gets as ``options``: the axis values one grid cell sets
    (iterating gives only those: they name the cell), read through the protocol's options
    model. ``options["x"]`` and ``options.get("x")`` fall back to the model's default for an
    axis the suite left out; :attr:`model` is the validated model itself, every default
    filled in (``None`` for a protocol that declares no options model)."""

    def __init__(self, given: Mapping[str, Any], model: Any = None) -> None:
        self._given = dict(given)
        self.model = model
        self._defaults: dict[str, Any] = dict(model) if model is not None else {}

    def __getitem__(self, key: str) -> Any:
        if key in self._given:
            return self._given[key]
        return self._defaults[key]

    def get(self, key: str, default: Any = None) -> Any:
        """The axis value the cell sets, else the model's default, else ``default``."""
        return self[key] if key in self._given or key in self._defaults else default

    def __contains__(self, key: object) -> bool:
        return key in self._given

    def __iter__(self) -> Iterator[str]:
        return iter(self._given)

    def __len__(self) -> int:
        return len(self._given)

    def __repr__(self) -> str:
        return f"ProtocolOptions({self._given!r}, model={self.model!r})"


class Protocol(abc.ABC):
    """Says, per fold, what the encoder is tuned on and what the head is trained and tested on."""

    #: the registered name, reported by :meth:`config`
    name: str = ""
    #: axis names, for information: what a suite may put in ``grid:`` and ``options:`` is
    #: the fields of the registered options model
    axes: tuple[str, ...] = ()

    @abc.abstractmethod
    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        """Expand into fold plans. ``tunes`` is whether the encoder has a tuning phase;
        ``options`` (a :class:`ProtocolOptions`) holds the axis values of one grid cell, and
        ``options.model`` the validated options model with its defaults. ``folds`` are the
        fold names a suite selected (``None``: all), out of :meth:`fold_names`. Test videos
        of a fold must never appear in its tuning plan. Each plan's ``axes`` are the cell's
        axis values as JSON, as the protocol resolved them (they name the cell and its
        result)."""

    def fold_names(self, dataset: Dataset, task: str) -> list[str]:
        """The fold names a suite's ``folds:`` may select for ``task`` (``validate`` and the
        planner check them). The default: the dataset's folds; a protocol that makes folds
        of its own returns their names."""
        return [f.name for f in dataset.folds(task)]

    def axis_text(self, axis: str, value: Any) -> str:
        """How an axis value is written in a cell's name (``label_text=index``); a protocol
        with a grammar of its own writes it back compactly (a gesture list as ``G1-G5``)."""
        if value is None:
            return "none"
        if isinstance(value, (list, tuple)):
            return "+".join(str(v) for v in value)
        return str(value)

    def config(self) -> dict[str, Any]:
        """What identifies the protocol in results."""
        return {"name": self.name or type(self).__name__}


def natural_key(text: str) -> tuple:
    """Sort ``G2`` before ``G10`` and ``fold 2`` before ``fold 10``."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(text)))


def union_vocabulary(dataset: Dataset, tasks: Sequence[str]) -> Vocabulary:
    """The gestures of several tasks, in natural id order (for pools that mix tasks)."""
    by_id = {}
    for task in tasks:
        for g in dataset.vocabulary(task).gestures:
            by_id.setdefault(g.id, g)
    first = dataset.vocabulary(tasks[0])
    ordered = sorted(by_id.values(), key=lambda g: natural_key(g.id))
    return Vocabulary(tuple(ordered), first.lead_in, first.tail)


# --------------------------------------------------------------------------------------------
# Executor
# --------------------------------------------------------------------------------------------


class StageRef(typing.Protocol):
    """What an executor reads of a stage (:class:`gesturebench.stages.specs.Stage`): its key,
    the keys it runs after, its kind, a label for people, and whether it wants a GPU."""

    @property
    def id(self) -> str: ...

    @property
    def deps(self) -> tuple[str, ...]: ...

    @property
    def kind(self) -> str: ...

    @property
    def label(self) -> str: ...

    @property
    def gpu(self) -> bool: ...


@typing.runtime_checkable
class Work(typing.Protocol):
    """What an executor runs each stage with (the runner gives a
    :class:`gesturebench.stages.guard.StageGuard`; picklable for out-of-process executors).

    ``work(stage)`` computes the stage's cache entry, unless it is already there, under the
    stage key's lock; it raises when the stage fails (its traceback already logged).
    ``work.is_done(stage)`` says whether the entry is already cached: an executor that starts
    a job per stage need not start one for it (it still reports it done through ``on_done``).
    """

    def __call__(self, stage: StageRef) -> Any: ...

    def is_done(self, stage: StageRef) -> bool: ...


class Executor(abc.ABC):
    """Runs a plan's stages in dependency order, here or elsewhere (a cluster).

    An executor registered with the capability ``"in-process"`` calls ``work`` in the calling
    process, so the runner can show per-stage progress; others get a picklable ``work``.
    """

    @abc.abstractmethod
    def run(self, stages: Sequence[StageRef], work: Work,
            on_done: Callable[[StageRef, str | None], None] | None = None
            ) -> dict[str, str]:
        """Call ``work(stage)`` (:class:`Work`) for every stage after the stages in its
        ``deps``; a failed stage fails only its dependents. Call ``on_done(stage,
        error_or_None)`` as each ends. Return the failed or skipped stages' ids mapped to
        one-line errors."""

    def config(self) -> dict[str, Any]:
        """The executor's options as JSON, for information: no key or record reads it."""
        return {}

    def planned_device(self, requested: str) -> str | None:
        """The device that ``requested`` (``auto``, ``cpu``, ``cuda``) will be on the hosts
        where this executor runs the GPU stages, for the plan's keys and precision. ``None``
        (the default): those hosts are this one, so the device is resolved here."""
        return None


def iter_batches(items: Sequence[Any], size: int) -> Iterator[Sequence[Any]]:
    """Consecutive slices of ``items`` of at most ``size`` elements."""
    for i in range(0, len(items), size):
        yield items[i:i + size]
