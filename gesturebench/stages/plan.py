"""Suite → plan: the DAG of stages (tune → extract → fit → score) and the cells they serve.

Each stage's id is the content key of everything that determines its output, so identical
stages of different cells collapse into one (one untuned CLIP extraction serves every protocol
that uses untuned CLIP), and a stage whose id is in the cache is already done. Without the data
(``--dry-run`` on a machine that has none) the plan is built from the dataset's catalogue and
ids are derived from names only; such a plan can be counted but not executed.

A head registered with the capability ``label-texts`` (it matches frames to label texts) makes
its cell's extract stage also embed the task's label texts with the (tuned) encoder, which must
declare the capability ``text``; the embeddings are one more cache entry, keyed through
:mod:`gesturebench.keys`, and its fit and score stages read them. A fold plan's
``head_gestures`` restricts which labels the fit stage gives the head, and is part of its key.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import ValidationError

from gesturebench import __version__
from gesturebench.cache import Cache, content_key
from gesturebench.capabilities import LABEL_TEXTS, READS_FILES, TEXT, VIDEO_USERS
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
from gesturebench.suite import (
    ENCODER_PROTOCOL_OPTIONS,
    DatasetConfig,
    EncoderConfig,
    ExtractConfig,
    HeadConfig,
    Suite,
    encoder_entries,
    grid_points,
    open_catalogue,
)

StageKind = Literal["tune", "extract", "fit", "score"]
KINDS: tuple[StageKind, ...] = ("tune", "extract", "fit", "score")
CACHE_KIND = {"tune": "tuned", "extract": "extracted", "fit": "heads", "score": "scores"}

@dataclass
class Stage:
    id: str
    kind: StageKind
    deps: tuple[str, ...]
    label: str
    payload: dict[str, Any]
    gpu: bool = True
    #: what the key was computed from (kept for ``cache explain``)
    inputs: dict[str, Any] = field(default_factory=dict, repr=False)
    #: set when the stage cannot run at all (its plugin cannot be built): fails its cells
    error: str | None = None


@dataclass
class Cell:
    """One result: an experiment's condition on one task, fold and seed."""

    name: str
    doc: dict[str, Any]  #: the result's ``cell`` section
    score: str  #: id of the score stage that produces it
    upstream: dict[str, Any]
    fold_plan: FoldPlan


@dataclass
class Plan:
    suite: Suite
    stages: dict[str, Stage] = field(default_factory=dict)  # topological insertion order
    cells: list[Cell] = field(default_factory=list)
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

    def select(self, pattern: str | None) -> Plan:
        """The sub-plan of cells whose name matches ``pattern`` and their upstream stages."""
        if not pattern:
            return self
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
    from gesturebench.keys import files_fingerprint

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
    from gesturebench.keys import encoder_identity, encoder_identity_by_name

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


def open_dataset(cfg: DatasetConfig, *, allow_catalogue: bool) -> tuple[Dataset, bool]:
    """The dataset, or (for dry runs without data) its declared catalogue."""
    reg = registry("datasets")
    options = cfg.options
    if cfg.tasks is not None:
        options["tasks"] = cfg.tasks
    missing = cfg.root is None or "${" in cfg.root or (
        cfg.root != "auto" and not Path(cfg.root).expanduser().exists())
    if missing and allow_catalogue:
        if reg.get(cfg.name).catalogue is None:
            raise GestureBenchError(f"dataset {cfg.name!r} has no data at {cfg.root!r} and no "
                                    "catalogue to plan from")
        return open_catalogue(cfg.name, options), False
    if cfg.root is None or "${" in (cfg.root or ""):
        raise GestureBenchError(f"dataset {cfg.name!r}: root is not set ({cfg.root!r})")
    if missing:
        raise GestureBenchError(f"dataset {cfg.name!r}: root {cfg.root} does not exist")
    return reg.create(cfg.name, root=cfg.root, **options), True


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
        from gesturebench.keys import labels_fingerprint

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


