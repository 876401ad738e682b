"""The planner → worker contract: one frozen record per stage kind, and the plan they make.

A spec holds what its stage needs to run and what its key is computed from, nothing else:
:meth:`key_inputs` is exactly what :mod:`gesturebench.stages.keys` hashes (keys are computed there
only), so a stage's id is ``stage_key(kind, spec.key_inputs())`` (:meth:`Stage.of`). The
worker (:class:`gesturebench.stages.work.StageWorker`) dispatches on the spec's type. A stage
round-trips through JSON (``Stage.model_dump_json`` / ``Stage.model_validate_json``), which is
how it reaches a ``torchrun`` process; Slurm jobs get it pickled.

- :class:`TuneSpec`: tune an encoder on a tuning set (kind ``tune``);
- :class:`ExtractSpec`: one (tuned) encoder's features of some videos, and the label texts a
  text-matching head reads (kind ``extract``);
- :class:`CombineSpec`: a combined encoder's features, its parts' joined per frame (kind
  ``extract``, :mod:`gesturebench.stages.combine`);
- :class:`FitSpec`: fit a head on a fold's training features (kind ``fit``);
- :class:`ScoreSpec`: score the fitted head on the fold's test videos (kind ``score``).

:class:`PlanCell` is one result and :class:`CellStages` the stages it is made from; :class:`Plan`
holds both, built by :class:`gesturebench.stages.plan.Planner`.
"""

from __future__ import annotations

import fnmatch
import re
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field

from gesturebench.cache import Cache, content_key
from gesturebench.interfaces import FoldPlan, TuningPlan
from gesturebench.stages.keys import (
    combine_inputs,
    extract_inputs,
    fit_inputs,
    score_inputs,
    stage_key,
    tune_inputs,
)
from gesturebench.suite.model import dataset_plugin_options

if TYPE_CHECKING:
    from gesturebench.suite.model import Suite

StageKind = Literal["tune", "extract", "fit", "score"]
STAGE_KINDS: tuple[StageKind, ...] = ("tune", "extract", "fit", "score")
#: the cache kind each stage kind writes its entry to
CACHE_KIND = {"tune": "tuned", "extract": "extracted", "fit": "heads", "score": "scores"}


