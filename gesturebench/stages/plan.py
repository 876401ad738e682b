"""Suite → plan: the DAG of stages (tune → extract → fit → score) and the cells they serve.

:class:`Planner` walks the suite, one method per step (experiment, cell, features, tune),
and gives each stage a typed spec (:mod:`gesturebench.stages.specs`). Each stage's id is the
content key of everything that determines its output, so identical stages of different cells
collapse into one (one untuned CLIP extraction serves every protocol that uses untuned CLIP),
and a stage whose id is in the cache is already done. Without the data
(``--dry-run`` on a machine that has none) the plan is built from the dataset's catalogue and
ids are derived from names only; such a plan can be counted but not executed.

A head registered with the capability ``label-texts`` (it matches frames to label texts) makes
its cell's extract stage also embed the task's label texts with the (tuned) encoder, which must
declare the capability ``text``; the embeddings are one more cache entry, keyed through
:mod:`gesturebench.stages.keys`, and its fit and score stages read them. A fold plan's
``head_gestures`` restricts which labels the fit stage gives the head, and is part of its key.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from gesturebench import __version__
from gesturebench.cache import Cache, content_key
from gesturebench.capabilities import GENERATE, LABEL_TEXTS, READS_FILES, TEXT, VIDEO_USERS
from gesturebench.device import planned_precision
from gesturebench.errors import DataError, GestureBenchError
from gesturebench.interfaces import (
    UNLABELED,
    Dataset,
    FoldPlan,
    Protocol,
    ProtocolOptions,
    TuningPlan,
    Video,
)
from gesturebench.plugins import registry
from gesturebench.stages.specs import (
    STAGE_KINDS,
    CellStages,
    CombineSpec,
    DatasetRef,
    EncoderRef,
    ExtractSettings,
    ExtractSpec,
    FeatureStages,
    FitSpec,
    HeadRef,
    Plan,
    PlanCell,
    ScoreSpec,
    Scoring,
    Stage,
    TextsRef,
    TextsToEmbed,
    TuneSpec,
)
from gesturebench.suite.model import (
    DatasetConfig,
    EncoderConfig,
    ExtractConfig,
    HeadConfig,
    Suite,
    combine_parts,
    condition_options,
    encoder_entries,
    grid_points,
    open_catalogue,
)
from gesturebench.suite.reading import Path_, SuiteError

# --------------------------------------------------------------------------------------------


@dataclass
class EncoderInfo:
    """What the planner knows of one encoder entry: its key inputs, tuning phase and, when
    it cannot be built (a broken plugin, missing weights), the one-line reason."""

    identity: dict[str, Any]
    key: str
    mode: str
    label: str | None
    error: str | None = None
    #: the built encoder, kept only when it declares the capability ``reads-files``: it says
    #: which files it reads per video (:meth:`Encoder.files_read`), and those key its stages
    reader: Any = field(default=None, repr=False, compare=False)


#: An encoder that reads files besides the video's frames (kinematics, ...), and says which.
ENCODER_FILES = READS_FILES


def files_read(info: EncoderInfo, dataset: Dataset, available: bool, vid: str) -> str | None:
    """The fingerprint of the files ``info``'s encoder reads for video ``vid`` (``None``:
    it reads none, or there is no data to read them from)."""
    from gesturebench.stages.keys import files_fingerprint

    if info.reader is None or not available:
        return None
    return files_fingerprint(info.reader.files_read(dataset.video(vid)))


def build_error(entry: Any, exc: Exception) -> str:
    """One line naming the plugin and the object that could not be built, and why."""
    from gesturebench.plugins import PluginError

    if isinstance(exc, PluginError):
        return " ".join(str(exc).split())
    what = f"plugin {entry.plugin!r}: {entry.kind[:-1]} {entry.name!r}"
    cause = str(exc) if isinstance(exc, GestureBenchError) else f"{type(exc).__name__}: {exc}"
    return f"{what}: {' '.join(cause.split())}"


def resolve_encoder(entry: EncoderConfig, *, build: bool) -> EncoderInfo:
    """Key an encoder by content: build it (reading ``config()`` and the weights' sha256),
    or, when ``build`` is false or it fails for want of weights, by name and options."""
    from gesturebench.stages.keys import encoder_identity, encoder_identity_by_name

    reg_entry = registry("encoders").get(entry.name)
    options = entry.options
    error = None
    mode = "none"
    identity: dict[str, Any] | None = None
    reader = None
    try:
        mode = reg_entry.tuning_mode(options)
        if build:
            encoder = reg_entry.create(**options)
            identity = encoder_identity(encoder, entry.name)
            if ENCODER_FILES in reg_entry.capabilities:
                reader = encoder
            del encoder
    except Exception as exc:  # a plugin bug or a bad option: its cells fail, the others run
        error = build_error(reg_entry, exc)
    if identity is None:
        try:
            identity = encoder_identity_by_name(entry.name, options)
        except Exception:
            identity = {"name": entry.name, "options": options, "by_name": True}
    if entry.torchrun and entry.torchrun > 1:
        identity["torchrun"] = entry.torchrun
    return EncoderInfo(identity, content_key(identity), mode,
                       entry.label or reg_entry.label, error, reader)


def open_dataset(ref: DatasetRef, *, allow_catalogue: bool) -> tuple[Dataset, bool]:
    """The dataset, or (for dry runs without data) its declared catalogue."""
    reg = registry("datasets")
    options = ref.plugin_options()
    root = ref.root
    missing = root is None or "${" in root or (
        root != "auto" and not Path(root).expanduser().exists())
    if missing and allow_catalogue:
        if reg.get(ref.name).catalogue is None:
            raise GestureBenchError(f"dataset {ref.name!r} has no data at {root!r} and no "
                                    "catalogue to plan from")
        return open_catalogue(ref.name, options), False
    if root is None or "${" in root:
        raise GestureBenchError(f"dataset {ref.name!r}: root is not set ({root!r})")
    if not root.strip():
        raise GestureBenchError(f"dataset {ref.name!r}: root is empty (a variable set to "
                                "nothing, or a ${VAR:-} default?)")
    if missing:
        hint = (f"; `gesturebench data synth {root} --dataset {ref.name} --set KEY=VALUE` "
                "writes one there" if GENERATE in reg.get(ref.name).capabilities else "")
        raise GestureBenchError(f"dataset {ref.name!r}: root {root} does not exist{hint}")
    return reg.create(ref.name, root=root, **options), True


def check_labelled(video: Video, labels: np.ndarray) -> None:
    """A video without one labelled frame (an empty transcription) is a data error: as a
    test video its cells could not be scored, as a training video it would teach nothing."""
    if not (np.asarray(labels) != UNLABELED).any():
        raise DataError(f"{video.path}: video {video.id} has no labelled frame (is its "
                        "transcription empty?)")


@dataclass
class _Videos:
    """Per-video content of a dataset (fingerprint, labels digest, frames), computed once."""

    dataset: Dataset
    available: bool
    seen: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __call__(self, vid: str) -> dict[str, Any]:
        from gesturebench.data.video import video_fingerprint
        from gesturebench.stages.keys import labels_fingerprint

        if vid not in self.seen:
            if not self.available:
                self.seen[vid] = {"video": f"name:{vid}", "labels": f"name:{vid}",
                                  "n_frames": None}
            else:
                video = self.dataset.video(vid)
                labels = self.dataset.labels(video)
                check_labelled(video, labels)
                self.seen[vid] = {"video": video_fingerprint(video.path),
                                  "labels": labels_fingerprint(labels),
                                  "n_frames": video.n_frames}
        return self.seen[vid]


@dataclass(frozen=True)
class _Scope:
    """What every cell of one experiment shares: its names, dataset, head and settings."""

    experiment: str
    table: str | None
    protocol: str
    protocol_obj: Protocol  #: writes the axis values (the protocol owns their grammar)
    dataset_ref: DatasetRef
    dataset: Dataset
    videos: _Videos
    head: HeadConfig
    head_identity: dict[str, Any]
    extract: ExtractSettings  #: with the precision planned for the device
    scoring: Scoring


@dataclass(frozen=True)
class _Encoding:
    """One encoder entry of an experiment, as its cells name and key it."""

    entry: EncoderConfig
    display: str
    info: EncoderInfo


@dataclass
class CombinedInfo(EncoderInfo):
    """A combined entry: its parts' infos, and an identity made of theirs."""

    parts: list[tuple[EncoderConfig, EncoderInfo]] = field(default_factory=list)


#: The capabilities that link a head to its encoder: a head that matches frames to label
#: texts, and an encoder that embeds texts in its features' space.
HEAD_TEXTS, ENCODER_TEXTS = LABEL_TEXTS, TEXT
#: A head that reads which user each training video is of (to hold one out, say).
HEAD_USERS = VIDEO_USERS

#: what a cell's extract stage embeds for a text-matching head: the classes and the mode
_Texts = tuple[tuple[tuple[str, str, str], ...], str]


class Planner:
    """Expands a suite into a :class:`Plan`: every experiment × grid point × encoder × seed ×
    fold is a cell, whose stages are shared with every cell that computes the same thing.

    Datasets are opened, encoders keyed and heads keyed once each. Encoders are built
    (``build_encoders``, default: when the data is there) so that their keys follow their
    resolved config and weights."""

    def __init__(self, suite: Suite, *, allow_catalogue: bool = False, device: str = "cpu",
                 build_encoders: bool | None = None) -> None:
        self.suite = suite
        self.allow_catalogue = allow_catalogue
        self.build_encoders = build_encoders
        self.plan = Plan(suite, device=device)
        self._datasets: dict[str, tuple[Dataset, _Videos]] = {}
        self._encoders: dict[str, EncoderInfo] = {}
        self._heads: dict[str, dict[str, Any]] = {}

    def build(self) -> Plan:
        for ei, exp in self.suite.experiments():
            self.add_experiment(ei, exp)
        return self.plan

    # ---- what the suite names, opened or keyed once each ---------------------------------

    def dataset_for(self, dcfg: DatasetConfig, at: Path_) -> tuple[DatasetRef, Dataset, _Videos]:
        """The dataset opened once; a root that cannot be opened is an error at the suite's
        ``root:`` line (``at`` is where ``dcfg`` is written)."""
        ref = DatasetRef.of(dcfg)
        if ref.key not in self._datasets:
            try:
                ds, available = open_dataset(ref, allow_catalogue=self.allow_catalogue)
            except SuiteError:
                raise
            except GestureBenchError as exc:
                raise self.suite.error(at + ("root",), str(exc)) from None
            self._datasets[ref.key] = (ds, _Videos(ds, available))
        return (ref, *self._datasets[ref.key])

    def encoder_for(self, entry: EncoderConfig, build: bool) -> EncoderInfo:
        key = content_key(entry.model_dump(exclude={"label"}))
        if key not in self._encoders:
            self._encoders[key] = info = resolve_encoder(entry, build=build)
            if info.identity.get("by_name") and not info.error:
                self.plan.notes.append(f"encoder {entry.name}: keyed by name (not built"
                                       f"{'' if build else ' in a dry run'}); a real run "
                                       "re-keys it from its config and weights")
            if info.error and not self.build_encoders:
                self.plan.notes.append(info.error)
        return self._encoders[key]

    def combined_info(self, entry: EncoderConfig, build: bool) -> CombinedInfo:
        """Key each part of a combined entry as any encoder, then the combination."""
        parts = [(part, self.encoder_for(part, build)) for part in combine_parts(entry)]
        identity: dict[str, Any] = {"combine": [i.identity for _, i in parts], "how": entry.how}
        if any(i.identity.get("by_name") for _, i in parts):
            identity["by_name"] = True
        modes = [i.mode for _, i in parts if i.mode != "none"]
        label = entry.label or "+".join(i.label or str(p.name) for p, i in parts)
        error = next((i.error for _, i in parts if i.error), None)
        return CombinedInfo(identity, content_key(identity), "+".join(modes) or "none", label,
                            error, parts=parts)

    def head_for(self, head: HeadConfig) -> dict[str, Any]:
        from gesturebench.stages.keys import head_identity

        key = content_key(head.model_dump())
        if key not in self._heads:
            try:
                self._heads[key] = head_identity(head.name, head.options)
            except Exception as exc:  # its fits fail (one line naming the plugin), others run
                self._heads[key] = {"name": head.name, "options": head.options,
                                    "by_name": True,
                                    "error": build_error(registry("heads").get(head.name), exc)}
                self.plan.notes.append(self._heads[key]["error"])
        return self._heads[key]

    # ---- an experiment -------------------------------------------------------------------

    def add_experiment(self, ei: int, exp: Any) -> None:
        suite, cfg = self.suite, self.suite.config
        dataset_ref, dataset, videos = self.dataset_for(
            exp.dataset or cfg.dataset,
            ("experiments", ei, "dataset") if exp.dataset is not None else ("dataset",))
        self.plan.data_available &= videos.available
        build = videos.available if self.build_encoders is None else self.build_encoders
        head: HeadConfig = exp.head or cfg.head
        extract: ExtractConfig = exp.extract or cfg.extract
        seeds = exp.seeds if exp.seeds is not None else cfg.seeds
        folds_spec = exp.folds if exp.folds is not None else cfg.folds
        folds = None if folds_spec == "all" else list(folds_spec)
        tasks = exp.tasks or list(dataset.tasks)
        for t in tasks:
            if t not in dataset.tasks:
                from gesturebench.plugins import did_you_mean

                hint = did_you_mean(t, list(dataset.tasks))
                raise suite.error(("experiments", ei, "tasks"), f"task {t!r} is not in the "
                                  f"dataset{hint} ({', '.join(dataset.tasks)})")
        protocol = registry("protocols").create(exp.protocol)
        protocol_model = registry("protocols").get(exp.protocol).options_model()
        if folds is not None:
            _check_folds(suite, ei, exp, dataset, tasks, folds, protocol)
        precision = planned_precision(self.plan.device, extract.precision)
        scope = _Scope(experiment=exp.name, table=exp.table, protocol=exp.protocol,
                       protocol_obj=protocol, dataset_ref=dataset_ref, dataset=dataset,
                       videos=videos, head=head, head_identity=self.head_for(head),
                       extract=ExtractSettings(**{**extract.model_dump(),
                                                  "precision": precision}),
                       scoring=Scoring(**(exp.scoring or cfg.scoring).changed()))
        entries = encoder_entries(exp)
        labels_used: Counter[str] = Counter()
        for entry in entries:
            labels_used[entry.label or entry.name] += 1
        for point in grid_points(exp):
            for ji, entry in enumerate(entries):
                display = entry.label or entry.name
                if labels_used[display] > 1:
                    display = f"{display}#{ji}"
                # a combined entry's parts are keyed (and shared) one by one
                info = self.combined_info(entry, build) if entry.combine is not None \
                    else self.encoder_for(entry, build)
                options = condition_options(point, entry)  # e.g. one asks for the code's leak
                try:
                    fold_plans = protocol.plan(dataset, tasks=tasks, folds=folds,
                                               tunes=info.mode != "none",
                                               options=protocol_options(protocol_model,
                                                                        options))
                except GestureBenchError as exc:
                    raise suite.error(("experiments", ei), str(exc)) from None
                if not fold_plans:
                    self.plan.notes.append(f"{exp.name}: no folds match {folds_spec!r}")
                encoding = _Encoding(entry, str(display), info)
                for seed in seeds:
                    for fp in fold_plans:
                        self.add_cell(scope, encoding, fp, seed)

    # ---- a cell and its stages -----------------------------------------------------------

    def add_cell(self, scope: _Scope, enc: _Encoding, fp: FoldPlan, seed: int) -> None:
        from gesturebench.stages.keys import texts_key

        texts, texts_error = self.label_texts(scope, enc, fp)
        feats = self.add_features(scope, enc, fp, seed, texts)
        ex = scope.extract
        texts_ref = None if texts is None else TextsRef(
            key=texts_key(feats.encoder_key, [list(g) for g in texts[0]], texts[1]),
            label_text=texts[1])
        head_gestures = None if fp.head_gestures is None else tuple(fp.head_gestures)
        heads = registry("heads")
        head_capabilities = (heads.get(scope.head.name).capabilities
                             if scope.head.name in heads else frozenset())
        reads_texts = HEAD_TEXTS in head_capabilities
        head = HeadRef.of(scope.head)
        labels = {v: scope.videos(v)["labels"] for v in (*fp.fold.train, *fp.fold.test)}
        fit = self.plan.add(Stage.of(
            FitSpec(head=head, dataset=scope.dataset_ref, task=fp.task,
                    features={v: feats.features[v] for v in fp.fold.train},
                    labels={v: labels[v] for v in fp.fold.train}, stride=ex.stride,
                    head_gestures=head_gestures, reads_texts=reads_texts, texts=texts_ref,
                    scoring=scope.scoring, head_identity=scope.head_identity,
                    dataset_identity=scope.dataset.config(),
                    unlabeled=scope.dataset.unlabeled, seed=seed,
                    video_users=HEAD_USERS in head_capabilities),
            (feats.extract,), f"fit {scope.head.name} on {enc.display} features, {fp.name} "
            f"seed {seed}", error=scope.head_identity.get("error") or texts_error))
        score = self.plan.add(Stage.of(
            ScoreSpec(head=head, dataset=scope.dataset_ref, task=fp.task,
                      features={v: feats.features[v] for v in fp.fold.test},
                      labels={v: labels[v] for v in fp.fold.test}, stride=ex.stride,
                      head_gestures=head_gestures, reads_texts=reads_texts, texts=texts_ref,
                      scoring=scope.scoring, fit=fit,
                      tunes=tuple(self.upstream_tunes(feats.extract))),
            (fit, feats.extract), f"score {fp.name} ({enc.display})"))
        # the axes as the protocol resolved them (a gesture range as its ids), written back by it
        cell_axes = {k: list(v) if isinstance(v, tuple) else v for k, v in fp.axes.items()}
        condition = "/".join([scope.protocol, enc.display]
                             + [f"{k}={scope.protocol_obj.axis_text(k, v)}"
                                for k, v in sorted(cell_axes.items())])
        doc = {"experiment": scope.experiment, "table": scope.table, "protocol": scope.protocol,
               "encoder": enc.entry.name, "encoder_label": enc.info.label,
               "head": scope.head.name, "dataset": scope.dataset.name, "task": fp.task,
               "fold": fp.fold.name, "seed": seed, "axes": cell_axes, "condition": condition}
        name = (f"{scope.experiment}/{condition.split('/', 1)[1]}/{fp.task}/{fp.fold.name}/"
                f"seed={seed}")
        upstream = CellStages(tune=feats.tune, encoder=feats.encoder_key, extract=feats.extract,
                              features=feats.features, fit=fit, score=score,
                              tuning_mode=enc.info.mode, encoder_identity=enc.info.identity)
        self.plan.cells.append(PlanCell(name, doc, score, upstream, fp))

    def add_features(self, scope: _Scope, enc: _Encoding, fp: FoldPlan, seed: int,
                     texts: _Texts | None) -> FeatureStages:
        """The tune (if any) and extract stages of a cell. A combined entry gets its parts'
        stages (shared with the cells that use each part alone) and one that joins them."""
        from gesturebench.stages.keys import features_key, texts_key, tuned_encoder_key

        if enc.entry.combine is not None:
            return self.add_combined_features(scope, enc, fp, seed)
        ex = scope.extract
        tune_id = None
        encoder_key = enc.info.key
        if fp.tuning is not None:
            tune_id = self.add_tune(scope, enc, fp, seed)
            encoder_key = tuned_encoder_key(enc.info.key, tune_id)
        videos = sorted(set(fp.fold.train) | set(fp.fold.test))
        features = {v: features_key(encoder_key, scope.videos(v)["video"], ex.stride,
                                    n_frames=scope.videos(v)["n_frames"],
                                    precision=ex.precision,
                                    files=files_read(enc.info, scope.dataset,
                                                     scope.videos.available, v))
                    for v in videos}
        to_embed = None if texts is None else TextsToEmbed(
            key=texts_key(encoder_key, [list(g) for g in texts[0]], texts[1]),
            label_text=texts[1], gestures=texts[0])
        extract = self.plan.add(Stage.of(
            ExtractSpec(encoder=EncoderRef.of(enc.entry), encoder_key=encoder_key,
                        encoder_identity=enc.info.identity, dataset=scope.dataset_ref,
                        videos=tuple(videos), features=features, extract=ex, tune=tune_id,
                        texts=to_embed),
            (tune_id,) if tune_id else (),
            f"extract {enc.display} on {fp.task} ({len(videos)} videos)"
            + (f" for {fp.name}" if tune_id else "") + (" + label texts" if to_embed else ""),
            error=enc.info.error))
        return FeatureStages(tune_id, encoder_key, features, extract)

    def add_combined_features(self, scope: _Scope, enc: _Encoding, fp: FoldPlan,
                              seed: int) -> FeatureStages:
        """The parts' stages (exactly as when each is used alone, so they are shared) and the
        stage that joins them (:mod:`gesturebench.stages.combine`). A part that does not
        tune ignores the fold's tuning plan, as it would alone."""
        from gesturebench.stages.keys import combined_encoder_key, features_key, parts_fingerprint

        info = enc.info
        assert isinstance(info, CombinedInfo)
        outs = [self.add_features(scope, _Encoding(part, part_info.label or str(part.name),
                                                   part_info),
                                  fp if part_info.mode != "none"
                                  else dataclasses.replace(fp, tuning=None), seed, None)
                for part, part_info in info.parts]
        how = enc.entry.how
        key = combined_encoder_key([o.encoder_key for o in outs], how)
        videos = sorted(outs[0].features)
        ex = scope.extract
        features = {v: features_key(key, scope.videos(v)["video"], ex.stride,
                                    n_frames=scope.videos(v)["n_frames"],
                                    precision=ex.precision,
                                    files=parts_fingerprint([o.features[v] for o in outs]))
                    for v in videos}
        extract = self.plan.add(Stage.of(
            CombineSpec(encoder=EncoderRef.of(enc.entry), encoder_key=key,
                        encoder_identity=info.identity, dataset=scope.dataset_ref,
                        videos=tuple(videos), features=features, extract=ex, how=how,
                        part_stages=tuple(o.extract for o in outs),
                        part_features=tuple(o.features for o in outs)),
            tuple(o.extract for o in outs),
            f"combine {enc.display} on {fp.task} ({len(videos)} videos, {how})",
            error=info.error))
        # No tune stage of its own: the parts' tune stages are upstream of the joining stage
        # (they fail it if they fail), and they are not the combination's grid point.
        return FeatureStages(None, key, features, extract)

    def add_tune(self, scope: _Scope, enc: _Encoding, fp: FoldPlan, seed: int) -> str:
        """The cell's tune stage, keyed by the encoder, its seed and the tuning set only
        (:func:`gesturebench.stages.keys.tune_inputs`); the key it had before that is kept
        (``rekey_from``), so a cache written then is re-keyed, not recomputed."""
        from gesturebench.stages.keys import LEGACY_TUNE_VERSION, STAGE_VERSIONS, legacy_tune_key

        tp = fp.tuning
        assert tp is not None
        stage_plan, tuning_set = self.tuning_set(scope, tp)
        read = {v: files_read(enc.info, scope.dataset, scope.videos.available, v)
                for v in stage_plan.video_ids}
        users = sorted({scope.dataset.video(v).user for v in stage_plan.video_ids})
        subset = scope.protocol_obj.axis_text("gestures", list(stage_plan.gestures)) \
            if stage_plan.gestures else "all"
        tune_id = self.plan.add(Stage.of(
            TuneSpec(encoder=EncoderRef.of(enc.entry), dataset=scope.dataset_ref,
                     plan=stage_plan, seed=seed, mode=enc.info.mode, encoder_key=enc.info.key,
                     tuning_set=tuning_set,
                     # the other files the tuning reads
                     files=read if any(f is not None for f in read.values()) else None),
            (), f"tune {enc.display} on {stage_plan.task} users {','.join(users)} "
            f"({len(stage_plan.video_ids)} videos) [{subset}, {stage_plan.label_text}] "
            f"seed {seed}", error=enc.info.error))
        stage = self.plan.stages[tune_id]
        assert isinstance(stage.spec, TuneSpec)
        if scope.videos.available and STAGE_VERSIONS["tune"] == LEGACY_TUNE_VERSION:
            # the key a cache written before tune keys left the cell out (valid only while
            # the tuning still computes what it computed then)
            legacy = legacy_tune_key(enc.info.key, enc.info.mode, seed, scope.dataset.config(),
                                     asdict(tp), {v: scope.videos(v) for v in tp.video_ids})
            if legacy not in stage.spec.rekey_from:
                self.plan.stages[tune_id] = stage = stage.model_copy(update={
                    "spec": stage.spec.model_copy(
                        update={"rekey_from": (*stage.spec.rekey_from, legacy)})})
        check_tuning_leak(stage.spec.plan.video_ids, fp.fold.test,
                          f"{scope.experiment}: {fp.name} seed {seed}")
        return tune_id

    def tuning_set(self, scope: _Scope, tp: TuningPlan) -> tuple[TuningPlan, dict[str, Any]]:
        """What a cell's tune stage computes from, as the stage runs it, and as its key reads
        it.

        The stage's tuning plan is made from the tuning set alone: its task is the tuning
        videos' (``A+B+C`` for a pool of several), its gestures the subset as resolved on their
        vocabulary (``None`` when that keeps every gesture), nothing held out (the cells it
        serves are checked against its videos, :func:`check_tuning_leak`). So the fold and task
        a cell evaluates never reach the tuning, and cells that tune on the same data share one
        stage."""
        from gesturebench.data.clips import DEFAULT_STRIDES, WINDOW_FRAMES, tuning_vocabulary
        from gesturebench.stages.keys import tuning_set_inputs

        dataset = scope.dataset
        video_ids = tuple(sorted(set(tp.video_ids)))
        tasks, full, kept, _ = tuning_vocabulary(dataset, video_ids, tp.gestures)
        gestures = None if tp.gestures is None or list(kept.ids) == list(full.ids) else \
            tuple(kept.ids)
        stage_plan = TuningPlan(task="+".join(tasks), video_ids=video_ids, gestures=gestures,
                                label_text=tp.label_text)
        vocabularies = {t: list(dataset.vocabulary(t).ids) for t in tasks}
        texts = [[g.id, g.text(tp.label_text)] for g in kept.gestures]
        tuning_set = tuning_set_inputs(
            videos={v: {**scope.videos(v), "task": dataset.video(v).task} for v in video_ids},
            vocabularies=vocabularies, gestures=None if gestures is None else list(gestures),
            texts=texts, lead_in=kept.lead_in, tail=kept.tail,
            strides=list(dataset.default_strides or DEFAULT_STRIDES), window=WINDOW_FRAMES,
            dataset=None if scope.videos.available else dataset.name)
        return stage_plan, tuning_set

    def label_texts(self, scope: _Scope, enc: _Encoding,
                    fp: FoldPlan) -> tuple[_Texts | None, str | None]:
        """What a cell's extract stage embeds when its head reads label texts: every class of
        the task (its vocabulary, then the unlabeled class under ``unlabeled: class``) and
        the label-text mode; or the one-line reason the encoder cannot."""
        head, entry = scope.head, enc.entry
        if head.name is None or head.name not in registry("heads") or \
                HEAD_TEXTS not in registry("heads").get(head.name).capabilities:
            return None, None
        encoders = registry("encoders")
        if entry.combine is not None or entry.name not in encoders or \
                ENCODER_TEXTS not in encoders.get(entry.name).capabilities:
            return None, (f"head {head.name!r} matches frames to label texts, and encoder "
                          f"{entry.name!r} does not declare the capability "
                          f"{ENCODER_TEXTS!r} (embed_texts)")
        vocab = scope.dataset.vocabulary(fp.task)
        gestures = [(g.id, g.description, g.index_text) for g in vocab.gestures]
        if scope.dataset.unlabeled == "class":
            gestures.append(("unlabeled", vocab.lead_in or "unlabeled", "Gesture 0"))
        label_text = fp.tuning.label_text if fp.tuning is not None else \
            str(fp.axes.get("label_text", "description"))
        return (tuple(gestures), label_text), None

    def upstream_tunes(self, stage_id: str) -> list[str]:
        """The tune stages a stage's features come from (a combination's parts' too): the
        score stage checks what they were tuned on against its test videos before it
        scores."""
        found: dict[str, None] = {}
        todo = [stage_id]
        while todo:
            stage = self.plan.stages[todo.pop()]
            if stage.kind == "tune":
                found[stage.id] = None
            todo.extend(stage.deps)
        return list(found)


def build_plan(suite: Suite, *, allow_catalogue: bool = False, device: str = "cpu",
               build_encoders: bool | None = None) -> Plan:
    """The plan of ``suite`` (:class:`Planner`)."""
    return Planner(suite, allow_catalogue=allow_catalogue, device=device,
                   build_encoders=build_encoders).build()


def protocol_options(model: Any, options: dict[str, Any]) -> ProtocolOptions:
    """A cell's axis values for ``Protocol.plan``, with the protocol's validated options
    model (defaults filled in; ``validate`` has reported bad values at their lines)."""
    if model is None:
        return ProtocolOptions(options)
    try:
        validated = model.model_validate({k: v for k, v in options.items()
                                          if k in model.model_fields})
    except ValidationError as exc:
        raise GestureBenchError(f"protocol options: {exc.errors()[0]['msg']}") from None
    return ProtocolOptions(options, validated)


def _check_folds(suite: Suite, ei: int, exp: Any, dataset: Dataset, tasks: list[str],
                 folds: list[str], protocol: Protocol) -> None:
    """A fold name that no task has (under the protocol's folds) is a typo: say so at its
    line."""
    from gesturebench.plugins import did_you_mean

    known = sorted({name for t in tasks for name in protocol.fold_names(dataset, t)})
    at = ("experiments", ei, "folds") if exp.folds is not None else ("folds",)
    for j, name in enumerate(folds):
        if name not in known:
            # a fold whose videos were all skipped (no transcription, ...) is no typo: say why
            skipped = [w for w in dataset.warnings if "skipped" in w][:3]
            why = f"; the dataset skipped videos ({'; '.join(skipped)})" if skipped else ""
            raise suite.error(at + (j,), f"unknown fold {name!r}{did_you_mean(name, known)}; "
                                         f"known: {', '.join(known)}{why}")


def check_tuning_leak(tuned_on: Any, test: Any, where: str) -> None:
    """Refuse to serve a tuned encoder to a cell whose test videos it was tuned on: a shared
    tune stage is keyed by its data, so this is what proves that sharing leaks nothing."""
    leaked = sorted(set(tuned_on) & set(test))
    if leaked:
        raise GestureBenchError(f"{where}: its tuned encoder was tuned on {len(leaked)} of its "
                                f"test videos ({', '.join(leaked[:3])}"
                                f"{', ...' if len(leaked) > 3 else ''}); refusing to use it")


def describe(plan: Plan, cache: Cache | None, device: str) -> dict[str, Any]:
    """Numbers for ``--dry-run``: stages per kind, cached per kind, GPU jobs, cells."""
    counts = plan.counts()
    cached = plan.cached(cache) if cache is not None and plan.data_available else None
    gpu_jobs = sum(1 for s in plan.stages.values() if s.gpu)
    return {"stages": {k: counts.get(k, 0) for k in STAGE_KINDS},
            "cached": None if cached is None else {k: cached.get(k, 0) for k in STAGE_KINDS},
            "gpu_jobs": gpu_jobs,
            "cells": [{"cell": c.name, "stages": c.upstream.ids()} for c in plan.cells],
            "key_inputs": {s.id: {"kind": s.kind, "label": s.label, "inputs": s.inputs,
                                  **({"error": s.error} if s.error else {})}
                           for s in plan.stages.values()},
            "shared_tune": shared_tune_stages(plan),
            "warnings": grid_warnings(plan),
            "data_available": plan.data_available, "device": device,
            "gesturebench": __version__, "notes": plan.notes}


def weights_files(plan: Plan) -> list[tuple[Path, str, bool]]:
    """``(path, note, present)`` for every weights file the plan's encoders read, each once,
    without building them: a plugin declares them with ``register(..., weights_files=...)``."""
    out: dict[Path, tuple[Path, str, bool]] = {}
    for stage in plan.stages.values():
        if not isinstance(stage.spec, ExtractSpec):
            continue
        entry = stage.spec.encoder
        if entry.name not in registry("encoders"):
            continue  # an unknown encoder: its cells fail with the reason
        try:
            found = registry("encoders").get(entry.name).needed_files(entry.options)
        except GestureBenchError:  # a broken plugin: its cells already fail with the reason
            continue
        for path, note in found:
            full = Path(path).expanduser()
            out.setdefault(full, (full, note, full.is_file()))
    return sorted(out.values(), key=lambda item: str(item[0]))


def _tune_users(plan: Plan) -> dict[str, dict[tuple[str, str], list[PlanCell]]]:
    """tune stage id → (experiment, condition) → the cells it serves."""
    users: dict[str, dict[tuple[str, str], list[PlanCell]]] = {}
    for cell in plan.cells:
        tune = cell.upstream.tune
        if tune:
            key = (cell.doc["experiment"], cell.doc["condition"])
            users.setdefault(tune, {}).setdefault(key, []).append(cell)
    return users


def shared_tune_stages(plan: Plan) -> list[dict[str, Any]]:
    """Tune stages that serve more than one suite condition or task (they are run once), with
    what shares each (``experiment/condition``, ``on TASK`` where one condition's tasks
    share it) and the cells it serves: identical tuning data, whatever asked for it."""
    out = []
    for tune, conditions in _tune_users(plan).items():
        served = [(e, c, t) for (e, c), cells in conditions.items()
                  for t in dict.fromkeys(cell.doc["task"] for cell in cells)]
        if len(served) > 1:
            many = {(e, c) for e, c, _ in served if sum(1 for x in served if x[:2] == (e, c)) > 1}
            out.append({"tune": tune, "label": plan.stages[tune].label,
                        "conditions": [f"{e}/{c}" + (f" on {t}" if (e, c) in many else "")
                                       for e, c, t in served],
                        "cells": [cell.name for cells in conditions.values() for cell in cells]})
    return out


def grid_warnings(plan: Plan) -> list[str]:
    """Grid points of one experiment that tune on the same data for a task: the axis that
    tells them apart selects nothing different there (say, two gesture subsets that keep
    the same frames), so their rows would repeat one encoder."""
    pairs: dict[tuple[str, str, tuple[str, ...]], set[str]] = {}
    for conditions in _tune_users(plan).values():
        by_experiment: dict[str, list[str]] = {}
        for experiment, condition in conditions:
            by_experiment.setdefault(experiment, []).append(condition)
        for experiment, names in by_experiment.items():
            if len(names) < 2:
                continue
            cells = [c for (e, _), cs in conditions.items() if e == experiment for c in cs]
            for task in sorted({c.doc["task"] for c in cells}):
                folds = {str(c.doc["fold"]) for c in cells if c.doc["task"] == task}
                pairs.setdefault((experiment, task, tuple(sorted(names))), set()).update(folds)
    return [f"{experiment}: {' and '.join(names)} tune on the same data for {task} "
            f"(fold{'s' if len(folds) > 1 else ''} {', '.join(sorted(folds))}): the grid "
            "point changes nothing there"
            for (experiment, task, names), folds in sorted(pairs.items())]