def build_plan(suite: Suite, *, allow_catalogue: bool = False, device: str = "cpu",
               build_encoders: bool | None = None) -> Plan:
    """Expand every experiment × grid point × encoder × seed into cells and shared stages.

    Encoders are built once each (``build_encoders``, default: when the data is there) so
    that their keys follow their resolved config and weights."""
    from gesturebench.keys import head_identity

    plan = Plan(suite, device=device)
    cfg = suite.config
    datasets: dict[str, tuple[Dataset, _Videos]] = {}
    encoders: dict[str, EncoderInfo] = {}
    heads: dict[str, dict[str, Any]] = {}

    def dataset_for(dcfg: DatasetConfig) -> tuple[Dataset, _Videos]:
        key = content_key(dcfg.model_dump())
        if key not in datasets:
            ds, available = open_dataset(dcfg, allow_catalogue=allow_catalogue)
            datasets[key] = (ds, _Videos(ds, available))
        return datasets[key]

    def encoder_for(entry: EncoderConfig, build: bool) -> EncoderInfo:
        key = content_key(entry.model_dump(exclude={"label"}))
        if key not in encoders:
            encoders[key] = info = resolve_encoder(entry, build=build)
            if info.identity.get("by_name") and not info.error:
                plan.notes.append(f"encoder {entry.name}: keyed by name (not built"
                                  f"{'' if build else ' in a dry run'}); a real run re-keys it "
                                  "from its config and weights")
            if info.error and not build_all:
                plan.notes.append(info.error)
        return encoders[key]

    def head_for(head: HeadConfig) -> dict[str, Any]:
        key = content_key(head.model_dump())
        if key not in heads:
            try:
                heads[key] = head_identity(head.name, head.options)
            except Exception as exc:  # its fits fail (one line naming the plugin), others run
                heads[key] = {"name": head.name, "options": head.options, "by_name": True,
                              "error": build_error(registry("heads").get(head.name), exc)}
                plan.notes.append(heads[key]["error"])
        return heads[key]

    build_all = build_encoders
    for ei, exp in suite.experiments():
        dcfg = exp.dataset or cfg.dataset
        dataset, videos = dataset_for(dcfg)
        plan.data_available &= videos.available
        build = videos.available if build_all is None else build_all
        head: HeadConfig = exp.head or cfg.head
        extract: ExtractConfig = exp.extract or cfg.extract
        scoring = (exp.scoring or cfg.scoring).changed()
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
        entries = encoder_entries(exp)
        labels_used: Counter[str] = Counter()
        for entry in entries:
            labels_used[entry.label or entry.name] += 1
        head_ident = head_for(head)
        for point in grid_points(exp):
            for ji, entry in enumerate(entries):
                display = entry.label or entry.name
                if labels_used[display] > 1:
                    display = f"{display}#{ji}"
                if entry.combine is not None:  # its parts are keyed (and shared) one by one
                    from gesturebench.stages.combine import combined_info

                    info = combined_info(entry, functools.partial(encoder_for, build=build))
                else:
                    info = encoder_for(entry, build)
                options = dict(point)
                for key in ENCODER_PROTOCOL_OPTIONS:  # e.g. one encoder asks for the code's leak
                    if key in entry.options:  # validate rejected a different experiment value
                        options[key] = entry.options[key]
                try:
                    fold_plans = protocol.plan(dataset, tasks=tasks, folds=folds,
                                               tunes=info.mode != "none",
                                               options=protocol_options(protocol_model,
                                                                        options))
                except GestureBenchError as exc:
                    raise suite.error(("experiments", ei), str(exc)) from None
                if not fold_plans:
                    plan.notes.append(f"{exp.name}: no folds match {folds_spec!r}")
                for seed in seeds:
                    for fp in fold_plans:
                        _add_cell(plan, _CellSpec(
                            exp.name, exp.table, exp.protocol, entry, display, info, head,
                            head_ident, extract, dcfg, dataset, videos, fp, seed, protocol,
                            planned_precision(device, extract.precision), scoring=scoring))
    return plan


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