class _Record(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", protected_namespaces=())


# ---- references to what a suite names --------------------------------------------------------


class DatasetRef(_Record):
    """A dataset as the suite gives it: its plugin name, root, tasks and plugin options."""

    name: str
    root: str | None = None
    tasks: tuple[str, ...] | None = None
    options: dict[str, Any] = Field(default_factory=dict)

    @classmethod
    def of(cls, cfg: Any) -> DatasetRef:
        """From a suite's ``dataset`` entry (:class:`gesturebench.suite.model.DatasetConfig`)."""
        return cls(name=cfg.name, root=cfg.root,
                   tasks=None if cfg.tasks is None else tuple(cfg.tasks), options=cfg.options)

    def plugin_options(self) -> dict[str, Any]:
        """The keyword arguments of the dataset's factory (or catalogue) besides ``root``:
        the one place they are assembled."""
        return dataset_plugin_options(self.options, self.tasks)

    def entry(self) -> dict[str, Any]:
        """The entry as the suite wrote it (what results record)."""
        return {"name": self.name, "root": self.root,
                "tasks": None if self.tasks is None else list(self.tasks), **self.options}

    @property
    def key(self) -> str:
        """Content key of the entry: one opened dataset per key."""
        return content_key(self.entry())


class EncoderRef(_Record):
    """An encoder entry of the suite: plugin name and options (a combined entry: its parts)."""

    name: str
    options: dict[str, Any] = Field(default_factory=dict)
    label: str | None = None
    torchrun: int | None = None  #: tune under ``torchrun --nproc_per_node N``
    parts: tuple[EncoderRef, ...] = ()  #: a combined entry's encoders
    how: str = "concat"

    @classmethod
    def of(cls, entry: Any) -> EncoderRef:
        """From a suite's encoder entry (:class:`gesturebench.suite.model.EncoderConfig`)."""
        parts = tuple(cls(name=p) if isinstance(p, str) else cls.of(p)
                      for p in entry.combine or ())
        return cls(name=str(entry.name), options=entry.options, label=entry.label,
                   torchrun=entry.torchrun, parts=parts, how=entry.how)

    def entry(self) -> dict[str, Any]:
        """The entry as the suite wrote it (what results record)."""
        return {"name": self.name, "label": self.label, "torchrun": self.torchrun,
                "combine": [p.entry() for p in self.parts] or None, "how": self.how,
                **self.options}


class HeadRef(_Record):
    """A head entry of the suite: plugin name and options."""

    name: str
    options: dict[str, Any] = Field(default_factory=dict)

    @classmethod
    def of(cls, cfg: Any) -> HeadRef:
        return cls(name=str(cfg.name), options=cfg.options)

    def entry(self) -> dict[str, Any]:
        return {"name": self.name, **self.options}


class ExtractSettings(_Record):
    """How features are extracted: ``precision`` as planned for the device (never ``auto``);
    ``workers`` is speed only, never in a key."""

    stride: int = 1
    batch_size: int = 32
    precision: str = "fp32"
    workers: int | None = None


class Scoring(_Record):
    """How a head is sized and its predictions scored (:class:`gesturebench.suite.model.
    ScoringConfig`); only the settings that differ from these defaults enter keys."""

    classes: Literal["task", "dataset"] = "task"
    segment_end: Literal["exclusive", "last-frame"] = "exclusive"
    empty: Literal[100, 0] = 100

    def changed(self) -> dict[str, Any]:
        return self.model_dump(exclude_defaults=True)


class TextsRef(_Record):
    """Label-text embeddings in the cache (made by an extract stage) and their mode."""

    key: str
    label_text: str


class TextsToEmbed(TextsRef):
    """What an extract stage embeds: ``[id, description, index text]`` of every class."""

    gestures: tuple[tuple[str, str, str], ...]


# ---- one spec per stage kind ---------------------------------------------------------------------


class TuneSpec(_Record):
    """Tune an encoder on one tuning set (keyed by the untuned encoder, its mode, the seed and
    the tuning set alone: cells that tune on the same data share the stage)."""

    kind: ClassVar[StageKind] = "tune"
    gpu: ClassVar[bool] = True
    type: Literal["tune"] = "tune"
    encoder: EncoderRef
    dataset: DatasetRef
    plan: TuningPlan  #: what the tuning reads (its task: the tuning videos' own)
    seed: int
    mode: str  #: the encoder's tuning mode
    encoder_key: str  #: the untuned encoder's key
    tuning_set: dict[str, Any]  #: :func:`gesturebench.stages.keys.tuning_set_inputs`
    #: fingerprints of the other files the encoder reads per video (``None``: none)
    files: dict[str, str | None] | None = None
    #: keys the stage had before, whose cached entries may be re-keyed to it
    rekey_from: tuple[str, ...] = ()

    def key_inputs(self) -> dict[str, Any]:
        inputs = tune_inputs(self.encoder_key, self.mode, self.seed, self.tuning_set)
        if self.files is not None:
            inputs["files"] = self.files
        return inputs

    def explain_inputs(self) -> dict[str, Any]:
        return self.key_inputs()


class _FeatureSpec(_Record):
    """What extract and combine stages share: one encoder's features of some videos."""

    kind: ClassVar[StageKind] = "extract"
    encoder: EncoderRef
    encoder_key: str  #: the (tuned) encoder's key
    encoder_identity: dict[str, Any]  #: what the encoder key is made of (for ``explain``)
    dataset: DatasetRef
    videos: tuple[str, ...]
    features: dict[str, str]  #: video id → features key
    extract: ExtractSettings

    def explain_inputs(self) -> dict[str, Any]:
        return {**self.key_inputs(), "encoder": self.encoder_identity}

    def key_inputs(self) -> dict[str, Any]:
        raise NotImplementedError


class ExtractSpec(_FeatureSpec):
    """Extract an encoder's features (after its tune stage ``tune``, if any) and embed the
    label texts of a text-matching head (``texts``)."""

    gpu: ClassVar[bool] = True
    type: Literal["extract"] = "extract"
    tune: str | None = None
    texts: TextsToEmbed | None = None

    def key_inputs(self) -> dict[str, Any]:
        return extract_inputs(self.features, None if self.texts is None else self.texts.key)


class CombineSpec(_FeatureSpec):
    """Join the features of a combined entry's parts per frame (``how``)."""

    gpu: ClassVar[bool] = False
    type: Literal["combine"] = "combine"
    how: str
    part_stages: tuple[str, ...]  #: the parts' extract stages
    part_features: tuple[dict[str, str], ...]  #: per part: video id → features key

    def key_inputs(self) -> dict[str, Any]:
        return combine_inputs(self.features, self.how, list(self.part_stages))


class _HeadSpec(_Record):
    """What fit and score stages share: a head on one task's features."""

    head: HeadRef
    dataset: DatasetRef
    task: str
    features: dict[str, str]  #: video id → features key (the fold's train or test videos)
    labels: dict[str, str]  #: video id → labels fingerprint
    stride: int
    head_gestures: tuple[str, ...] | None = None  #: the labels the head may see
    reads_texts: bool = False  #: the head matches frames to label texts (``texts``)
    texts: TextsRef | None = None
    scoring: Scoring = Scoring()

    def labelled(self) -> dict[str, list[str]]:
        return {v: [self.features[v], self.labels[v]] for v in self.features}

    def explain_inputs(self) -> dict[str, Any]:
        return self.key_inputs()

    def key_inputs(self) -> dict[str, Any]:
        raise NotImplementedError


class FitSpec(_HeadSpec):
    """Fit a head on a fold's training videos."""

    kind: ClassVar[StageKind] = "fit"
    gpu: ClassVar[bool] = True
    type: Literal["fit"] = "fit"
    head_identity: dict[str, Any]  #: :func:`gesturebench.stages.keys.head_identity`
    dataset_identity: dict[str, Any]  #: ``Dataset.config()``
    unlabeled: str  #: the dataset's unlabeled policy
    seed: int
    video_users: bool = False  #: the head reads which user each training video is of

    @property
    def train(self) -> tuple[str, ...]:
        return tuple(self.features)

    def key_inputs(self) -> dict[str, Any]:
        return fit_inputs(head=self.head_identity, dataset=self.dataset_identity,
                          task=self.task, train=self.labelled(), unlabeled=self.unlabeled,
                          stride=self.stride, seed=self.seed,
                          head_gestures=None if self.head_gestures is None
                          else list(self.head_gestures),
                          texts=None if self.texts is None else self.texts.key,
                          classes=self.scoring.changed().get("classes"))


class ScoreSpec(_HeadSpec):
    """Score a fitted head (``fit``) on a fold's test videos."""

    kind: ClassVar[StageKind] = "score"
    gpu: ClassVar[bool] = False
    type: Literal["score"] = "score"
    fit: str
    #: the tune stages upstream: what they were tuned on is checked against the test videos
    tunes: tuple[str, ...] = ()

    @property
    def test(self) -> tuple[str, ...]:
        return tuple(self.features)

    def key_inputs(self) -> dict[str, Any]:
        return score_inputs(self.fit, self.labelled(), self.scoring.changed())


Spec = Annotated[TuneSpec | ExtractSpec | CombineSpec | FitSpec | ScoreSpec,
                 Field(discriminator="type")]


class Stage(_Record):
    """One node of the plan: its spec, keyed by content (``id``), after ``deps``."""

    id: str
    deps: tuple[str, ...]
    label: str
    spec: Spec
    #: set when the stage cannot run at all (its plugin cannot be built): fails its cells
    error: str | None = None

    @classmethod
    def of(cls, spec: Any, deps: tuple[str, ...], label: str,
           error: str | None = None) -> Stage:
        """The stage of ``spec``, its id the key of the spec's key inputs."""
        return cls(id=stage_key(spec.kind, spec.key_inputs()), deps=tuple(deps), label=label,
                   spec=spec, error=error)

    @property
    def kind(self) -> StageKind:
        return self.spec.kind

    @property
    def gpu(self) -> bool:
        return self.spec.gpu

    @property
    def inputs(self) -> dict[str, Any]:
        """What the key was computed from, with what ``cache explain`` shows beside it."""
        return self.spec.explain_inputs()


# ---- cells and the plan --------------------------------------------------------------------------


@dataclass(frozen=True)
class FeatureStages:
    """The stages that make a cell's features: its tune stage (if any), the (tuned) encoder's
    key, each video's features key and the extract (or combine) stage."""

    tune: str | None
    encoder_key: str
    features: dict[str, str]
    extract: str


@dataclass(frozen=True)
class CellStages:
    """The stages a cell's result is made from, and the encoder's key inputs."""

    tune: str | None
    encoder: str  #: the (tuned) encoder's key
    extract: str
    features: dict[str, str]
    fit: str
    score: str
    tuning_mode: str
    encoder_identity: dict[str, Any]

    def ids(self) -> dict[str, str | None]:
        """Stage kind → stage id (what results and ``--dry-run`` list)."""
        return {"tune": self.tune, "extract": self.extract, "fit": self.fit,
                "score": self.score}


@dataclass
class PlanCell:
    """One result: an experiment's condition on one task, fold and seed."""

    name: str
    doc: dict[str, Any]  #: the result's ``cell`` section
    score: str  #: id of the score stage that produces it
    upstream: CellStages
    fold_plan: FoldPlan


@dataclass
class Plan:
    suite: Suite
    stages: dict[str, Stage] = field(default_factory=dict)  # topological insertion order
    cells: list[PlanCell] = field(default_factory=list)
    data_available: bool = True
    notes: list[str] = field(default_factory=list)
    device: str = "cpu"

    def add(self, stage: Stage) -> str:
        self.stages.setdefault(stage.id, stage)
        return stage.id

    def counts(self) -> Counter[str]:
        return Counter(s.kind for s in self.stages.values())

    def cached(self, cache: Cache) -> Counter[str]:
        return Counter(s.kind for s in self.stages.values()
                       if cache.exists(CACHE_KIND[s.kind], s.id))

    def runnable(self) -> tuple[list[Stage], dict[str, str]]:
        """The stages an executor gets, and the ones failed before any work (their plugin
        cannot be built) together with everything downstream of them."""
        failed: dict[str, str] = {}
        keep = []
        for stage in self.stages.values():  # topological order
            if stage.error:
                failed[stage.id] = stage.error
            elif any(d in failed for d in stage.deps):
                failed[stage.id] = next(failed[d] for d in stage.deps if d in failed)
            else:
                keep.append(stage)
        return keep, failed

    def datasets(self) -> dict[str, DatasetRef]:
        """Every dataset the plan's stages read, each once (by its content key)."""
        return {s.spec.dataset.key: s.spec.dataset for s in self.stages.values()}

    def select(self, pattern: str | None) -> Plan:
        """The sub-plan of cells whose name matches ``pattern`` and their upstream stages.
        ``fold=B``, as the results folders spell a fold, matches the cell name's ``B``."""
        if not pattern:
            return self
        pattern = re.sub(r"(^|/)fold=", r"\1", pattern)
        cells = [c for c in self.cells if fnmatch.fnmatch(c.name, f"*{pattern}*")]
        needed: set[str] = set()
        todo = [c.score for c in cells]
        while todo:
            sid = todo.pop()
            if sid not in needed:
                needed.add(sid)
                todo.extend(self.stages[sid].deps)
        return Plan(self.suite, {k: v for k, v in self.stages.items() if k in needed}, cells,
                    self.data_available, self.notes, self.device)


__all__ = ["CACHE_KIND", "STAGE_KINDS", "PlanCell", "CellStages", "CombineSpec", "DatasetRef",
           "EncoderRef", "ExtractSettings", "ExtractSpec", "FeatureStages", "FitSpec",
           "HeadRef", "Plan", "ScoreSpec", "Scoring", "Stage", "StageKind", "TextsRef",
           "TextsToEmbed", "TuneSpec"]
