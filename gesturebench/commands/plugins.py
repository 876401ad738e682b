"""``gesturebench plugins [--json]``: what is installed, what is broken, what it provides."""

from __future__ import annotations

import argparse
import json

from rich.markup import escape
from rich.table import Table

from gesturebench.console import make_console
from gesturebench.plugins import KINDS, host


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list plugins and what they register")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--lazy", action="store_true",
                   help="do not import the factories (faster; broken factories go unnoticed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    doc = host().describe(check=not args.lazy)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    console = make_console()
    table = Table(title="plugins")
    for col in ("plugin", "version", "status"):
        table.add_column(col)
    for p in doc["plugins"]:
        status = (f"[red]broken: {escape(p['error'])}[/red]" if p["error"] else
                  f"[yellow]{escape(p['problem'])}[/yellow]" if p.get("problem") else
                  "[green]ok[/green]")
        table.add_row(p["name"], p["version"] or "-", status)
    console.print(table)
    for kind in KINDS:
        if not doc[kind]:
            continue
        t = Table(title=kind)
        for col in ("name", "plugin", "summary"):
            t.add_column(col)
        for e in doc[kind]:
            t.add_row(e["name"], e["plugin"], e["summary"])
        console.print(t)
    return 0
