"""Session set-up shared by every test."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

_MADE: list[str] = []


def pytest_configure(config: pytest.Config) -> None:
    """One bf16 self-test per session, in a folder of its own: tests move
    ``$GESTUREBENCH_CACHE`` per test, and the verdict (a property of the machine) must not
    follow it, nor land in the user's cache."""
    if not os.environ.get("GESTUREBENCH_MACHINE_DIR"):
        path = tempfile.mkdtemp(prefix="gesturebench-machine-")
        _MADE.append(path)
        os.environ["GESTUREBENCH_MACHINE_DIR"] = path


def pytest_unconfigure(config: pytest.Config) -> None:
    for path in _MADE:
        shutil.rmtree(path, ignore_errors=True)
