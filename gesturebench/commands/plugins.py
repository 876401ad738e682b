"""``gesturebench plugins [--json | --markdown]``: what is installed, what is broken, what it
provides, with each option's type, default and description. ``--markdown`` writes the
reference page of the built-in plugins (``docs/plugins.md`` is that page)."""

from __future__ import annotations

import argparse
import json

from rich.markup import escape
from rich.table import Table

from gesturebench.capabilities import markdown_table
from gesturebench.console import make_console
from gesturebench.plugins import KINDS, builtin_plugins, host

#: where the generated reference of the built-in plugins lives in the repository
REFERENCE = "docs/plugins.md"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list plugins and what they register")
    form = p.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="machine-readable output")
    form.add_argument("--markdown", action="store_true",
                      help=f"the reference page of the built-in plugins ({REFERENCE})")
    p.add_argument("--lazy", action="store_true",
                   help="do not import the factories (faster; broken factories go unnoticed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.markdown:
        print(reference_markdown(), end="")
        return 0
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


def reference_markdown() -> str:
    """The built-in plugins' reference page: every entry of every kind, with its options
    (type, default, description) read from the code, so the page cannot drift from it."""
    doc = host().describe(check=False)
    builtin = builtin_plugins()
    lines = ["# Built-in plugins", "",
             "What the built-in plugins register, read from their registrations and options "
             "models. Generated:", "`gesturebench plugins --markdown > docs/plugins.md` "
             "(a test fails when this page is stale).", "",
             "## Capabilities", "",
             "What a registration may declare in `capabilities=` (`register()` rejects any "
             "other name, and a name meant for another kind):", "", markdown_table()]
    needs = {p["name"]: p["needs"] for p in doc["plugins"] if p["name"] in builtin}
    lines += ["## Dependencies", "",
              "Plugins whose code imports another plugin's declare it (`needs=`); disabling "
              "that one disables them too:", ""]
    lines += [f"- `{name}` needs {', '.join(f'`{n}`' for n in needs[name])}"
              for name in sorted(needs) if needs[name]]
    lines.append("")
    for kind in KINDS:
        rows = [e for e in doc[kind] if e["plugin"] in builtin]
        if not rows:
            continue
        lines += [f"## {kind.capitalize()}", ""]
        for e in rows:
            lines += [f"### `{e['name']}`", ""]
            facts = [f"plugin `{e['plugin']}`"]
            if e.get("label"):
                facts.append(f"label {e['label']}")
            if e.get("family"):
                facts.append(f"family `{e['family']}`")
            if kind == "encoders":
                facts.append(f"tuning `{e.get('tuning')}`")
            if e.get("capabilities"):
                facts.append("capabilities " + ", ".join(f"`{c}`" for c in e["capabilities"]))
            if e.get("needs"):
                facts.append("needs plugin " + ", ".join(f"`{n}`" for n in e["needs"]))
            lines += [f"{e['summary'] or '(no summary)'}", "", "; ".join(facts) + ".", ""]
            fields = e.get("option_fields") or []
            if not fields:
                lines += ["No declared options.", ""]
                continue
            lines += ["| option | type | default | description |", "|---|---|---|---|"]
            for f in fields:
                default = "required" if f["required"] else f"`{json.dumps(f['default'])}`"
                lines.append(f"| `{f['name']}` | `{_cell(f['type'])}` | {_cell(default)} | "
                             f"{_cell(f['description'])} |")
            lines.append("")
    return "\n".join(lines)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")
