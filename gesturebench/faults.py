"""What went wrong, where and in which plugin: one-line descriptions and traceback logs.

A benchmark run takes days, so a failure must keep its story. The full traceback goes to a log
file; the one line the user sees names the exception, the plugin whose code raised it, the
line that raised it and the log. Used by the CLI, the runner and the executors.
"""

from __future__ import annotations

import contextlib
import errno
import os
import platform
import sys
import tempfile
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from gesturebench import __version__
from gesturebench.errors import GestureBenchError

#: set by ``gesturebench --debug`` so that stages (also in other processes) show tracebacks
DEBUG_ENV = "GESTUREBENCH_DEBUG"
#: where the CLI writes the log of an error that happens outside a run folder
LOG_DIR_ENV = "GESTUREBENCH_LOG_DIR"
_LOG = "gesturebench_log"  # attribute: the log file of an exception, once written
_PLUGIN = "gesturebench_plugin"  # attribute: the plugin a stage failure is blamed on
#: errors of the user's files or machine (not bugs): the CLI exits 2 on these
_USER_ERRNOS = {errno.EACCES, errno.EPERM, errno.ENOENT, errno.EISDIR, errno.ENOTDIR,
                errno.EROFS, errno.ENAMETOOLONG, errno.ENOSPC, errno.EDQUOT, errno.ELOOP,
                errno.EEXIST, errno.EFBIG}
_MAX_MESSAGE = 400


def debug_enabled() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _frames(exc: BaseException) -> list[traceback.FrameSummary]:
    return list(traceback.extract_tb(exc.__traceback__)) if exc.__traceback__ else []


def _chain(exc: BaseException) -> Iterator[BaseException]:
    """``exc`` and the exceptions it was raised from (innermost last)."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        yield current
        current = current.__cause__ or (None if current.__suppress_context__
                                         else current.__context__)


def _plugin_packages() -> dict[str, str]:
    """Top-level module name → plugin name, for every loaded plugin and registered factory."""
    out: dict[str, str] = {}
    try:
        from gesturebench.plugins import KINDS, host

        h = host()
        for info in h.plugins:
            if info.module:
                out.setdefault(info.module.split(":")[0].split(".")[0], info.name)
        for kind in KINDS:
            for entry in h.registry(kind):
                module = entry.factory_ref.partition(":")[0].split(".")[0]
                if module and module != "gesturebench":
                    out.setdefault(module, entry.plugin)
    except Exception:  # noqa: BLE001 - describing an error must never raise another
        pass
    return out


def _modules_by_file() -> dict[str, str]:
    return {str(getattr(m, "__file__", None)): name for name, m in list(sys.modules.items())
            if getattr(m, "__file__", None)}


def blame(exc: BaseException) -> tuple[str | None, traceback.FrameSummary | None]:
    """The plugin whose code raised ``exc``, and the innermost frame.

    From the innermost frame outwards, library frames (torch, numpy, the standard library) are
    passed over; the first gesturebench frame decides: a plugin's is that plugin, the core's
    means the core raised (then ``None``, or the plugin that :func:`mark` named). Outer
    frames (the executor that called the stage) are never blamed. Causes are searched too."""
    packages = _plugin_packages()
    by_file = _modules_by_file()
    innermost: traceback.FrameSummary | None = None
    core = False  # the core raised it: a dead decoder worker, a write into the cache
    for link in _chain(exc):
        frames = _frames(link)
        for frame in reversed(frames):
            module = by_file.get(frame.filename) or ""
            top = module.split(".")[0]
            if top in packages:
                if machine_limit(exc):  # a full disk or a file-size limit: not its fault
                    return None, frame
                return packages[top], frame
            if top == "gesturebench":
                innermost = innermost or frame  # our line, not the library's inside it
                core = True
                break
        if frames and innermost is None:
            innermost = frames[-1]
    if core or machine_limit(exc):
        return None, innermost
    return getattr(exc, _PLUGIN, None), innermost


#: errnos of the machine's limits (disk full, quota, file-size limit, read-only disk): no
#: plugin is to blame for them, whoever's code made the write
_LIMIT_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}


def machine_limit(exc: BaseException) -> bool:
    """Whether ``exc`` (or what it was raised from) is a limit of the machine."""
    return any(isinstance(e, OSError) and e.errno in _LIMIT_ERRNOS for e in _chain(exc))


def _is_core(frame: traceback.FrameSummary) -> bool:
    return (_modules_by_file().get(frame.filename) or "").split(".")[0] == "gesturebench"


def short_path(filename: str) -> str:
    """``.../site-packages/pkg/mod.py`` → ``pkg/mod.py`` (the last two parts)."""
    parts = Path(filename).parts
    return "/".join(parts[-2:]) if len(parts) >= 2 else filename


def message(exc: BaseException) -> str:
    """The exception's own message on one line (OSErrors as ``permission denied: FILE``)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror[0].lower() + exc.strerror[1:]
        names = [str(n) for n in (exc.filename, exc.filename2) if n is not None]
        text = f"{text}: {' -> '.join(names)}" if names else text
        if exc.errno == errno.EFBIG:
            text += " (the file-size limit of this shell: ulimit -f)"
    elif isinstance(exc, UnicodeDecodeError):
        text = (f"not UTF-8 text: byte 0x{exc.object[exc.start]:02x} at offset {exc.start} "
                f"({exc.reason})")
    elif isinstance(exc, ModuleNotFoundError) and exc.name:
        text = f"no module named {exc.name!r}"
        if _not_installed(exc.name):
            text += f" (the Python package {exc.name.split('.')[0]!r} is not installed)"
    elif isinstance(exc, KeyError) and not isinstance(exc, GestureBenchError) and exc.args:
        text = f"key {exc.args[0]!r}"
    else:
        try:
            text = str(exc)
        except Exception:  # noqa: BLE001 - a broken __str__ must not hide the error
            text = f"<{type(exc).__name__} whose message cannot be shown>"
    text = " ".join(text.split())
    if len(text) > _MAX_MESSAGE:
        text = text[:_MAX_MESSAGE - 3] + "..."
    return text


