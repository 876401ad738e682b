"""``gesturebench cache ls|verify|gc``: look after the content-addressed store."""

from __future__ import annotations

import argparse
import functools
import os
from pathlib import Path

from rich.console import Console
from rich.table import Table

from gesturebench.cache import MANIFEST, RESERVED, Cache, collect_scratch, verify_cache
from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cache", help="list, verify, clean or explain the artifact cache")
    p.add_argument("action", choices=("ls", "verify", "gc", "explain"))
    p.add_argument("key", nargs="?", help="explain: a stage key (or its first characters)")
    p.add_argument("--suite", type=Path, help="explain: plan this suite to find the key")
    p.add_argument("--json", action="store_true", help="explain: print JSON")
    p.add_argument("--cache", type=Path, help="cache directory")
    p.set_defaults(func=run)


def _entries(cache: Cache) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    if not cache.root.exists():
        return out
    for kind_dir in sorted(cache.root.iterdir()):
        if kind_dir.name in RESERVED:
            continue
        if kind_dir.is_symlink() and not kind_dir.exists():
            out.append((kind_dir.name, kind_dir))  # listed as the dangling link it is
            continue
        if not kind_dir.is_dir():
            continue
        for manifest in sorted(kind_dir.glob(f"*/*/{MANIFEST}")):
            out.append((kind_dir.name, manifest.parent))
    return out


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _explain(cache: Cache, args: argparse.Namespace, console: Console) -> int:
    import json

    from gesturebench.run.explain import explain, planned_records

    if not args.key:
        raise GestureBenchError("cache explain needs a KEY (from run --dry-run --json)")
    planned = planned_records(args.suite) if args.suite else None
    info = explain(cache, args.key, planned)
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
        return 0
    state = "cached" if info["cached"] else "not cached"
    console.print(f"{info['kind']} {info['key']} ({state}): {info['label']}", markup=False,
                  highlight=False)
    console.print_json(json.dumps(info["inputs"], sort_keys=True))
    closest = info.get("closest_cached")
    if closest:
        console.print(f"closest cached {info['kind']}: {closest['key'][:16]} "
                      f"({closest['label']}); inputs that differ: "
                      f"{', '.join(closest['differs_in']) or 'none'}", markup=False,
                      highlight=False)
    return 0


def run(args: argparse.Namespace) -> int:
    cache = Cache(args.cache)
    if cache.root.is_symlink() and not cache.root.exists():
        raise GestureBenchError(f"cache {cache.root} is a dangling symbolic link (to "
                                f"{os.readlink(cache.root)})")
    if cache.root.exists() and not cache.root.is_dir():
        raise GestureBenchError(f"cache {cache.root} is not a folder")
    console = make_console()
    if args.action == "explain":
        return _explain(cache, args, console)
    if args.key is not None:
        raise GestureBenchError(f"cache {args.action} takes no key")
    for flag, given in (("--json", args.json), ("--suite", args.suite is not None)):
        if given:
            raise GestureBenchError(f"{flag} goes with cache explain, not cache {args.action}")
    if args.action == "ls":
        entries = _entries(cache)
        table = Table(title=str(cache.root))
        for col in ("kind", "entries", "MB"):
            table.add_column(col, justify="right" if col != "kind" else "left")
        kinds: dict[str, list[Path]] = {}
        dangling = []
        for kind, path in entries:
            if path.is_symlink() and not path.exists():
                dangling.append(path)
                continue
            kinds.setdefault(kind, []).append(path)
        for kind, paths in kinds.items():
            table.add_row(kind, str(len(paths)), f"{sum(map(_size, paths)) / 1e6:.1f}")
        console.print(table)
        for path in dangling:
            console.print(f"warning: {path} is a dangling symbolic link (to "
                          f"{os.readlink(path)}); its entries are not listed", markup=False,
                          highlight=False, soft_wrap=True)
        return 0
    if args.action == "verify":
        report = verify_cache(cache)
        say = functools.partial(console.print, markup=False, highlight=False, soft_wrap=True)
        for d in report.damaged + report.damaged_checkpoints:
            say(f"damaged {d.kind} {d.key[:16]}: {d.reason}; removed ({d.path})")
        for d in report.dependents:
            say(f"removed {d.kind} {d.key[:16]}: {d.reason}")
        for d in report.damaged_records:
            say(f"damaged {d.kind} {d.key[:16]}: {d.reason}; removed ({d.path})")
        for d in report.unscanned:
            say(f"warning: {d.path} is {d.reason}; nothing in it or made from it was "
                "removed")
        ok = report.entries - len(report.damaged) - len(report.dependents)
        line = (f"{ok} of {report.entries} entries ok; {len(report.damaged)} damaged entries "
                f"removed, with {len(report.dependents)} made from them")
        if report.checkpoints:
            line += (f"; {report.checkpoints - len(report.damaged_checkpoints)} of "
                     f"{report.checkpoints} tuning checkpoints ok")
        if report.removed:
            line += "; the next run recomputes what was removed"
        say(line)
        return 1 if report.removed else 0  # a script sees that the cache was damaged
    # gc: scratch directories of interrupted writes (never those of a write in progress)
    removed, busy = collect_scratch(cache)
    console.print(f"removed {removed} unfinished scratch entries"
                  + (f"; {busy} in use by a running process, left alone" if busy else ""))
    return 0
