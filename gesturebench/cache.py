"""The content-addressed artifact store.

An entry is a directory ``<root>/<kind>/<key[:2]>/<key>/`` holding the artifact's files and a
``manifest.json`` with the sha256 of each file. The key is the sha256 of the canonical JSON of
everything that determines the artifact, never a name. An entry is built in a temporary
directory and moved into place with one ``os.replace``, so a reader sees either nothing or a
complete entry; a damaged entry fails its checksum and is treated as missing.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import uuid
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

CACHE_ENV = "GESTUREBENCH_CACHE"
_UMASK = os.umask(0)
os.umask(_UMASK)
MANIFEST = "manifest.json"


def default_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "gesturebench")


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no spaces, tuples as lists, paths as strings."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default,
                      ensure_ascii=False)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if hasattr(obj, "to_json"):
        return obj.to_json()
    raise TypeError(f"cannot hash {type(obj).__name__}: {obj!r}")


def content_key(obj: Any) -> str:
    """sha256 hex digest of ``canonical_json(obj)``."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default)
                      + "\n")


class Cache:
    """Entries by kind and content key, with hit/miss counters for tests and the planner."""

    def __init__(self, root: Path | str | None = None) -> None:
        self.root = Path(root) if root is not None else default_root()
        self.stats: Counter[str] = Counter()

    def path(self, kind: str, key: str) -> Path:
        return self.root / kind / key[:2] / key

    def exists(self, kind: str, key: str) -> bool:
        """True when a complete entry is present (cheap: the manifest is not verified)."""
        return (self.path(kind, key) / MANIFEST).is_file()

    def get(self, kind: str, key: str, *, verify: bool = True) -> Path | None:
        """The entry's directory, or ``None`` if missing or damaged (then it is removed)."""
        entry = self.path(kind, key)
        manifest = entry / MANIFEST
        if not manifest.is_file():
            self.stats[f"{kind}.miss"] += 1
            return None
        if verify and not self._verify(entry):
            self.stats[f"{kind}.corrupt"] += 1
            self.discard(kind, key)
            return None
        self.stats[f"{kind}.hit"] += 1
        return entry

    def meta(self, kind: str, key: str) -> dict[str, Any]:
        return json.loads((self.path(kind, key) / MANIFEST).read_text())["meta"]

    def _verify(self, entry: Path) -> bool:
        try:
            manifest = json.loads((entry / MANIFEST).read_text())
            return all(file_sha256(entry / name) == digest
                       for name, digest in manifest["files"].items())
        except (OSError, ValueError, KeyError):
            return False

    @contextlib.contextmanager
    def writer(self, kind: str, key: str, meta: dict[str, Any] | None = None) -> Iterator[Path]:
        """Yield a scratch directory; on success it becomes the entry, atomically.

        Files written into the directory are checksummed into the manifest. If the block
        raises, nothing is left behind.
        """
        final = self.path(kind, key)
        scratch = self.root / "tmp" / f"{kind}-{key[:12]}-{uuid.uuid4().hex[:8]}"
        scratch.mkdir(parents=True)
        try:
            yield scratch
            files = {p.relative_to(scratch).as_posix(): file_sha256(p)
                     for p in sorted(scratch.rglob("*")) if p.is_file()}
            atomic_write_json(scratch / MANIFEST, {"key": key, "kind": kind, "files": files,
                                                   "meta": meta or {}})
            final.parent.mkdir(parents=True, exist_ok=True)
            if final.exists():  # a stale or damaged entry, or a concurrent writer won
                if self.exists(kind, key) and self._verify(final):
                    return
                shutil.rmtree(final, ignore_errors=True)
            os.replace(scratch, final)
            self.stats[f"{kind}.write"] += 1
        finally:
            shutil.rmtree(scratch, ignore_errors=True)

    def discard(self, kind: str, key: str) -> None:
        shutil.rmtree(self.path(kind, key), ignore_errors=True)

    # ---- convenience for single arrays ---------------------------------------------------

    def put_array(self, kind: str, key: str, array: np.ndarray,
                  meta: dict[str, Any] | None = None) -> Path:
        with self.writer(kind, key, meta) as d:
            np.save(d / "array.npy", array, allow_pickle=False)
        return self.path(kind, key) / "array.npy"

    def get_array(self, kind: str, key: str, *, mmap: bool = False) -> np.ndarray | None:
        entry = self.get(kind, key)
        if entry is None:
            return None
        return np.load(entry / "array.npy", mmap_mode="r" if mmap else None, allow_pickle=False)
