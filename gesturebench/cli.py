"""The ``gesturebench`` command: argument parsing, one-line errors, exit codes.

Exit codes: 0 ok, 1 some cells failed, 2 bad input or usage. Errors print one line; ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence

from rich.console import Console

from gesturebench import __version__
from gesturebench.commands import COMMAND_MODULES
from gesturebench.errors import GestureBenchError

err_console = Console(stderr=True, highlight=False, soft_wrap=True)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        err_console.print(f"{self.prog}: error: {message}", markup=False)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gesturebench", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"gesturebench {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"gesturebench.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"gesturebench.commands.{name}":
                continue  # not built yet
            raise
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # third-party libraries' deprecation chatter is not the user's business
    warnings.filterwarnings("ignore", category=FutureWarning)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GestureBenchError as exc:
        if args.debug:
            raise
        err_console.print(f"error: {exc}", markup=False)
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted", markup=False)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