@dataclass
class _CellSpec:
    experiment: str
    table: str | None
    protocol: str
    entry: EncoderConfig
    display: str
    encoder: EncoderInfo
    head: HeadConfig
    head_identity: dict[str, Any]
    extract: ExtractConfig
    dcfg: DatasetConfig
    dataset: Dataset
    videos: _Videos
    fold_plan: FoldPlan
    seed: int
    protocol_obj: Protocol  #: writes the axis values (the protocol owns their grammar)
    precision: str
    #: the label texts the extract stage embeds for a ``label-texts`` head (``None``: none)
    texts: dict[str, Any] | None = None
    texts_error: str | None = None  #: why the head's label texts cannot be made
    #: the suite's ``scoring`` settings that differ from the defaults (in fit/score keys)
    scoring: dict[str, Any] = dataclasses.field(default_factory=dict)


#: The capabilities that link a head to its encoder: a head that matches frames to label
#: texts, and an encoder that embeds texts in its features' space.
HEAD_TEXTS, ENCODER_TEXTS = LABEL_TEXTS, TEXT
#: A head that reads which user each training video is of (to hold one out, say).
HEAD_USERS = VIDEO_USERS


def _label_texts_spec(c: _CellSpec) -> tuple[dict[str, Any] | None, str | None]:
    """What a cell's extract stage embeds when its head reads label texts: every class of
    the task (its vocabulary, then the unlabeled class under ``unlabeled: class``) and the
    label-text mode; or the one-line reason the encoder cannot."""
    if c.head.name is None or c.head.name not in registry("heads") or \
            HEAD_TEXTS not in registry("heads").get(c.head.name).capabilities:
        return None, None
    encoders = registry("encoders")
    if c.entry.combine is not None or c.entry.name not in encoders or \
            ENCODER_TEXTS not in encoders.get(c.entry.name).capabilities:
        return None, (f"head {c.head.name!r} matches frames to label texts, and encoder "
                      f"{c.entry.name!r} does not declare the capability {ENCODER_TEXTS!r} "
                      "(embed_texts)")
    vocab = c.dataset.vocabulary(c.fold_plan.task)
    gestures = [[g.id, g.description, g.index_text] for g in vocab.gestures]
    if c.dataset.unlabeled == "class":
        gestures.append(["unlabeled", vocab.lead_in or "unlabeled", "Gesture 0"])
    fp = c.fold_plan
    label_text = fp.tuning.label_text if fp.tuning is not None else \
        str(fp.axes.get("label_text", "description"))
    return {"gestures": gestures, "label_text": label_text}, None


def _texts_id(c: _CellSpec, encoder_key: str) -> str | None:
    from gesturebench.keys import texts_key

    if c.texts is None:
        return None
    return texts_key(encoder_key, c.texts["gestures"], c.texts["label_text"])


def _tuning_set(c: _CellSpec) -> tuple[TuningPlan, dict[str, Any]]:
    """What a cell's tune stage computes from, as the stage runs it, and as its key reads it.

    The stage's tuning plan is made from the tuning set alone: its task is the tuning videos'
    (``A+B+C`` for a pool of several), its gestures the subset as resolved on their vocabulary
    (``None`` when that keeps every gesture), nothing held out (the cells it serves are checked
    against its videos, :func:`check_tuning_leak`). So the fold and task a cell evaluates never
    reach the tuning, and cells that tune on the same data share one stage."""
    from gesturebench.data.clips import DEFAULT_STRIDES, WINDOW_FRAMES, tuning_vocabulary
    from gesturebench.keys import tuning_set_inputs

    tp = c.fold_plan.tuning
    assert tp is not None
    video_ids = tuple(sorted(set(tp.video_ids)))
    tasks, full, kept, _ = tuning_vocabulary(c.dataset, video_ids, tp.gestures)
    gestures = None if tp.gestures is None or list(kept.ids) == list(full.ids) else \
        tuple(kept.ids)
    stage_plan = TuningPlan(task="+".join(tasks), video_ids=video_ids, gestures=gestures,
                            label_text=tp.label_text)
    vocabularies = {t: list(c.dataset.vocabulary(t).ids) for t in tasks}
    texts = [[g.id, g.text(tp.label_text)] for g in kept.gestures]
    tuning_set = tuning_set_inputs(
        videos={v: {**c.videos(v), "task": c.dataset.video(v).task} for v in video_ids},
        vocabularies=vocabularies, gestures=None if gestures is None else list(gestures),
        texts=texts, lead_in=kept.lead_in, tail=kept.tail,
        strides=list(c.dataset.default_strides or DEFAULT_STRIDES), window=WINDOW_FRAMES,
        dataset=None if c.videos.available else c.dataset.name)
    return stage_plan, tuning_set


