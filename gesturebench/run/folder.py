"""The run folder's two rules: one run writes into it at a time, and a folder that holds
something else than a run is never written into.

Two runs into one ``--out`` would each rewrite the manifest and the result files, and the
report would mix their cells without a word; a folder of other files would get results
scattered among them. Both are refused, in one line, before any work.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from pathlib import Path

from gesturebench.errors import GestureBenchError, GestureBenchWarning
from gesturebench.results import MANIFEST, RESULTS_DIR
from gesturebench.run.segmentations import PREDICTIONS_DIR
from gesturebench.stages.guard import LOGS_DIR

#: held by the run that writes into the folder (the kernel drops it if that run dies)
RUN_LOCK = ".gesturebench-run.lock"
#: what a run writes at the top of its folder
RUN_ENTRIES = frozenset({MANIFEST, RESULTS_DIR, PREDICTIONS_DIR, LOGS_DIR, RUN_LOCK})

__all__ = ["RUN_ENTRIES", "RUN_LOCK", "check_run_folder", "run_folder_lock"]


def check_run_folder(run_dir: Path) -> None:
    """Refuse an ``--out`` folder that holds files and is no run's (no manifest, and an
    entry a run never writes): its files are the user's, not ours to mix results into."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or (run_dir / MANIFEST).exists():
        return
    try:
        foreign = sorted(p.name for p in run_dir.iterdir() if p.name not in RUN_ENTRIES)
    except OSError:
        return  # the writability check says why
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise GestureBenchError(f"{run_dir}: holds {shown} and is not a run folder (no "
                                f"{MANIFEST}); give a new or empty --out")


@contextlib.contextmanager
def run_folder_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``run_dir``'s run lock for the run; a second run into it is refused at once."""
    from filelock import FileLock, Timeout

    lock = FileLock(Path(run_dir) / RUN_LOCK, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise GestureBenchError(f"{run_dir}: another gesturebench run is writing into this "
                                "folder now; wait for it to end, or give another --out") from None
    except OSError as exc:  # a filesystem without locks (some network mounts)
        warnings.warn(f"{run_dir}: cannot lock the run folder ({exc.strerror}); two runs into "
                      "it at once would mix their results", GestureBenchWarning, stacklevel=3)
        yield
        return
    try:
        yield
    finally:
        lock.release()
