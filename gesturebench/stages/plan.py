"""Suite → plan: the DAG of stages (tune → extract → fit → score) and the cells they serve.

Each stage's id is the content key of everything that determines its output, so identical
stages of different cells collapse into one (one untuned CLIP extraction serves every protocol
that uses untuned CLIP), and a stage whose id is in the cache is already done. Without the data
(``--dry-run`` on a machine that has none) the plan is built from the dataset's catalogue and
ids are derived from names only; such a plan can be counted but not executed.
"""

from __future__ import annotations

import fnmatch
import typing
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gesturebench import __version__
from gesturebench.cache import Cache, content_key, file_sha256
from gesturebench.device import resolve_precision
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Dataset, FoldPlan
from gesturebench.plugins import host, registry
from gesturebench.suite import (
    DatasetConfig,
    EncoderConfig,
    ExtractConfig,
    HeadConfig,
    Suite,
    encoder_entries,
    grid_points,
    parse_gestures,
)

StageKind = Literal["tune", "extract", "fit", "score"]
KINDS: tuple[StageKind, ...] = ("tune", "extract", "fit", "score")
#: Bump a stage's version when a code change changes what it produces (it keys the cache).
#: extract 2: resize_crop crops before it shrinks; fit 2: the fused MS-TCN kernels.
STAGE_VERSIONS = {"tune": 1, "extract": 2, "fit": 2, "score": 1}
CACHE_KIND = {"tune": "tuned", "extract": "extracted", "fit": "heads", "score": "scores"}
DEFAULT_LABELS = {"clip-vit-b16": "CLIP-ViT", "clip-rn50": "CLIP-ResNet50",
                  "bridge-prompt-vit-b16": "BP-ViT", "bridge-prompt-rn50": "BP-ResNet50",
                  "i3d-r50": "I3D", "resnet3d": "3DResNet"}


@dataclass
class Stage:
    id: str
    kind: StageKind
    deps: tuple[str, ...]
    label: str
    payload: dict[str, Any]
    gpu: bool = True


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


def format_axis(value: Any) -> str:
    """``('G1','G2','G3')`` → ``G1-G3``; ``None`` → ``none``."""
    if value is None:
        return "none"
    if isinstance(value, (list, tuple)):
        nums = [int(v[1:]) for v in value if isinstance(v, str) and v[1:].isdigit()]
        if len(nums) == len(value) and nums and nums == list(range(nums[0], nums[-1] + 1)):
            return f"G{nums[0]}-G{nums[-1]}" if len(nums) > 1 else f"G{nums[0]}"
        return "+".join(str(v) for v in value)
    return str(value)


def normalise_axes(point: dict[str, Any]) -> dict[str, Any]:
    out = dict(point)
    if "gestures" in out:
        g = parse_gestures(out["gestures"])
        out["gestures"] = list(g) if isinstance(g, tuple) else g
    return out


def encoder_identity(entry: EncoderConfig) -> dict[str, Any]:
    """What determines an untuned encoder's weights and features, without building it."""
    reg = registry("encoders")
    plugin = reg.get(entry.name).plugin
    options = entry.options
    ident: dict[str, Any] = {"name": entry.name, "options": options, "plugin": plugin,
                             "plugin_version": host().versions().get(plugin)}
    if entry.torchrun and entry.torchrun > 1:
        ident["torchrun"] = entry.torchrun
    weights = options.get("weights")
    if isinstance(weights, str) and Path(weights).expanduser().is_file():
        ident["weights_sha256"] = file_sha256(Path(weights).expanduser())
    return ident


def tuning_mode(entry: EncoderConfig) -> str:
    """Ask the encoder class; build the encoder only if the class cannot tell."""
    factory = registry("encoders").get(entry.name).resolve()
    ask = getattr(factory, "tuning_mode", None)
    if ask is None and not isinstance(factory, type):  # a function: ask the class it returns
        try:
            returned = typing.get_type_hints(factory).get("return")
        except Exception:
            returned = None
        ask = getattr(returned, "tuning_mode", None)
    mode = ask(entry.options) if callable(ask) else None
    if mode is None:
        from gesturebench import create_encoder

        try:
            mode = create_encoder(entry.name, **entry.options).spec.tuning
        except Exception:  # the extract stage will fail with this error, as a failed cell
            mode = "none"
    return mode


