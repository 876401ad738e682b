"""The content-addressed artifact store.

An entry is a directory ``<root>/<kind>/<key[:2]>/<key>/`` holding the artifact's files and a
``manifest.json`` with the sha256 of each file, of the manifest itself, and of every entry it
was made from (``refs``: the features an ``extracted`` entry lists, the fit a score used). The
key is the sha256 of the canonical JSON of everything that determines the artifact, never a
name. An entry is built in a temporary directory and moved into place with one ``os.replace``,
so a reader sees either nothing or a complete entry. A damaged entry fails its checksum and is
treated as missing, and so is every entry made from it (or from an older copy of it), so that
a rerun recomputes the damaged part instead of failing on it again.

Resume checkpoints (``<root>/work/``) carry their own checksum and keep the previous one
(:func:`write_checkpoint`, :func:`load_checkpoint`); stages take a lock per key
(:meth:`Cache.lock`) so two runs on one cache never compute the same stage twice.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
import uuid
import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from gesturebench.errors import GestureBenchError, GestureBenchWarning

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locks
    fcntl = None  # type: ignore[assignment]

CACHE_ENV = "GESTUREBENCH_CACHE"
_UMASK = os.umask(0)
os.umask(_UMASK)
MANIFEST = "manifest.json"
#: folders of the cache root that are not entry kinds (``derived``: files that datasets and
#: plugins derive and key by content themselves, Dataset.derived_dir)
RESERVED = ("tmp", "work", "locks", "logs", "explain", "derived")
T = TypeVar("T")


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
    _atomic_write_parts(Path(path), [data])


def _atomic_write_parts(path: Path, parts: Iterable[bytes | memoryview]) -> None:
    """Write ``parts`` to a temporary file beside ``path``, then rename it over ``path``. A
    symbolic link is written through (the file it names is replaced, not the link), and a
    device, pipe or socket (``--out /dev/stdout``) is written to directly: a rename would put
    a plain file in its place."""
    if writes_in_place(path):
        _write_in_place(path, parts)
        return
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            for part in parts:
                f.write(part)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        name_the_file(exc, path)
        raise


def writes_in_place(path: Path) -> bool:
    """Whether ``path`` (through links) is a device, pipe or socket, which a write goes into
    directly rather than replaces: nothing there, a plain file or a folder is not."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False  # nothing there yet (or unreadable: the write will say so)
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def _write_in_place(path: Path, parts: Iterable[bytes | memoryview]) -> None:
    """Write to a file that is not a plain one (a device, a pipe), as the shell's ``>``
    does: there is nothing to make atomic."""
    try:
        with open(path, "wb") as f:
            for part in parts:
                f.write(part)
    except OSError as exc:
        name_the_file(exc, path)
        raise


def name_the_file(exc: BaseException, path: Path) -> None:
    """A failed ``write()`` (disk full, file-size limit) names no file: name ``path``, so the
    one line the user sees says which folder is full."""
    if isinstance(exc, OSError) and exc.filename is None:
        with contextlib.suppress(AttributeError, TypeError):
            exc.filename = str(path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default)
                      + "\n")


