"""Fingerprints of a plugin's installed code, so that a changed plugin re-keys its stages.

However a plugin was installed, its key covers the exact files that Python imports:

- a regular install (``pip install .``, a wheel, ``pip install --target``): the sha256 that
  the distribution's ``RECORD`` lists for every file of the package. pip writes them at
  install time, so reading them is cheap and a reinstall at the *same version* with changed
  code still moves the key: a version bump is never needed for correctness;
- an editable install or a source tree on ``sys.path`` (no ``RECORD`` lists the files): every
  file of the package but Python's bytecode caches (its ``.py`` files, and the C source or
  data files it reads, as ``RECORD`` lists those too), hashed, re-read only when a file's
  size or mtime changes.

A file edited by hand inside ``site-packages`` after installing keeps its ``RECORD`` hash;
reinstall instead (``pip`` rewrites ``RECORD``).
"""

from __future__ import annotations

import hashlib
import importlib.util
from importlib import metadata
from pathlib import Path

__all__ = ["package_fingerprint", "record_fingerprint", "source_fingerprint"]

_SOURCES: dict[tuple[tuple[str, int, int], ...], str] = {}
_RECORDS: dict[tuple[str, int, int], str | None] = {}
_INFOS: dict[tuple[str, int], list[Path]] = {}


def package_fingerprint(package: str) -> str | None:
    """The fingerprint of top-level ``package``'s code as installed here (see the module
    docstring); ``None`` if it cannot be found."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or spec.origin in ("built-in", "frozen"):
        return None
    origin = Path(spec.origin)
    is_package = bool(spec.submodule_search_locations)
    root = origin.parent if is_package else origin
    installed = record_fingerprint(package, root.parent, single_module=not is_package)
    if installed is not None:
        return installed
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix != ".pyc"
                   and "__pycache__" not in p.parts) if is_package else [origin]
    return source_fingerprint(root if is_package else origin.parent, files)


def source_fingerprint(root: Path, files: list[Path]) -> str:
    """sha256 over ``files`` (names relative to ``root``, then contents), memoised on every
    file's size and mtime."""
    stamp = tuple((str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in files)
    if stamp not in _SOURCES:
        h = hashlib.sha256()
        for path in files:
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(path.read_bytes())
        _SOURCES[stamp] = h.hexdigest()
    return _SOURCES[stamp]


def record_fingerprint(package: str, location: Path, *, single_module: bool = False) -> str | None:
    """sha256 over the ``RECORD`` lines of the distribution installed at ``location`` that
    list ``package``'s files with their sha256, or ``None`` where no distribution there lists
    them (an editable install, a source tree). Memoised on the ``RECORD`` file's mtime."""
    wanted = f"{package}.py" if single_module else package
    for info in _dist_infos(location):
        record = info / "RECORD"
        try:
            st = record.stat()
        except OSError:
            continue
        memo = (str(record), st.st_size, st.st_mtime_ns)
        if memo not in _RECORDS:
            _RECORDS[memo] = _digest_record(metadata.PathDistribution(info), wanted)
        if _RECORDS[memo] is not None:
            return _RECORDS[memo]
    return None


def _dist_infos(location: Path) -> list[Path]:
    """The ``*.dist-info`` folders at ``location``, re-listed when the folder changes."""
    try:
        memo = (str(location), location.stat().st_mtime_ns)
    except OSError:
        return []
    if memo not in _INFOS:
        _INFOS[memo] = sorted(location.glob("*.dist-info"))
    return _INFOS[memo]


def _digest_record(dist: metadata.Distribution, wanted: str) -> str | None:
    """The digest of ``dist``'s hashed files under ``wanted``; ``None`` if it lists none."""
    lines = sorted(f"{f.as_posix()}\0{f.hash.mode}={f.hash.value}"
                   for f in dist.files or ()
                   if f.parts and f.parts[0] == wanted and f.hash is not None)
    if not lines:
        return None
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()
