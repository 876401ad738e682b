"""The ``gesturebench`` command: argument parsing, one-line errors, exit codes.

Exit codes: 0 ok, 1 some cells failed or an internal error (a bug), 2 bad input or usage (a
file, an option, a name, a permission, a missing package). Every error prints one line that
says what happened and where; an unexpected one also names the plugin and the log file that
holds its traceback. ``--debug`` prints the traceback as well (also for stages, which read it
from ``$GESTUREBENCH_DEBUG``) and never changes the exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from gesturebench import __version__, faults
from gesturebench.commands import COMMAND_MODULES
from gesturebench.console import make_console
from gesturebench.errors import GestureBenchError, GestureBenchWarning

err_console = make_console(stderr=True, highlight=False, soft_wrap=True)


_DESCRIPTION = ("Benchmark surgical gesture recognition: run a suite of encoders, heads and "
                "protocols,\nthen build its tables with `gesturebench report`.")
_EPILOG = ("exit codes: 0 ok; 1 some cells failed, or a bug (its log is named); 2 bad input or "
           "usage.\nStart with: gesturebench run suites/demo.yaml")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        err_console.print(f"{self.prog}: error: {message}{_choice_hint(message)}", markup=False)
        raise SystemExit(2)


def _choice_hint(message: str) -> str:
    """"did you mean" for argparse's ``invalid choice: 'tex' (choose from ...)``."""
    from gesturebench.plugins import did_you_mean

    match = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)$", message)
    if match is None:
        return ""
    return did_you_mean(match.group(1), re.findall(r"'([^']*)'", match.group(2)))


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next((dict(a.choices) for a in parser._actions
                 if isinstance(a, argparse._SubParsersAction)), {})


def _command_parser(parser: argparse.ArgumentParser, raw: Sequence[str]
                    ) -> argparse.ArgumentParser:
    """The (sub)command parser that ``raw`` selects (``data synth``'s for ``data synth ...``)."""
    current = parser
    for token in raw:
        current = _subcommands(current).get(token, current)
    return current


def _option_hint(parser: argparse.ArgumentParser, extra: Sequence[str]) -> str:
    """"did you mean" for the first unknown option that is close to one of ``parser``'s."""
    from gesturebench.plugins import did_you_mean

    options = [o for a in parser._actions for o in a.option_strings]
    for token in extra:
        if token.startswith("-") and (hint := did_you_mean(token.split("=", 1)[0], options)):
            return hint
    return ""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gesturebench", description=_DESCRIPTION, epilog=_EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gesturebench {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"gesturebench.commands.{name}").add_parser(sub)
    pending = list(sub.choices.values())  # `gesturebench run ... --debug` works too,
    while pending:                         # and `gesturebench data synth ... --debug`
        command = pending.pop()
        pending.extend(_subcommands(command).values())
        with contextlib.suppress(argparse.ArgumentError):
            command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                 help="show tracebacks on errors")
    return parser


@contextlib.contextmanager
def _session(debug: bool) -> Iterator[None]:
    """``$GESTUREBENCH_DEBUG`` for the stages, and our warnings as one ``warning:`` line."""
    old_env = os.environ.get(faults.DEBUG_ENV)
    old_show = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: object = None, line: str | None = None) -> None:
        if issubclass(category, GestureBenchWarning):
            err_console.print(f"warning: {message}", markup=False, highlight=False)
        else:
            old_show(message, category, filename, lineno, file, line)  # type: ignore[arg-type]

    if debug:
        os.environ[faults.DEBUG_ENV] = "1"
    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = old_show
        if debug:
            if old_env is None:
                os.environ.pop(faults.DEBUG_ENV, None)
            else:
                os.environ[faults.DEBUG_ENV] = old_env


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM ends a command the way Ctrl-C does (the main thread only can catch it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, faults.raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _default_cache(root: Path | None) -> Iterator[None]:
    """``--cache`` is the default cache for the command's duration (``$GESTUREBENCH_CACHE``,
    inherited by worker processes), so what a dataset derives (frame counts,
    :meth:`~gesturebench.interfaces.Dataset.derived_dir`) lands in the cache the run uses."""
    from gesturebench.cache import CACHE_ENV

    if root is None:
        yield
        return
    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(Path(root).expanduser().resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = old


def report_error(exc: BaseException, *, debug: bool, command: str | None = None) -> int:
    """Print ``exc`` as one line (after its traceback with ``debug``); return the exit code:
    2 for bad input or the user's environment, 1 for an internal error."""
    code = 2 if faults.is_user_error(exc) else 1
    if debug:
        err_console.print(faults.traceback_text(exc).rstrip(), markup=False, highlight=False)
    if isinstance(exc, GestureBenchError):
        err_console.print(f"error: {exc}", markup=False, highlight=False)
        return code
    faults.log_exception(exc, header={"command": command or "?"})
    if code == 2 and isinstance(exc, OSError) and faults.blame(exc)[0] is None:
        # the machine's (a full disk, a missing folder), not a bug: what, and which file
        line = f"{faults.message(exc)}; log: {faults.log_of(exc)}" if faults.log_of(exc) \
            else faults.message(exc)
    else:
        line = faults.one_line(exc)
    if faults.log_of(exc) is None:
        line += "; no log (no writable log folder)"
    if code == 1:
        err_console.print(f"internal error: {line}; this is a bug: please report it with the "
                          "log", markup=False, highlight=False)
    else:
        err_console.print(f"error: {line}", markup=False, highlight=False)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    # third-party libraries' deprecation chatter is not the user's business
    warnings.filterwarnings("ignore", category=FutureWarning)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    warnings.filterwarnings("always", category=GestureBenchWarning)  # each run says it again
    raw = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in raw
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(raw)
        if extra:
            leaf = _command_parser(parser, raw)
            leaf.error(f"unrecognized arguments: {' '.join(extra)}{_option_hint(leaf, extra)}")
    except SystemExit:
        raise
    except Exception as exc:  # a command module or plugin that breaks the parser itself
        return report_error(exc, debug=debug)
    debug = bool(getattr(args, "debug", False))
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    cache = getattr(args, "cache", None)  # the commands that take --cache
    with _session(debug), _sigterm_as_interrupt(), \
            _default_cache(cache if isinstance(cache, Path) else None):
        try:
            return int(args.func(args) or 0)
        except KeyboardInterrupt as exc:
            terminated = isinstance(exc, faults.Terminated)
            err_console.print("interrupted (SIGTERM)" if terminated else "interrupted",
                              markup=False)
            return 128 + (signal.SIGTERM if terminated else signal.SIGINT)
        except BrokenPipeError:  # `gesturebench ... | head`: the reader has had enough
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        except SystemExit as exc:  # plugin code that exits must not pass for a finished command
            if isinstance(exc.__context__, BrokenPipeError):  # rich's own answer to `| head`
                return 0
            failure = RuntimeError(f"sys.exit({exc.code!r}) called while running "
                                   f"`{args.command}`")
            return report_error(failure.with_traceback(exc.__traceback__), debug=debug,
                                command=args.command)
        except Exception as exc:
            return report_error(exc, debug=debug, command=args.command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