def _add_tune(plan: Plan, c: _CellSpec) -> str:
    """The cell's tune stage, keyed by the encoder, its seed and the tuning set only
    (:func:`gesturebench.keys.tune_inputs`); the key it had before that is kept in the
    payload (``rekey_from``), so a cache written then is re-keyed, not recomputed."""
    from gesturebench.keys import (
        LEGACY_TUNE_VERSION,
        STAGE_VERSIONS,
        legacy_tune_key,
        stage_key,
        tune_inputs,
    )

    fp, seed = c.fold_plan, c.seed
    tp = fp.tuning
    assert tp is not None
    stage_plan, tuning_set = _tuning_set(c)
    inputs = tune_inputs(c.encoder.key, c.encoder.mode, seed, tuning_set)
    read = {v: files_read(c.encoder, c.dataset, c.videos.available, v)
            for v in stage_plan.video_ids}
    if any(f is not None for f in read.values()):  # the other files the tuning reads
        inputs["files"] = read
    tune_id = stage_key("tune", inputs)
    users = sorted({c.dataset.video(v).user for v in stage_plan.video_ids})
    subset = c.protocol_obj.axis_text("gestures", list(stage_plan.gestures)) \
        if stage_plan.gestures else "all"
    payload_plan = {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in asdict(stage_plan).items()}
    plan.add(Stage(tune_id, "tune", (), f"tune {c.display} on {stage_plan.task} users "
                   f"{','.join(users)} ({len(stage_plan.video_ids)} videos) [{subset}, "
                   f"{stage_plan.label_text}] seed {seed}",
                   {"encoder": c.entry.model_dump(), "dataset": c.dcfg.model_dump(),
                    "plan": payload_plan, "seed": seed, "tuning": c.encoder.mode,
                    "split_hash": stage_plan.split_hash, "rekey_from": []},
                   inputs=inputs, error=c.encoder.error))
    if c.videos.available and STAGE_VERSIONS["tune"] == LEGACY_TUNE_VERSION:
        # the key a cache written before tune keys left the cell out (valid only while the
        # tuning still computes what it computed then)
        legacy = legacy_tune_key(c.encoder.key, c.encoder.mode, seed, c.dataset.config(),
                                 asdict(tp), {v: c.videos(v) for v in tp.video_ids})
        known = plan.stages[tune_id].payload["rekey_from"]
        if legacy not in known:
            known.append(legacy)
    check_tuning_leak(plan.stages[tune_id].payload["plan"]["video_ids"], fp.fold.test,
                      f"{c.experiment}: {fp.name} seed {seed}")
    return tune_id


