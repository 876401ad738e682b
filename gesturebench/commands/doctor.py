"""``gesturebench doctor [--json] [--recheck]``: what this machine is, and the precision that
``precision: auto`` picks here for each kind of work, with the bf16 self-test's reasons."""

from __future__ import annotations

import argparse
import json
from typing import Any

from rich.table import Table

from gesturebench.console import make_console


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="this machine: devices, and the precision auto picks "
                                      "for each kind of work (bf16 self-test)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--recheck", action="store_true",
                   help="run the bf16 self-test again instead of reading its cached verdict")
    p.add_argument("--device", default="auto", help="auto, cpu or cuda[:N] (default auto)")
    p.set_defaults(func=run)


def machine_report(device: str = "auto", recheck: bool = False) -> dict[str, Any]:
    """The machine, its devices, and per kind of work: fast, correct, and what auto picks."""
    from gesturebench import bf16check
    from gesturebench.device import bf16_correct, bf16_supported, resolve_device, resolve_precision

    dev = resolve_device(device)
    if recheck:
        bf16check.forget()
        bf16check.selftest_record(recheck=True)
    identity = bf16check.machine_identity()
    works = {}
    for work, meaning in bf16check.WORKS.items():
        verdict = bf16_correct(dev, work)
        works[work] = {"meaning": meaning, "bf16_fast": bf16_supported(dev),
                       "bf16_correct": verdict.ok, "reason": verdict.reason or None,
                       "auto": resolve_precision(dev, "auto", work)}
    record: dict[str, Any] = {}
    if dev.split(":", 1)[0] == "cpu":
        record = bf16check.selftest_record()
    flags = set(identity["flags"])
    return {"device": dev, "cpu": identity["cpu"], "torch": identity["torch"],
            "cpu_capability": identity["capability"],
            "bf16_flags": sorted(flags & {"avx512_bf16", "amx_bf16", "amx_tile"}),
            "precision": works,
            "selftest": {"path": record.get("path"), "checked": record.get("checked"),
                         "seconds": record.get("seconds"), "checks": record.get("checks")}
            if record else None}


def run(args: argparse.Namespace) -> int:
    report = machine_report(args.device, args.recheck)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    console = make_console(highlight=False)
    console.print(f"device {report['device']}; CPU {report['cpu']} "
                  f"({report['cpu_capability']}; bf16 flags: "
                  f"{', '.join(report['bf16_flags']) or 'none'}); torch {report['torch']}",
                  markup=False)
    table = Table(title="precision: auto picks")
    for column in ("work", "auto", "bf16 fast", "bf16 correct", "why not"):
        table.add_column(column)
    for work, row in report["precision"].items():
        table.add_row(work, row["auto"], "yes" if row["bf16_fast"] else "no",
                      "yes" if row["bf16_correct"] else "no", row["reason"] or "")
    console.print(table)
    test = report["selftest"]
    if test:
        console.print(f"bf16 self-test: {test['path']} (checked {test['checked']}, "
                      f"{test['seconds']} s; `doctor --recheck` runs it again)", markup=False)
    return 0
