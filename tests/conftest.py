"""Session set-up shared by every test."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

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
    # Weights caches of their own: a test never finds (or writes) the user's downloads, so
    # what it expects of a missing tagged file holds on a machine that has them too.
    caches = tempfile.mkdtemp(prefix="gesturebench-test-caches-")
    _MADE.append(caches)
    os.environ["HF_HUB_CACHE"] = os.path.join(caches, "huggingface")
    os.environ["TORCH_HOME"] = os.path.join(caches, "torch")


def pytest_unconfigure(config: pytest.Config) -> None:
    for path in _MADE:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def pooled_jigsaws_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small synthetic JIGSAWS tree for tuning-pool tests: 4 users, Knot Tying and
    Suturing, and a Needle Passing that only tuning pools read (one per test module)."""
    from gesturebench import create_dataset

    base = tmp_path_factory.mktemp("pooled")
    create_dataset("synthetic", root=str(base / "JIGSAWS"), users=4,
                   tasks=["Knot_Tying", "Suturing"], extra_tasks=["Needle_Passing"], trials=1,
                   min_seconds=6, max_seconds=7, width=48, height=36,
                   cache_root=str(base / "cache"))
    return base / "JIGSAWS"


@pytest.fixture(scope="module")
def pooled_jigsaws(pooled_jigsaws_root: Path) -> Any:
    """That tree read back by the ``jigsaws`` loader, Knot Tying and Suturing only."""
    from gesturebench import create_dataset

    return create_dataset("jigsaws", root=str(pooled_jigsaws_root),
                          tasks=["Knot_Tying", "Suturing"],
                          cache_root=str(pooled_jigsaws_root.parent / "cache"))
