"""``gesturebench cache explain KEY``: what a stage key was computed from, and why it is or is
not in the cache.

Every computed stage leaves its key inputs beside the cache (``explain/``); a plan knows the
inputs of every stage it would run. Explaining a key that is not cached compares its inputs
with the closest cached stage of the same kind and names the inputs that differ, which is
usually the whole answer ("the weights file changed", "the head's epochs default moved").
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gesturebench.cache import Cache, canonical_json
from gesturebench.errors import GestureBenchError
from gesturebench.stages.specs import CACHE_KIND


def recorded(cache: Cache) -> list[dict[str, Any]]:
    """Every key-inputs record the cache holds."""
    root = cache.root / "explain"
    out = []
    for path in sorted(root.glob("*/*.json")) if root.is_dir() else []:
        try:
            doc = json.loads(path.read_bytes())
        except (OSError, ValueError):
            doc = None
        if not isinstance(doc, dict) or doc.get("key") != path.stem or "inputs" not in doc:
            # a damaged record explains nothing, but its key is still known (its file name)
            doc = {"key": path.stem, "damaged": str(path)}
        out.append(doc)
    return out


def find(records: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    matches = [r for r in records if str(r.get("key", "")).startswith(key)]
    if len(matches) > 1:
        raise GestureBenchError(f"key prefix {key!r} is ambiguous ({len(matches)} stages)")
    return matches[0] if matches else None


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Dotted paths where two input documents differ (leaves, or whole lists)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(sub)
            else:
                out.extend(differences(a[k], b[k], sub))
        return out
    return [] if canonical_json(a) == canonical_json(b) else [path or "(all)"]


def explain(cache: Cache, key: str, planned: list[dict[str, Any]] | None = None
            ) -> dict[str, Any]:
    """A description of ``key``: its kind, whether cached, its inputs and, when it is not
    cached, how its inputs differ from the closest cached stage of its kind."""
    if len(key) < 6:
        raise GestureBenchError(f"give at least 6 characters of the key, not {key!r}")
    records = recorded(cache)
    record = find(records, key) or (find(planned, key) if planned else None)
    if record is None:
        hint = "" if planned is not None else "; pass --suite SUITE to plan it"
        raise GestureBenchError(f"no stage {key!r} in the cache at {cache.root} or the plan"
                                f"{hint}")
    damaged = record.get("damaged")
    if damaged:  # the entry itself may well be cached: look in every kind
        record = (find(planned, key) if planned else None) or record
    if "kind" not in record:
        kinds = [k for k, ck in CACHE_KIND.items() if cache.exists(ck, record["key"])]
        raise GestureBenchError(
            f"the key-inputs record {damaged} is damaged (cache verify removes it); stage "
            f"{record['key'][:16]} is " + (f"cached ({kinds[0]})" if kinds else "not cached")
            + "; pass --suite SUITE to see its inputs from the plan")
    kind = record["kind"]
    cached = cache.exists(CACHE_KIND[kind], record["key"])
    out: dict[str, Any] = {"key": record["key"], "kind": kind, "label": record.get("label"),
                           "cached": cached, "inputs": record["inputs"]}
    if damaged:
        out["damaged_record"] = damaged
    if not cached:
        rivals = [r for r in records if r.get("kind") == kind and r["key"] != record["key"]
                  and "damaged" not in r
                  and cache.exists(CACHE_KIND[kind], r["key"])]
        if rivals:
            best = min(rivals, key=lambda r: len(differences(record["inputs"], r["inputs"])))
            out["closest_cached"] = {"key": best["key"], "label": best.get("label"),
                                     "differs_in": differences(record["inputs"],
                                                               best["inputs"])}
    return out


def planned_records(suite: Path, *, device: str | None = None) -> list[dict[str, Any]]:
    """The key inputs of every stage that ``suite`` plans."""
    from gesturebench.runner import plan_suite

    _, plan = plan_suite(suite, dry_run=True, device=device)
    return [{"key": s.id, "kind": s.kind, "label": s.label, "inputs": s.inputs}
            for s in plan.stages.values()]
