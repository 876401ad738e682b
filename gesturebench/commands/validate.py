"""``gesturebench validate SUITE``: schema and every plugin name, exit 0 or 2."""

from __future__ import annotations

import argparse

from gesturebench.console import make_console
from gesturebench.suite import load_suite


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check a suite file without running it")
    p.add_argument("suite", help="suite YAML file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite, strict_env=False)
    console = make_console(highlight=False)
    n = len(suite.config.experiments)
    console.print(f"{args.suite}: ok ({n} experiment{'s' if n != 1 else ''})", markup=False)
    for var, line in suite.unresolved_env:
        console.print(f"note: ${{{var}}} is not set ({args.suite}:{line}); "
                      "`run` will need it", markup=False)
    return 0