def _add_features(plan: Plan, c: _CellSpec) -> tuple[str | None, str, dict[str, str], str]:
    """The tune (if any) and extract stages of a cell: ``(tune id, encoder key, feature key
    per video, extract id)``. A combined entry gets its parts' stages (shared with the cells
    that use each part alone) and one that joins them (:mod:`gesturebench.stages.combine`)."""
    from gesturebench.keys import features_key, stage_key, tuned_encoder_key

    if c.entry.combine is not None:
        from gesturebench.stages.combine import add_combined_features

        return add_combined_features(plan, dataclasses.replace(c, texts=None), _add_features)
    fp, ex = c.fold_plan, c.extract
    dataset_cfg = c.dcfg.model_dump()
    error = c.encoder.error
    tune_id = None
    encoder_key = c.encoder.key
    if fp.tuning is not None:
        tune_id = _add_tune(plan, c)
        encoder_key = tuned_encoder_key(c.encoder.key, tune_id)
    videos = sorted(set(fp.fold.train) | set(fp.fold.test))
    features = {v: features_key(encoder_key, c.videos(v)["video"], ex.stride,
                                n_frames=c.videos(v)["n_frames"], precision=c.precision,
                                files=files_read(c.encoder, c.dataset, c.videos.available, v))
                for v in videos}
    extract_inputs: dict[str, Any] = {"features": features}
    texts_id = _texts_id(c, encoder_key)
    if texts_id is not None:  # only then: the keys of cells without texts stay as they were
        extract_inputs["texts"] = texts_id
    extract_id = stage_key("extract", extract_inputs)
    plan.add(Stage(extract_id, "extract", (tune_id,) if tune_id else (),
                   f"extract {c.display} on {fp.task} ({len(videos)} videos)"
                   + (f" for {fp.name}" if tune_id else "")
                   + (" + label texts" if texts_id else ""),
                   {"encoder": c.entry.model_dump(), "encoder_key": encoder_key, "tune": tune_id,
                    "dataset": dataset_cfg, "videos": videos, "features": features,
                    "extract": {**ex.model_dump(), "precision": c.precision},
                    "texts": None if texts_id is None else {**c.texts, "key": texts_id}},
                   inputs={**extract_inputs, "encoder": c.encoder.identity}, error=error))
    return tune_id, encoder_key, features, extract_id


def check_tuning_leak(tuned_on: Any, test: Any, where: str) -> None:
    """Refuse to serve a tuned encoder to a cell whose test videos it was tuned on: a shared
    tune stage is keyed by its data, so this is what proves that sharing leaks nothing."""
    leaked = sorted(set(tuned_on) & set(test))
    if leaked:
        raise GestureBenchError(f"{where}: its tuned encoder was tuned on {len(leaked)} of its "
                                f"test videos ({', '.join(leaked[:3])}"
                                f"{', ...' if len(leaked) > 3 else ''}); refusing to use it")


def _upstream_tunes(plan: Plan, stage_id: str) -> list[str]:
    """The tune stages a stage's features come from (a combination's parts' too): the score
    stage checks what they were tuned on against its test videos before it scores."""
    found: dict[str, None] = {}
    todo = [stage_id]
    while todo:
        stage = plan.stages[todo.pop()]
        if stage.kind == "tune":
            found[stage.id] = None
        todo.extend(stage.deps)
    return list(found)


