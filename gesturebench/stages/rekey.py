"""Tuned encoders cached before tune keys came from the tuning set alone: found and re-keyed.

A tune stage used to be keyed with the task and fold of the cell that asked for it
(:func:`gesturebench.keys.legacy_tune_key`); it is now keyed by what it learns from, so two
cells that tune on the same data share it. A cache written before that holds tuned encoders
under their old keys. Rather than tune again (hours per stage) or serve an entry under a key
it was not written for without a word, a run copies each such entry under its new key, after
checking that the entry was tuned on exactly the new stage's videos and label texts, and says
so, one line each. The copy's metadata names the old key (``rekeyed_from``). The features,
heads and scores made from an old tuned encoder are keyed through it, so they are recomputed
(minutes per cell, next to hours of tuning).
"""

from __future__ import annotations

import os
import shutil
from typing import Any

from gesturebench.cache import MANIFEST, Cache
from gesturebench.stages.specs import Plan, Stage, TuneSpec


def legacy_tunings(plan: Plan, cache: Cache) -> list[tuple[Stage, str]]:
    """``(stage, old key)`` for each planned tune stage missing from the cache that a cache
    entry under one of its previous keys can stand for."""
    out = []
    for stage in plan.stages.values():
        if not isinstance(stage.spec, TuneSpec) or cache.exists("tuned", stage.id):
            continue
        for old in stage.spec.rekey_from:
            if cache.exists("tuned", old) and _same_tuning(cache.meta("tuned", old),
                                                          stage.spec):
                out.append((stage, old))
                break
    return out


def _same_tuning(meta: dict[str, Any], spec: TuneSpec) -> bool:
    """Whether an old entry was tuned on the stage's videos with its label texts (what its
    metadata records); an entry that says otherwise is left alone and the stage runs."""
    return sorted(meta.get("video_ids") or ()) == sorted(spec.plan.video_ids) and \
        meta.get("label_text") == spec.plan.label_text


def rekey_tunings(plan: Plan, cache: Cache) -> list[str]:
    """Copy every re-keyable old tuned encoder under its new key; one line per entry."""
    lines = []
    for stage, old in legacy_tunings(plan, cache):
        source = cache.get("tuned", old)
        if source is None:  # damaged since: the stage runs
            continue
        meta = {k: v for k, v in cache.meta("tuned", old).items() if k != "held_out"}
        meta["rekeyed_from"] = old
        with cache.writer("tuned", stage.id, meta) as scratch:
            for path in sorted(source.rglob("*")):
                if path.is_file() and path.name != MANIFEST:
                    target = scratch / path.relative_to(source)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    try:
                        os.link(path, target)  # same file system: no copy of the weights
                    except OSError:
                        shutil.copy2(path, target)
        lines.append(f"re-keyed tuned encoder {old[:12]} -> {stage.id[:12]} ({stage.label}): "
                     "it was cached before tune stages were keyed by their tuning set alone")
    return lines


__all__ = ["legacy_tunings", "rekey_tunings"]