def _not_installed(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module.split(".")[0]) is None
    except (ImportError, ValueError):
        return True


def is_user_error(exc: BaseException) -> bool:
    """Bad input or a problem of the user's machine (exit 2), not a bug (exit 1): our own
    errors, file errors (permission, missing, not a folder, disk full), a file that is not
    text, a Python package that is not installed."""
    if isinstance(exc, GestureBenchError):
        return True
    if isinstance(exc, OSError):
        return exc.errno in _USER_ERRNOS
    if isinstance(exc, UnicodeDecodeError):
        return True
    if isinstance(exc, ModuleNotFoundError):
        return bool(exc.name) and _not_installed(exc.name)
    return False


def one_line(exc: BaseException, *, plugin: str | None = None) -> str:
    """``Type: message (plugin P, raised at pkg/mod.py:42 in f); log: PATH`` on one line.
    Our own errors (which already say what and where) keep only their message and the log."""
    found, frame = blame(exc)
    plugin = found or plugin
    text = message(exc)
    if isinstance(exc, GestureBenchError):
        where = f" (plugin {plugin})" if plugin and found else ""
        line = f"{text}{where}"
    else:
        bits = [f"plugin {plugin}"] if plugin else []
        if not plugin and frame is not None and _is_core(frame):
            bits.append("in gesturebench itself")
        if frame is not None:
            bits.append(f"raised at {short_path(frame.filename)}:{frame.lineno} in {frame.name}")
        line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
        if bits:
            line += f" ({', '.join(bits)})"
    log = log_of(exc)
    return f"{line}; log: {log}" if log else line


def log_of(exc: BaseException) -> str | None:
    return getattr(exc, _LOG, None)


def mark(exc: BaseException, *, log: str | Path | None = None, plugin: str | None = None) -> None:
    """Attach the log file (and the plugin to blame) to ``exc`` for whoever reports it."""
    with contextlib.suppress(AttributeError, TypeError):
        if log is not None:
            setattr(exc, _LOG, str(log))
        if plugin is not None and getattr(exc, _PLUGIN, None) is None:
            setattr(exc, _PLUGIN, plugin)


def format_log(exc: BaseException, header: dict[str, Any] | None = None) -> str:
    """The log text: what failed, where, the environment, then the full traceback."""
    plugin, frame = blame(exc)
    lines = [f"# gesturebench {__version__} error log, {time.strftime('%Y-%m-%d %H:%M:%S')}"]
    for key, value in (header or {}).items():
        lines.append(f"# {key}: {value}")
    lines.append(f"# plugin: {plugin or getattr(exc, _PLUGIN, None) or '(core)'}")
    if frame is not None:
        lines.append(f"# raised at: {frame.filename}:{frame.lineno} in {frame.name}")
    lines.append(f"# python {platform.python_version()} on {platform.platform()}; "
                 f"argv: {' '.join(sys.argv)}")
    lines.append("")
    lines.append("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip())
    return "\n".join(lines) + "\n"


def write_log(path: Path, exc: BaseException, header: dict[str, Any] | None = None) -> Path | None:
    """Write ``exc``'s log to ``path`` atomically and attach it; ``None`` if it cannot be
    written (the error being reported must not be replaced by this one)."""
    from gesturebench.cache import atomic_write_text

    try:
        atomic_write_text(Path(path), format_log(exc, header))
    except Exception:  # noqa: BLE001
        return None
    mark(exc, log=path)
    return Path(path)


def default_log_dirs() -> list[Path]:
    """``$GESTUREBENCH_LOG_DIR``, else ``<cache>/logs``, then the system temp folder."""
    from gesturebench.cache import default_root

    dirs = []
    if os.environ.get(LOG_DIR_ENV):
        dirs.append(Path(os.environ[LOG_DIR_ENV]))
    with contextlib.suppress(Exception):
        dirs.append(default_root() / "logs")
    uid = getattr(os, "getuid", lambda: "user")()
    dirs.append(Path(tempfile.gettempdir()) / f"gesturebench-{uid}" / "logs")
    return dirs


def log_exception(exc: BaseException, *, dirs: list[Path] | None = None,
                  header: dict[str, Any] | None = None) -> str | None:
    """The log of ``exc``: the one already written, else a new ``error-*.log`` in the first
    writable of ``dirs`` (default: :func:`default_log_dirs`)."""
    if log_of(exc):
        return log_of(exc)
    name = f"error-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    for d in dirs if dirs is not None else default_log_dirs():
        if write_log(d / name, exc, header) is not None:
            return str(d / name)
    return None


def traceback_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))


