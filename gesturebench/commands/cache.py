"""``gesturebench cache ls|verify|gc``: look after the content-addressed store."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from rich.console import Console
from rich.table import Table

from gesturebench.cache import MANIFEST, RESERVED, Cache, verify_cache


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cache", help="list, verify or clean the artifact cache")
    p.add_argument("action", choices=("ls", "verify", "gc"))
    p.add_argument("--cache", type=Path, help="cache directory")
    p.set_defaults(func=run)


def _entries(cache: Cache) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    if not cache.root.exists():
        return out
    for kind_dir in sorted(p for p in cache.root.iterdir() if p.is_dir()):
        if kind_dir.name in RESERVED:
            continue
        for manifest in sorted(kind_dir.glob(f"*/*/{MANIFEST}")):
            out.append((kind_dir.name, manifest.parent))
    return out


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def run(args: argparse.Namespace) -> int:
    cache = Cache(args.cache)
    console = Console()
    entries = _entries(cache)
    if args.action == "ls":
        table = Table(title=str(cache.root))
        for col in ("kind", "entries", "MB"):
            table.add_column(col, justify="right" if col != "kind" else "left")
        kinds: dict[str, list[Path]] = {}
        for kind, path in entries:
            kinds.setdefault(kind, []).append(path)
        for kind, paths in kinds.items():
            table.add_row(kind, str(len(paths)), f"{sum(map(_size, paths)) / 1e6:.1f}")
        console.print(table)
        return 0
    if args.action == "verify":
        report = verify_cache(cache)
        for d in report.damaged + report.damaged_checkpoints:
            console.print(f"damaged {d.kind} {d.key[:16]}: {d.reason}; removed ({d.path})",
                          markup=False, highlight=False)
        for d in report.dependents:
            console.print(f"removed {d.kind} {d.key[:16]}: {d.reason}", markup=False,
                          highlight=False)
        ok = report.entries - len(report.damaged) - len(report.dependents)
        console.print(f"{ok} of {report.entries} entries ok; {len(report.damaged)} damaged "
                      f"entries removed, with {len(report.dependents)} made from them; "
                      f"{report.checkpoints - len(report.damaged_checkpoints)} of "
                      f"{report.checkpoints} tuning checkpoints ok"
                      + (f", {len(report.damaged_checkpoints)} damaged removed"
                         if report.damaged_checkpoints else "")
                      + ("; the next run recomputes what was removed" if report.removed else ""),
                      markup=False, highlight=False)
        return 0
    # gc: scratch directories of interrupted writes
    removed = 0
    tmp = cache.root / "tmp"
    if tmp.exists():
        for p in tmp.iterdir():
            shutil.rmtree(p, ignore_errors=True)
            removed += 1
    console.print(f"removed {removed} unfinished scratch entries")
    return 0