def _add_cell(plan: Plan, c: _CellSpec) -> None:
    from gesturebench.keys import stage_key

    texts, texts_error = _label_texts_spec(c)
    c = dataclasses.replace(c, texts=texts, texts_error=texts_error)
    tune_id, encoder_key, features, extract_id = _add_features(plan, c)
    fp, seed, ex = c.fold_plan, c.seed, c.extract
    dataset_id = c.dataset.config()
    dataset_cfg = c.dcfg.model_dump()
    videos = sorted(set(fp.fold.train) | set(fp.fold.test))
    labelled = {v: [features[v], c.videos(v)["labels"]] for v in videos}
    fit_inputs: dict[str, Any] = {"head": c.head_identity, "dataset": dataset_id,
                                  "task": fp.task,
                                  "train": {v: labelled[v] for v in fp.fold.train},
                                  "unlabeled": c.dataset.unlabeled, "stride": ex.stride,
                                  "seed": seed}
    head_gestures = None if fp.head_gestures is None else list(fp.head_gestures)
    if head_gestures is not None:  # the labels the head may see (open vocabulary)
        fit_inputs["head_gestures"] = head_gestures
    texts_id = _texts_id(c, encoder_key)
    texts_ref = None if texts_id is None else {"key": texts_id,
                                               "label_text": c.texts["label_text"]}
    if texts_id is not None:
        fit_inputs["texts"] = texts_id
    if "classes" in c.scoring:  # the head's size; only when not the default
        fit_inputs["classes"] = c.scoring["classes"]
    head_capabilities = (registry("heads").get(c.head.name).capabilities
                         if c.head.name in registry("heads") else frozenset())
    reads_texts = HEAD_TEXTS in head_capabilities
    fit_id = stage_key("fit", fit_inputs)
    plan.add(Stage(fit_id, "fit", (extract_id,),
                   f"fit {c.head.name} on {c.display} features, {fp.name} seed {seed}",
                   {"head": c.head.model_dump(), "dataset": dataset_cfg, "task": fp.task,
                    "train": list(fp.fold.train),
                    "features": {v: features[v] for v in fp.fold.train},
                    "stride": ex.stride, "seed": seed, "head_gestures": head_gestures,
                    "label_texts": reads_texts, "texts": texts_ref,
                    "scoring": c.scoring,
                    "video_users": HEAD_USERS in head_capabilities}, inputs=fit_inputs,
                   error=c.head_identity.get("error") or c.texts_error))
    score_inputs = {"fit": fit_id, "test": {v: labelled[v] for v in fp.fold.test}}
    if c.scoring:  # only when not the defaults: the keys of other cells stay as they were
        score_inputs["scoring"] = c.scoring
    score_id = stage_key("score", score_inputs)
    plan.add(Stage(score_id, "score", (fit_id, extract_id), f"score {fp.name} ({c.display})",
                   {"dataset": dataset_cfg, "task": fp.task, "test": list(fp.fold.test),
                    "fit": fit_id, "head": c.head.model_dump(),
                    "features": {v: features[v] for v in fp.fold.test},
                    "stride": ex.stride, "head_gestures": head_gestures,
                    "label_texts": reads_texts, "texts": texts_ref, "scoring": c.scoring,
                    "tunes": _upstream_tunes(plan, extract_id)},
                   gpu=False, inputs=score_inputs))
    # the axes as the protocol resolved them (a gesture range as its ids), written back by it
    cell_axes = {k: list(v) if isinstance(v, tuple) else v for k, v in fp.axes.items()}
    condition = "/".join([c.protocol, c.display]
                         + [f"{k}={c.protocol_obj.axis_text(k, v)}"
                            for k, v in sorted(cell_axes.items())])
    doc = {"experiment": c.experiment, "table": c.table, "protocol": c.protocol,
           "encoder": c.entry.name, "encoder_label": c.encoder.label,
           "head": c.head.name, "dataset": c.dataset.name, "task": fp.task,
           "fold": fp.fold.name, "seed": seed, "axes": cell_axes, "condition": condition}
    name = f"{c.experiment}/{condition.split('/', 1)[1]}/{fp.task}/{fp.fold.name}/seed={seed}"
    upstream = {"tune": tune_id, "encoder": encoder_key, "extract": extract_id,
                "features": features, "fit": fit_id, "score": score_id,
                "tuning_mode": c.encoder.mode, "encoder_identity": c.encoder.identity}
    plan.cells.append(Cell(name, doc, score_id, upstream, fp))


def describe(plan: Plan, cache: Cache | None, device: str) -> dict[str, Any]:
    """Numbers for ``--dry-run``: stages per kind, cached per kind, GPU jobs, cells."""
    counts = plan.counts()
    cached = plan.cached(cache) if cache is not None and plan.data_available else None
    gpu_jobs = sum(1 for s in plan.stages.values() if s.gpu)
    return {"stages": {k: counts.get(k, 0) for k in KINDS},
            "cached": None if cached is None else {k: cached.get(k, 0) for k in KINDS},
            "gpu_jobs": gpu_jobs,
            "cells": [{"cell": c.name, "stages": {"tune": c.upstream["tune"],
                                                  "extract": c.upstream["extract"],
                                                  "fit": c.upstream["fit"], "score": c.score}}
                      for c in plan.cells],
            "key_inputs": {s.id: {"kind": s.kind, "label": s.label, "inputs": s.inputs,
                                  **({"error": s.error} if s.error else {})}
                           for s in plan.stages.values()},
            "shared_tune": shared_tune_stages(plan),
            "warnings": grid_warnings(plan),
            "data_available": plan.data_available, "device": device,
            "gesturebench": __version__, "notes": plan.notes}


def _tune_users(plan: Plan) -> dict[str, dict[tuple[str, str], list[Cell]]]:
    """tune stage id → (experiment, condition) → the cells it serves."""
    users: dict[str, dict[tuple[str, str], list[Cell]]] = {}
    for cell in plan.cells:
        tune = cell.upstream.get("tune")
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