@contextlib.contextmanager
def atomic_folder(out: Path, *, overwrite: bool = False, what: str = "write",
                  hint: str = "choose another folder") -> Iterator[Path]:
    """A scratch folder beside ``out`` to fill; when the block ends without an error it
    becomes ``out`` in one rename (an existing ``out`` is swapped out, then removed), so an
    interrupted writer leaves nothing half-written. ``out`` must not exist or be an empty
    folder unless ``overwrite``; ``what`` starts the one-line error that says so, ``hint``
    ends it."""
    out = Path(out).expanduser()
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        raise GestureBenchError(f"{what}: {out} already exists and is not empty ({hint})")
    out.parent.mkdir(parents=True, exist_ok=True)
    scratch = out.parent / f".{out.name}.tmp-{uuid.uuid4().hex[:8]}"
    scratch.mkdir()
    try:
        yield scratch
        if out.exists():
            old = out.parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(out, old)
            os.replace(scratch, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(scratch, out)
    finally:
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(scratch)


# ---- manifests -------------------------------------------------------------------------------

#: (file, expected sha256) -> the file's stat when it last matched, so that a file checked once
#: in this process is not hashed again until it changes
_MATCHED: dict[tuple[str, str], tuple[int, int, int, int]] = {}
_PLAIN = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-+=")


def _plain_name(name: Any) -> bool:
    """A kind or key that stays one folder below the cache root (no ``/``, no ``..``)."""
    return (isinstance(name, str) and 0 < len(name) <= 200 and set(name) <= _PLAIN
            and name.strip(".") != "")


def _inside(name: Any) -> bool:
    """A manifest's file name that stays inside its entry."""
    if not isinstance(name, str) or not name or "\\" in name or "\0" in name:
        return False
    parts = name.split("/")
    return all(p not in ("", ".", "..") for p in parts) and name != MANIFEST


def _file_matches(path: Path, digest: str, *, memo: bool = True) -> bool:
    st = path.stat()
    if not stat.S_ISREG(st.st_mode):
        return False
    signature = (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    slot = (str(path), digest)
    if memo and _MATCHED.get(slot) == signature:
        return True
    ok = file_sha256(path) == digest
    if ok:
        _MATCHED[slot] = signature
    else:
        _MATCHED.pop(slot, None)
    return ok


def read_manifest(entry: Path, kind: str | None = None, key: str | None = None, *,
                  check_files: bool = True, memo: bool = True
                  ) -> tuple[dict[str, Any] | None, str | None]:
    """An entry's manifest and ``None``, or ``None`` and why the entry is damaged: the
    manifest does not parse or fails its own checksum, names a file outside the entry, or (with
    ``check_files``) a file is missing, extra or fails its checksum."""
    try:
        doc = json.loads((Path(entry) / MANIFEST).read_bytes())
    except FileNotFoundError:
        return None, "no manifest"
    except (OSError, ValueError) as exc:
        return None, f"unreadable manifest ({type(exc).__name__})"
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
        return None, "the manifest has no file list"
    files = doc["files"]
    if not all(_inside(n) and isinstance(d, str) for n, d in files.items()):
        return None, "the manifest names a file outside its entry"
    refs = doc.get("refs", [])
    if not isinstance(refs, list) or not all(
            isinstance(r, dict) and _plain_name(r.get("kind")) and _plain_name(r.get("key"))
            for r in refs):
        return None, "the manifest's refs are malformed"
    if "sha256" in doc and doc["sha256"] != content_key(
            {k: v for k, v in doc.items() if k != "sha256"}):
        return None, "the manifest fails its checksum"
    if (kind is not None and doc.get("kind", kind) != kind) or (
            key is not None and doc.get("key", key) != key):
        return None, "the manifest belongs to another entry"
    if not check_files:
        return doc, None
    entry = Path(entry)
    try:
        present = {p.relative_to(entry).as_posix() for p in entry.rglob("*")
                   if not p.is_dir()} - {MANIFEST}
        missing = sorted(set(files) - present)
        extra = sorted(present - set(files))
        if missing:
            return None, f"{missing[0]} is missing"
        if extra:
            return None, f"unexpected file {extra[0]}"
        for name, digest in files.items():
            if not _file_matches(entry / name, digest, memo=memo):
                return None, f"{name} fails its checksum"
    except OSError as exc:
        return None, f"cannot read it ({exc.strerror or type(exc).__name__})"
    return doc, None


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
        """The entry's directory, or ``None`` if missing or damaged (then it is removed).

        Damaged means: a file or the manifest fails its checksum, a file is missing or extra,
        or an entry it was made from is missing, damaged or has been replaced since."""
        entry = self.path(kind, key)
        manifest = entry / MANIFEST
        if not manifest.is_file():
            self.stats[f"{kind}.miss"] += 1
            return None
        if verify and self.problem(kind, key) is not None:
            self.stats[f"{kind}.corrupt"] += 1
            self.discard(kind, key)
            return None
        self.stats[f"{kind}.hit"] += 1
        return entry

    def problem(self, kind: str, key: str, *, _depth: int = 0) -> str | None:
        """Why the entry cannot be used (``None``: it is intact, and so is what it refers to).
        A damaged entry it refers to is removed on the way."""
        entry = self.path(kind, key)
        manifest, reason = read_manifest(entry, kind, key)
        if manifest is None:
            return reason
        if _depth > 16:
            return "refers to entries nested too deeply (a loop?)"
        for ref in manifest.get("refs", ()):
            rkind, rkey = ref["kind"], ref["key"]
            if not (self.path(rkind, rkey) / MANIFEST).is_file():
                return f"made from {rkind} {rkey[:12]}, which is missing"
            inner = self.problem(rkind, rkey, _depth=_depth + 1)
            if inner is not None:
                self.stats[f"{rkind}.corrupt"] += 1
                self.discard(rkind, rkey)
                return f"made from {rkind} {rkey[:12]}, which is damaged ({inner})"
            if ref.get("digest") != self.digest(rkind, rkey):
                return f"made from another copy of {rkind} {rkey[:12]}"
        return None

    def digest(self, kind: str, key: str) -> str | None:
        """The sha256 of an entry's content (its files' checksums, not its timings)."""
        manifest, _ = read_manifest(self.path(kind, key), kind, key, check_files=False)
        return None if manifest is None else content_key(manifest["files"])

    def meta(self, kind: str, key: str) -> dict[str, Any]:
        """The entry's ``meta``; ``{}`` (and the entry removed) when its manifest is damaged."""
        manifest, _ = read_manifest(self.path(kind, key), kind, key, check_files=False)
        if manifest is None:
            if (self.path(kind, key) / MANIFEST).exists():
                self.stats[f"{kind}.corrupt"] += 1
                self.discard(kind, key)
            return {}
        meta = manifest.get("meta")
        return meta if isinstance(meta, dict) else {}

    def _verify(self, entry: Path) -> bool:
        manifest, _ = read_manifest(entry)
        return manifest is not None

    @contextlib.contextmanager
    def writer(self, kind: str, key: str, meta: dict[str, Any] | None = None, *,
               refs: Iterable[tuple[str, str]] = ()) -> Iterator[Path]:
        """Yield a scratch directory; on success it becomes the entry, atomically.

        Files written into the directory are checksummed into the manifest, with ``refs``:
        the ``(kind, key)`` entries this one is made from, so that it stops counting as
        present when one of them is damaged or replaced. If the block raises, nothing is left
        behind.
        """
        final = self.path(kind, key)
        scratch = self.root / "tmp" / f"{kind}-{key[:12]}-{uuid.uuid4().hex[:8]}"
        scratch.parent.mkdir(parents=True, exist_ok=True)
        in_use = _hold(scratch)  # `cache gc` leaves a scratch folder alone while this lives
        try:
            scratch.mkdir()
        except BaseException:
            _release(scratch, in_use)
            raise
        try:
            try:
                yield scratch
            except OSError as exc:  # the entry's files could not be written (disk full, ...)
                name_the_file(exc, scratch)
                raise
            files = {p.relative_to(scratch).as_posix(): file_sha256(p)
                     for p in sorted(scratch.rglob("*")) if p.is_file()}
            ref_list = []
            for rkind, rkey in dict.fromkeys(refs):
                digest = self.digest(rkind, rkey)
                if digest is None:
                    raise GestureBenchError(f"cannot store {kind} {key[:12]}: it is made from "
                                            f"{rkind} {rkey[:12]}, which is missing or damaged")
                ref_list.append({"kind": rkind, "key": rkey, "digest": digest})
            body = json.loads(canonical_json({"key": key, "kind": kind, "files": files,
                                              "meta": meta or {}, "refs": ref_list}))
            body["sha256"] = content_key(body)
            atomic_write_json(scratch / MANIFEST, body)
            final.parent.mkdir(parents=True, exist_ok=True)
            if final.exists():  # a stale or damaged entry, or a concurrent writer won
                if self.exists(kind, key) and self.problem(kind, key) is None:
                    return
                shutil.rmtree(final, ignore_errors=True)
            os.replace(scratch, final)
            self.stats[f"{kind}.write"] += 1
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
            _release(scratch, in_use)

    def discard(self, kind: str, key: str) -> None:
        path = self.path(kind, key)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()

    @contextlib.contextmanager
    def lock(self, kind: str, key: str, *,
             on_wait: Callable[[Path], None] | None = None) -> Iterator[None]:
        """Hold the lock of one stage key while computing it, so that a second run on this
        cache waits for the first instead of computing the same stage again. The kernel
        releases the lock when the holding process dies, however it dies."""
        if fcntl is None:  # pragma: no cover
            yield
            return
        path = self.root / "locks" / kind / f"{key}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666 & ~_UMASK)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if on_wait is not None:
                    on_wait(path)
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError as exc:  # a filesystem without locks (some network mounts)
                warnings.warn(f"{path.parent}: cannot lock ({exc.strerror}); two runs on this "
                              "cache may compute the same stage", GestureBenchWarning,
                              stacklevel=3)
            yield
        finally:
            os.close(fd)  # closing the descriptor releases the lock

    # ---- convenience for single arrays ---------------------------------------------------

    def put_array(self, kind: str, key: str, array: np.ndarray,
                  meta: dict[str, Any] | None = None, *,
                  refs: Iterable[tuple[str, str]] = ()) -> Path:
        with self.writer(kind, key, meta, refs=refs) as d:
            np.save(d / "array.npy", array, allow_pickle=False)
        return self.path(kind, key) / "array.npy"

    def get_array(self, kind: str, key: str, *, mmap: bool = False) -> np.ndarray | None:
        entry = self.get(kind, key)
        if entry is None:
            return None
        return np.load(entry / "array.npy", mmap_mode="r" if mmap else None, allow_pickle=False)


# ---- scratch folders ---------------------------------------------------------------------------


def _scratch_lock(scratch: Path) -> Path:
    return scratch.with_name(scratch.name + ".lock")


def _hold(scratch: Path) -> int | None:
    """Lock ``<scratch>.lock`` for as long as the writer lives (the kernel drops it when the
    process dies, so a killed writer's scratch folder is free for ``cache gc``)."""
    if fcntl is None:  # pragma: no cover
        return None
    lock = _scratch_lock(scratch)
    for _ in range(5):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666 & ~_UMASK)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                return fd  # locked, and still the file that gc looks at
        except OSError:
            pass
        os.close(fd)  # removed by gc in between: take a fresh one
    return None


def _release(scratch: Path, fd: int | None) -> None:
    with contextlib.suppress(OSError):
        _scratch_lock(scratch).unlink()
    if fd is not None:
        os.close(fd)


def scratch_in_use(scratch: Path) -> bool:
    """Whether a live writer still holds ``scratch`` (a temporary folder under ``tmp/``)."""
    lock = _scratch_lock(scratch)
    if fcntl is None or not lock.exists():
        return False
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


def collect_scratch(cache: Cache) -> tuple[int, int]:
    """Remove the scratch folders of writers that died (killed runs); leave the ones in use.
    Returns (removed, still in use)."""
    removed = busy = 0
    tmp = cache.root / "tmp"
    if not tmp.is_dir():
        return 0, 0
    for path in sorted(tmp.iterdir()):
        if path.name.endswith(".lock"):
            continue
        if scratch_in_use(path):
            busy += 1
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()
        with contextlib.suppress(OSError):
            _scratch_lock(path).unlink()
        removed += 1
    for lock in tmp.glob("*.lock"):  # a dead writer's lock left without its folder
        scratch = lock.with_name(lock.name[:-len(".lock")])
        if not scratch.exists() and not scratch_in_use(scratch):
            with contextlib.suppress(OSError):
                lock.unlink()
    return removed, busy


# ---- checking the whole cache -------------------------------------------------------------------


@dataclass
class Damage:
    """One entry (or checkpoint) that ``cache verify`` removed, and why."""

    kind: str
    key: str
    reason: str
    path: Path


@dataclass
class VerifyReport:
    entries: int = 0  #: entries looked at
    damaged: list[Damage] = field(default_factory=list)  #: failed their own checks
    dependents: list[Damage] = field(default_factory=list)  #: made from a damaged entry
    checkpoints: int = 0
    damaged_checkpoints: list[Damage] = field(default_factory=list)
    #: kind folders that could not be checked (a dangling link, unreadable): nothing in them,
    #: and nothing made from them, is removed
    unscanned: list[Damage] = field(default_factory=list)
    kinds: set[str] = field(default_factory=set)  #: kind folders checked
    #: ``cache explain`` records that do not parse or name another key (removed)
    damaged_records: list[Damage] = field(default_factory=list)

    @property
    def removed(self) -> list[Damage]:
        return self.damaged + self.dependents + self.damaged_checkpoints + self.damaged_records


def verify_cache(cache: Cache, *, remove: bool = True) -> VerifyReport:
    """Check every entry and resume checkpoint in full (every byte is hashed). A damaged one
    is removed together with every entry made from it, directly or not, so that the next run
    recomputes exactly that part."""
    report = VerifyReport()
    intact: dict[tuple[str, str], dict[str, Any]] = {}
    root = cache.root
    if root.is_dir():
        for kind_dir in sorted(root.iterdir()):
            if kind_dir.name in RESERVED:
                continue
            if kind_dir.is_symlink() and not kind_dir.exists():
                report.unscanned.append(Damage(
                    kind_dir.name, "", f"a dangling symbolic link (to "
                    f"{os.readlink(kind_dir)}); not checked", kind_dir))
                continue
            if not kind_dir.is_dir():
                continue
            kind = kind_dir.name
            try:
                shards = sorted(kind_dir.iterdir())  # a symlinked kind folder is followed
            except OSError as exc:
                report.unscanned.append(Damage(kind, "", f"cannot be read ("
                                               f"{exc.strerror or type(exc).__name__}); not "
                                               "checked", kind_dir))
                continue
            report.kinds.add(kind)
            for shard in shards:
                if not shard.is_dir():
                    report.damaged.append(Damage(kind, shard.name, "a stray file", shard))
                    continue
                for entry in sorted(shard.iterdir()):
                    key = entry.name
                    report.entries += 1
                    if not entry.is_dir() or entry.is_symlink():
                        reason: str | None = "not an entry folder"
                    elif key[:2] != shard.name:
                        reason = "in the wrong folder"
                    else:
                        doc, reason = read_manifest(entry, kind, key, memo=False)
                        if doc is not None:
                            intact[(kind, key)] = doc
                            continue
                    report.damaged.append(Damage(kind, key, reason or "damaged", entry))
    digests = {k: content_key(doc["files"]) for k, doc in intact.items()}
    changed = True
    while changed:  # an entry is usable only while everything it was made from is
        changed = False
        for (kind, key), doc in list(intact.items()):
            for ref in doc.get("refs", ()):
                target = (ref["kind"], ref["key"])
                if ref["kind"] not in report.kinds and ref["kind"] in {
                        u.kind for u in report.unscanned}:
                    continue  # made from an entry this check could not see: left alone
                if target not in intact:
                    why = f"made from {ref['kind']} {ref['key'][:12]}, which is " + (
                        "damaged" if any((d.kind, d.key) == target for d in report.removed)
                        else "missing")
                elif ref.get("digest") != digests[target]:
                    why = f"made from another copy of {ref['kind']} {ref['key'][:12]}"
                else:
                    continue
                report.dependents.append(Damage(kind, key, why, cache.path(kind, key)))
                del intact[(kind, key)]
                changed = True
                break
    work = root / "work"
    if work.is_dir():
        for path in sorted(p for p in work.rglob("*") if p.is_file()):
            if path.name.startswith(".") and path.name.endswith(".tmp"):
                continue  # an atomic write in progress (or killed): not a checkpoint yet
            report.checkpoints += 1
            reason = checkpoint_problem(path)
            if reason is not None:
                report.damaged_checkpoints.append(Damage("checkpoint", path.name, reason, path))
    explain = root / "explain"
    if explain.is_dir():
        for path in sorted(explain.glob("*/*.json")):
            why = _record_problem(path)
            if why is not None:
                report.damaged_records.append(Damage("explain record", path.stem, why, path))
    if remove:
        for d in report.removed:
            if d.kind == "checkpoint" or not d.path.is_dir():
                with contextlib.suppress(OSError):
                    d.path.unlink()
            else:
                shutil.rmtree(d.path, ignore_errors=True)
    return report


def _record_problem(path: Path) -> str | None:
    """Why a ``cache explain`` record (``explain/<ab>/<key>.json``) is damaged, or ``None``."""
    try:
        doc = json.loads(path.read_bytes())
    except OSError as exc:
        return f"cannot read it ({exc.strerror or type(exc).__name__})"
    except ValueError:
        return "it does not parse as JSON"
    if not isinstance(doc, dict) or doc.get("key") != path.stem or "inputs" not in doc:
        return "it is not the record of this key"
    return None


# ---- resume checkpoints -------------------------------------------------------------------------

CHECKPOINT_MAGIC = b"gesturebench-checkpoint-1\n"
_HEADER = len(CHECKPOINT_MAGIC) + 65  # magic, sha256 hex of the payload, newline


def _sibling(path: Path, suffix: str) -> Path:
    return path.with_name(f"{path.name}.{suffix}")


def write_checkpoint(path: Path, data: bytes | memoryview) -> None:
    """Write a resume checkpoint atomically, with the sha256 of ``data`` in front of it. The
    checkpoint it replaces is kept as ``<name>.prev``: if the new one is damaged later, the
    stage resumes from the state before it instead of starting again."""
    path = Path(path)
    digest = hashlib.sha256(data).hexdigest().encode()
    incoming = _sibling(path, "next")
    _atomic_write_parts(incoming, [CHECKPOINT_MAGIC, digest, b"\n", data])
    if path.exists():
        os.replace(path, _sibling(path, "prev"))
    os.replace(incoming, path)


def checkpoint_problem(path: Path) -> str | None:
    """Why a checkpoint file cannot be trusted (``None``: its checksum holds)."""
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER)
            if not head.startswith(CHECKPOINT_MAGIC) or len(head) != _HEADER:
                return "no checksum header (damaged, or written by an older gesturebench)"
            h = hashlib.sha256()
            while block := f.read(1 << 20):
                h.update(block)
    except OSError as exc:
        return f"cannot read it ({exc.strerror or type(exc).__name__})"
    if h.hexdigest().encode() != head[len(CHECKPOINT_MAGIC):-1]:
        return "fails its checksum"
    return None


