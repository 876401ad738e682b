"""Resume checkpoints of torch state (a tuning run's model, optimiser, scheduler and step).

Why in the core: every plugin that tunes saves and resumes the same way, and each copy is one
more place where a damaged file could be served. A checkpoint is ``torch.save`` of a dict,
written by :func:`gesturebench.cache.write_checkpoint` (atomic, checksummed, the previous
one kept) and read back with ``weights_only=True``. A file that fails its checksum, does not
load, or lacks a key the run needs is damaged: it is removed with a warning and the previous
checkpoint is tried, else the run starts from scratch. It is never resumed from.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from gesturebench.cache import load_checkpoint, write_checkpoint

__all__ = ["load_torch_checkpoint", "save_torch_checkpoint"]


def save_torch_checkpoint(path: Path, state: Mapping[str, Any]) -> None:
    """Write ``state`` (tensors, numbers, strings, lists and dicts of them) at ``path``."""
    import torch

    buf = io.BytesIO()
    torch.save(dict(state), buf)
    write_checkpoint(Path(path), buf.getbuffer())


def load_torch_checkpoint(path: Path, required: Iterable[str], *,
                          check: Callable[[dict[str, Any]], None] | None = None
                          ) -> dict[str, Any] | None:
    """The newest good checkpoint at ``path`` holding every key of ``required``; ``None`` when
    there is none (start from scratch). ``check(state)`` may raise
    :class:`gesturebench.errors.GestureBenchError` for a checkpoint of another run, which is
    raised, not skipped."""
    import torch

    needed = frozenset(required)

    def read(data: bytes) -> dict[str, Any]:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        if not isinstance(state, dict) or not needed <= set(state):
            raise ValueError("not a tuning checkpoint")
        if check is not None:
            check(state)
        return state

    return load_checkpoint(Path(path), read)