def open_dataset(cfg: DatasetConfig, *, allow_catalogue: bool) -> tuple[Dataset, bool]:
    """The dataset, or (for dry runs without data) its catalogue: folds and vocabularies."""
    reg = registry("datasets")
    options = cfg.options
    if cfg.tasks is not None:
        options["tasks"] = cfg.tasks
    missing = cfg.root is None or "${" in cfg.root or (
        cfg.root != "auto" and not Path(cfg.root).expanduser().exists())
    if missing and allow_catalogue:
        factory = reg.get(cfg.name).resolve()
        catalogue = getattr(factory, "catalogue", None)
        if catalogue is None:
            raise GestureBenchError(f"dataset {cfg.name!r} has no data at {cfg.root!r} and no "
                                    "catalogue to plan from")
        return catalogue(**options), False
    if cfg.root is None or "${" in (cfg.root or ""):
        raise GestureBenchError(f"dataset {cfg.name!r}: root is not set ({cfg.root!r})")
    if missing:
        raise GestureBenchError(f"dataset {cfg.name!r}: root {cfg.root} does not exist")
    return reg.create(cfg.name, root=cfg.root, **options), True


def build_plan(suite: Suite, *, allow_catalogue: bool = False, device: str = "cpu") -> Plan:
    """Expand every experiment × grid point × encoder × seed into cells and shared stages."""
    from gesturebench.data.video import video_fingerprint

    plan = Plan(suite, device=device)
    cfg = suite.config
    datasets: dict[str, tuple[Dataset, bool]] = {}
    fingerprints: dict[str, str] = {}

    def dataset_for(dcfg: DatasetConfig) -> tuple[Dataset, bool]:
        key = content_key(dcfg.model_dump())
        if key not in datasets:
            datasets[key] = open_dataset(dcfg, allow_catalogue=allow_catalogue)
        return datasets[key]

    def fingerprint(ds: Dataset, available: bool, vid: str) -> str:
        if not available:
            return f"name:{vid}"
        if vid not in fingerprints:
            fingerprints[vid] = video_fingerprint(ds.video(vid).path)
        return fingerprints[vid]

    for ei, exp in suite.experiments():
        dcfg = exp.dataset or cfg.dataset
        dataset, available = dataset_for(dcfg)
        plan.data_available &= available
        head: HeadConfig = exp.head or cfg.head
        extract: ExtractConfig = exp.extract or cfg.extract
        seeds = exp.seeds if exp.seeds is not None else cfg.seeds
        folds_spec = exp.folds if exp.folds is not None else cfg.folds
        folds = None if folds_spec == "all" else list(folds_spec)
        tasks = exp.tasks or list(dataset.tasks)
        for t in tasks:
            if t not in dataset.tasks:
                raise suite.error(("experiments", ei, "tasks"),
                                  f"task {t!r} is not in the dataset ({', '.join(dataset.tasks)})")
        protocol = registry("protocols").create(exp.protocol)
        entries = encoder_entries(exp)
        labels_used: Counter[str] = Counter()
        for entry in entries:
            labels_used[entry.label or entry.name] += 1
        for point in grid_points(exp):
            axes = normalise_axes(point)
            for ji, entry in enumerate(entries):
                display = entry.label or entry.name
                if labels_used[display] > 1:
                    display = f"{display}#{ji}"
                mode = tuning_mode(entry)
                tunes = mode != "none"
                ident = encoder_identity(entry)
                base_key = content_key({"encoder": ident})
                options = dict(point)
                if "tuning_users" in entry.options:  # an encoder may ask for the paper's leak
                    options.setdefault("tuning_users", entry.options["tuning_users"])
                try:
                    fold_plans = protocol.plan(dataset, tasks=tasks, folds=folds, tunes=tunes,
                                               options=options)
                except GestureBenchError as exc:
                    raise suite.error(("experiments", ei), str(exc)) from None
                if not fold_plans:
                    plan.notes.append(f"{exp.name}: no folds match {folds_spec!r}")
                for seed in seeds:
                    for fp in fold_plans:
                        _add_cell(plan, exp.name, exp.table, exp.protocol, entry, display, mode,
                                  ident, base_key, head, extract, dcfg, dataset, available, fp,
                                  seed, axes, fingerprint, resolve_precision(device,
                                                                             extract.precision))
    return plan