def read_checkpoint(path: Path) -> bytes:
    """The payload of a checkpoint; ``ValueError`` when it fails its checksum. A file without
    the header (written by an older gesturebench) is returned whole, for its loader to judge."""
    raw = Path(path).read_bytes()
    if not raw.startswith(CHECKPOINT_MAGIC):
        return raw
    view = memoryview(raw)
    digest, payload = bytes(view[len(CHECKPOINT_MAGIC):_HEADER - 1]), view[_HEADER:]
    if raw[_HEADER - 1:_HEADER] != b"\n" or hashlib.sha256(payload).hexdigest().encode() != digest:
        raise ValueError("fails its checksum")
    return bytes(payload)


def load_checkpoint(path: Path, load: Callable[[bytes], T]) -> T | None:
    """``load`` applied to the newest checkpoint at ``path`` that reads: the current one, else
    the previous one. A damaged one is removed with a warning; ``None`` when none is left (the
    stage starts from scratch, with a warning if there was one to resume). A
    :class:`GestureBenchError` from ``load`` (a checkpoint of another run) is raised."""
    path = Path(path)
    tried: list[str] = []
    for candidate in (_sibling(path, "next"), path, _sibling(path, "prev")):
        if not candidate.is_file():
            continue
        try:
            value = load(read_checkpoint(candidate))
        except GestureBenchError:
            raise
        except Exception as exc:  # noqa: BLE001 - any unreadable file is a damaged checkpoint
            first = str(exc).strip().split(". ")[0].splitlines()
            why = f"{type(exc).__name__}: {first[0][:120]}" if first else type(exc).__name__
            tried.append(candidate.name)
            warnings.warn(f"{candidate}: damaged checkpoint ({why}); removed", GestureBenchWarning,
                          stacklevel=2)
            with contextlib.suppress(OSError):
                candidate.unlink()
            continue
        if tried:
            warnings.warn(f"{path.parent}: resuming from the last good checkpoint "
                          f"({candidate.name})", GestureBenchWarning, stacklevel=2)
        return value
    if tried:
        warnings.warn(f"{path.parent}: no readable checkpoint left; this stage starts from "
                      "scratch", GestureBenchWarning, stacklevel=2)
    return None
