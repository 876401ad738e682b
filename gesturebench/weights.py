"""Resolving encoder weights (``random``, a tag, or a file path) to a file on this machine.

Why here, in the core: every encoder plugin needs the same three things — tell a tag from a
path, find (or fetch) a tagged file in a predictable place, and fail in *one line* naming the
file and the folder to put it in when the machine is offline. Weights identity for cache keys
is the sha256 of the file, never its name, so a replaced file moves every key that used it.

Where tagged weights are looked for (first hit wins) is up to each plugin; the default place
to put a file by hand is :func:`weights_dir` (``$GESTUREBENCH_WEIGHTS`` or
``~/.cache/gesturebench/weights``). Set ``GESTUREBENCH_OFFLINE=1`` (or ``HF_HUB_OFFLINE=1``)
to skip download attempts entirely.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from gesturebench.cache import file_sha256
from gesturebench.errors import GestureBenchError, WeightsNotFoundError

WEIGHTS_ENV = "GESTUREBENCH_WEIGHTS"
OFFLINE_ENVS = ("GESTUREBENCH_OFFLINE", "HF_HUB_OFFLINE")
WEIGHT_SUFFIXES = (".pt", ".pth", ".pyth", ".bin", ".safetensors", ".ckpt")

WeightsKind = Literal["random", "tag", "path"]

__all__ = ["ResolvedWeights", "WeightsKind", "download", "is_offline", "missing_weights",
           "random_sha256", "require_file", "weights_dir", "weights_file_sha256",
           "weights_kind"]


def weights_kind(weights: str) -> WeightsKind:
    """``random``; ``path`` for anything that looks like a file (a separator, a weights suffix,
    or an existing file); ``tag`` otherwise (``openai``, ``kinetics400``)."""
    w = str(weights)
    if w == "random":
        return "random"
    if (os.sep in w or "/" in w or w.startswith("~") or w.lower().endswith(WEIGHT_SUFFIXES)
            or Path(w).is_file()):
        return "path"
    return "tag"


def weights_dir(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where a user puts tagged weights by hand: ``cache_dir`` if given, else
    ``$GESTUREBENCH_WEIGHTS``, else ``~/.cache/gesturebench/weights``."""
    if cache_dir:
        return Path(cache_dir).expanduser()
    env = os.environ.get(WEIGHTS_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "gesturebench" / "weights"


def is_offline() -> bool:
    """True when the user said not to touch the network."""
    return any(os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")
               for name in OFFLINE_ENVS)


def require_file(path: str | os.PathLike[str]) -> Path:
    """The weights file at ``path``; :class:`WeightsNotFoundError` in one line if missing."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise WeightsNotFoundError(f"weights file {p} not found")
    return p


_SHA_MEMO: dict[tuple[str, int, int], str] = {}


def weights_file_sha256(path: str | os.PathLike[str]) -> str:
    """sha256 of a weights file, memoised on (path, size, mtime) so that a 600 MB file is
    hashed once per process, not once per cache lookup."""
    p = Path(path).resolve()
    st = p.stat()
    memo_key = (str(p), st.st_size, st.st_mtime_ns)
    if memo_key not in _SHA_MEMO:
        _SHA_MEMO[memo_key] = file_sha256(p)
    return _SHA_MEMO[memo_key]


def random_sha256(seed: int) -> str:
    """Identity of seeded random initialisation (deterministic, so cache keys are honest)."""
    return hashlib.sha256(f"random:{int(seed)}".encode()).hexdigest()


def missing_weights(what: str, target: Path, url: str | None = None,
                    reason: str | None = None) -> WeightsNotFoundError:
    """The one-line error: which weights, which file to get, and where to put it."""
    get = f"download {url}" if url else "get the file"
    why = f" ({_one_line(reason)})" if reason else ""
    return WeightsNotFoundError(
        f"{what} are not on this machine{why}: {get} and save it as {target.name} in "
        f"{target.parent}/ (or pass weights=<path to the file>)")


def download(url: str, target: Path, what: str) -> Path:
    """Fetch ``url`` into ``target`` (atomic: temp file + rename) and return ``target``.

    Offline (see :func:`is_offline`) nothing is tried. On failure the error is the one line of
    :func:`missing_weights` naming ``url`` and ``target``.
    """
    if is_offline():
        raise missing_weights(what, target, url, "offline")
    import torch.hub  # heavy; only when a download is really attempted

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.part")
    try:
        torch.hub.download_url_to_file(url, str(tmp), progress=True)
        os.replace(tmp, target)
        return target
    except Exception as exc:  # network errors come in many types
        raise missing_weights(what, target, url, f"download failed: {exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _one_line(text: str) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= 160 else line[:157] + "..."


@dataclass(frozen=True)
class ResolvedWeights:
    """What ``weights=...`` turned into: the kind, what the user wrote, and the local file."""

    kind: WeightsKind
    value: str  #: ``random``, the tag, or the path as given
    path: Path | None = None  #: the file loaded (tag or path); ``None`` for random
    seed: int = 0  #: the seed of random initialisation

    def sha256(self) -> str:
        """sha256 of the file; for random init, of ``random:<seed>``; for a tag with no file
        (never loaded), of the tag string."""
        if self.kind == "random":
            return random_sha256(self.seed)
        if self.path is not None:
            return weights_file_sha256(self.path)
        return hashlib.sha256(f"tag:{self.value}".encode()).hexdigest()


def error_line(exc: BaseException) -> str:
    """An exception as one short line, for messages that name a weights file."""
    return _one_line(str(exc)) or type(exc).__name__


def read_state_dict(path: Path, wrappers: tuple[str, ...] = ("state_dict", "model_state_dict",
                                                              "model_state")) -> dict[str, Any]:
    """The state dict in a ``torch.save`` file: a plain one, or the first of ``wrappers``
    that holds one (``{"model_state": ...}`` as the pytorchvideo zoo and ``save_tuned`` write
    it), ``module.`` prefixes (``DataParallel``) removed. One-line errors naming the file."""
    import torch

    try:
        ckpt = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise GestureBenchError(f"{path}: cannot read weights ({error_line(exc)})") from None
    if isinstance(ckpt, dict):
        for key in wrappers:
            if isinstance(ckpt.get(key), dict):
                ckpt = ckpt[key]
                break
    if not isinstance(ckpt, dict):
        raise GestureBenchError(f"{path}: not a state dict (found {type(ckpt).__name__})")
    return {(k[7:] if k.startswith("module.") else k): v for k, v in ckpt.items()}


def load_state_strictly(module: Any, state: dict[str, Any], *, path: Path, what: str) -> None:
    """Load ``state`` into ``module``; any missing, unexpected or misshapen key is a one-line
    error naming the file, never a silently half-loaded model."""
    try:
        result = module.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatches raise even when not strict
        detail = next((ln.strip() for ln in str(exc).splitlines() if "size mismatch" in ln),
                      error_line(exc))
        raise GestureBenchError(f"{path}: weights do not fit {what}: {detail}") from None
    missing, unexpected = list(result.missing_keys), list(result.unexpected_keys)
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing keys (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected keys (e.g. {unexpected[0]})")
        raise GestureBenchError(f"{path}: weights do not fit {what}: {'; '.join(parts)}")