def _add_cell(plan: Plan, experiment: str, table: str | None, protocol: str,
              entry: EncoderConfig, display: str, mode: str, ident: dict[str, Any],
              base_key: str, head: HeadConfig, extract: ExtractConfig, dcfg: DatasetConfig,
              dataset: Dataset, available: bool, fp: FoldPlan, seed: int, axes: dict[str, Any],
              fingerprint: Any, precision: str) -> None:
    dataset_id = dataset.config()
    dataset_cfg = dcfg.model_dump()
    tune_id = None
    encoder_key = base_key
    if fp.tuning is not None:
        tp = fp.tuning
        tune_payload = {"encoder": entry.model_dump(), "dataset": dataset_cfg, "task": tp.task,
                        "video_ids": list(tp.video_ids), "gestures": tp.gestures,
                        "label_text": tp.label_text, "held_out": list(tp.held_out), "seed": seed,
                        "tuning": mode, "split_hash": tp.split_hash}
        tune_id = content_key({"kind": "tune", "v": STAGE_VERSIONS["tune"], "encoder": ident,
                               "dataset": dataset_id, "task": tp.task,
                               "videos": {v: fingerprint(dataset, available, v)
                                          for v in tp.video_ids},
                               "gestures": tp.gestures, "label_text": tp.label_text,
                               "seed": seed})
        plan.add(Stage(tune_id, "tune", (), f"tune {display} on {tp.task} "
                       f"[{format_axis(tp.gestures) if tp.gestures else 'all'}, "
                       f"{tp.label_text}] for {fp.name} seed {seed}",
                       tune_payload))
        encoder_key = content_key({"encoder": ident, "tuned": tune_id})
    videos = sorted(set(fp.fold.train) | set(fp.fold.test))
    features = {v: content_key({"encoder": encoder_key, "video": fingerprint(dataset, available, v),
                                "stride": extract.stride, "precision": precision,
                                "v": STAGE_VERSIONS["extract"]})
                for v in videos}
    extract_id = content_key({"kind": "extract", "features": features})
    plan.add(Stage(extract_id, "extract", (tune_id,) if tune_id else (),
                   f"extract {display} on {fp.task} ({len(videos)} videos)"
                   + (f" for {fp.name}" if tune_id else ""),
                   {"encoder": entry.model_dump(), "encoder_key": encoder_key, "tune": tune_id,
                    "dataset": dataset_cfg, "videos": videos, "features": features,
                    "extract": {**extract.model_dump(), "precision": precision}}))
    unlabeled = getattr(dataset, "unlabeled", "drop")
    fit_id = content_key({"kind": "fit", "v": STAGE_VERSIONS["fit"], "head": head.model_dump(),
                          "dataset": dataset_id, "task": fp.task,
                          "train": {v: features[v] for v in fp.fold.train},
                          "unlabeled": unlabeled, "stride": extract.stride, "seed": seed})
    plan.add(Stage(fit_id, "fit", (extract_id,),
                   f"fit {head.name} on {display} features, {fp.name} seed {seed}",
                   {"head": head.model_dump(), "dataset": dataset_cfg, "task": fp.task,
                    "train": list(fp.fold.train),
                    "features": {v: features[v] for v in fp.fold.train},
                    "stride": extract.stride, "seed": seed}))
    score_id = content_key({"kind": "score", "v": STAGE_VERSIONS["score"], "fit": fit_id,
                            "test": {v: features[v] for v in fp.fold.test}})
    plan.add(Stage(score_id, "score", (fit_id, extract_id), f"score {fp.name} ({display})",
                   {"dataset": dataset_cfg, "task": fp.task, "test": list(fp.fold.test),
                    "fit": fit_id, "head": head.model_dump(),
                    "features": {v: features[v] for v in fp.fold.test},
                    "stride": extract.stride}, gpu=False))
    cell_axes = dict(axes)
    cell_axes.update({k: v for k, v in fp.axes.items() if k == "source_task"})
    if "gestures" in cell_axes and isinstance(cell_axes["gestures"], tuple):
        cell_axes["gestures"] = list(cell_axes["gestures"])
    condition = "/".join([protocol, display] + [f"{k}={format_axis(v)}"
                                                for k, v in sorted(cell_axes.items())])
    doc = {"experiment": experiment, "table": table, "protocol": protocol,
           "encoder": entry.name, "encoder_label": entry.label or DEFAULT_LABELS.get(entry.name),
           "head": head.name, "dataset": dataset.name, "task": fp.task, "fold": fp.fold.name,
           "seed": seed, "axes": cell_axes, "condition": condition}
    name = f"{experiment}/{condition.split('/', 1)[1]}/{fp.task}/{fp.fold.name}/seed={seed}"
    upstream = {"tune": tune_id, "encoder": encoder_key, "extract": extract_id,
                "features": features, "fit": fit_id, "score": score_id,
                "tuning_mode": mode, "encoder_identity": ident}
    plan.cells.append(Cell(name, doc, score_id, upstream, fp))


def describe(plan: Plan, cache: Cache | None, device: str) -> dict[str, Any]:
    """Numbers for ``--dry-run``: stages per kind, cached per kind, GPU jobs, cells."""
    counts = plan.counts()
    cached = plan.cached(cache) if cache is not None and plan.data_available else None
    gpu_jobs = sum(1 for s in plan.stages.values() if s.gpu)
    return {"stages": {k: counts.get(k, 0) for k in KINDS},
            "cached": None if cached is None else {k: cached.get(k, 0) for k in KINDS},
            "gpu_jobs": gpu_jobs, "cells": [c.name for c in plan.cells],
            "data_available": plan.data_available, "device": device,
            "gesturebench": __version__, "notes": plan.notes}
