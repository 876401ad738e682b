"""Consoles that suit where their output goes.

Why: rich lays output out for an 80-column terminal when it is not writing to one, so a plan
or table piped into a file was wrapped mid-word and could not be grepped. A terminal keeps
rich's layout; a pipe or file gets every line whole (tables at their natural width, no colour).
"""

from __future__ import annotations

from typing import Any

from rich.console import Console

#: the width of a console that does not write to a terminal: wide enough never to wrap
PIPE_WIDTH = 100_000


def make_console(*, stderr: bool = False, **options: Any) -> Console:
    """A rich ``Console`` on stdout (or stderr) that never wraps off a terminal."""
    console = Console(stderr=stderr, **options)
    if console.is_terminal:
        return console
    return Console(stderr=stderr, **{**options, "width": PIPE_WIDTH, "soft_wrap": True})
