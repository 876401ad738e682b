"""``KEY=VALUE`` options of the commands (``--option``, ``--set``, ``--executor-option``, ...).

One parser for all of them, so that a malformed pair reads the same everywhere (argparse's one
line, exit 2) and a value means what it would mean in a suite file (``2`` an int, ``0.5`` a
float, ``true`` a bool, ``[a, b]`` a list: :func:`gesturebench.suite_yaml.parse_value`).
"""

from __future__ import annotations

import argparse
from typing import Any

from gesturebench.suite_yaml import parse_value

__all__ = ["add_pairs_option", "key_value"]


def key_value(text: str) -> tuple[str, Any]:
    """The argparse ``type`` of a ``KEY=VALUE`` option: ``(key, typed value)``."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), parse_value(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{key.strip()}={value}: {exc}") from None


def add_pairs_option(parser: argparse.ArgumentParser, flag: str, *, help: str,
                     dest: str | None = None) -> None:
    """A repeatable ``flag KEY=VALUE``; ``args.<dest>`` is a ``dict`` (the last value of a key
    given twice wins)."""
    extra = {"dest": dest} if dest else {}
    parser.add_argument(flag, action=_PairsAction, type=key_value, default={},
                        metavar="KEY=VALUE", help=help, **extra)


class _PairsAction(argparse.Action):
    """Collects the pairs of a repeated option into one dict (a fresh one per parse)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        key, value = values
        setattr(namespace, self.dest, {**(getattr(namespace, self.dest, None) or {}), key: value})