class Terminated(KeyboardInterrupt):
    """SIGTERM (Slurm's time limit and pre-emption, ``kill``), raised where the process is,
    so that it ends like Ctrl-C: an ``interrupted`` line, a manifest, and a rerun resumes."""


def raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


def check_writable(folder: Path, what: str, *, create: bool = True) -> None:
    """Write a probe file in ``folder`` (created first, unless ``create`` is false: then in
    its nearest existing parent, so a run refused later leaves no folder behind), so that an
    unwritable out folder or cache fails now, in one line, rather than after hours of
    computing."""
    folder = Path(folder).expanduser()
    if folder.is_symlink() and not folder.exists():
        raise GestureBenchError(f"{what} {folder} is a dangling symbolic link (to "
                                f"{os.readlink(folder)}, which does not exist)")
    if folder.exists() and not folder.is_dir():
        raise GestureBenchError(f"{what} {folder} is a file, not a folder")
    target = folder
    if not create:
        while not target.exists() and target != target.parent:
            if target.is_symlink():
                raise GestureBenchError(f"{what} {folder} is not writable: {target} is a "
                                        f"dangling symbolic link (to {os.readlink(target)})")
            target = target.parent
        if not target.is_dir():
            raise GestureBenchError(f"{what} {folder} is not writable: {target} is a file, "
                                    "not a folder")
    try:
        target.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=target, prefix=".gesturebench-probe-")
        try:
            os.write(fd, b"ok")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        # the probe's own name means nothing to the user: say what the folder refused
        reason = (exc.strerror[0].lower() + exc.strerror[1:]) if exc.strerror else message(exc)
        where = "" if target == folder else f" (its nearest existing parent, {target})"
        raise GestureBenchError(f"{what} {folder} is not writable{where}: {reason}") from None


def check_output_file(path: Path, what: str) -> None:
    """The folder of a file that a command writes when its work is done (``report --out``,
    ``calibrate --out``) must be writable now, so that a bad path fails before the work; a
    device or pipe there (``--out /dev/stdout``) is written in place, so has nothing to
    check. Creates nothing."""
    from gesturebench.cache import writes_in_place

    path = Path(path).expanduser()
    if path.is_dir():
        raise GestureBenchError(f"{what} {path} is a folder, not a file")
    if not writes_in_place(path):
        check_writable(path.parent, f"{what} {path}: its folder", create=False)


def check_tree_writable(root: Path, what: str, *, depth: int = 2, create: bool = True) -> None:
    """:func:`check_writable` of ``root``, then every folder below it up to ``depth`` levels
    must be writable too (a read-only ``features/`` or shard folder of a cache would
    otherwise fail the first write into it, after the compute that produced it). A kind
    folder that is a symbolic link (to another disk) is followed."""
    check_writable(root, what, create=create)
    if not Path(root).expanduser().is_dir():
        return
    level = [Path(root).expanduser()]
    for _ in range(depth):
        below = []
        for folder in level:
            try:
                for p in folder.iterdir():
                    if p.is_symlink() and not p.exists():
                        raise GestureBenchError(f"{what} folder {p} is a dangling symbolic "
                                                f"link (to {os.readlink(p)})")
                    if p.is_dir() and (not p.is_symlink() or folder == Path(root).expanduser()):
                        below.append(p)
            except OSError as exc:
                raise GestureBenchError(f"{what} folder {folder} cannot be read: "
                                        f"{message(exc)}") from None
        for folder in below:
            if not os.access(folder, os.W_OK | os.X_OK):
                raise GestureBenchError(f"{what} folder {folder} is not writable: permission "
                                        "denied")
        level = below


__all__ = ["DEBUG_ENV", "Terminated", "blame", "check_output_file", "check_tree_writable",
           "check_writable", "debug_enabled", "format_log", "is_user_error", "log_exception", "log_of", "mark", "message", "one_line",
           "traceback_text", "write_log"]
