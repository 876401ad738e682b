"""The capabilities a registration may declare: one closed set, each with its meaning.

A capability tells the core that an object has an optional feature (an encoder that embeds
label texts, an executor that runs stages in the calling process), so the core asks the
registry instead of probing the object. ``register()`` rejects a name outside this set, or one
not meant for the kind of object registered, so a misspelt capability cannot be silently
ignored; the reference's capability table is :func:`markdown_table`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Capability:
    """One declarable capability: its name, the plugin kinds that may declare it (registry
    kinds: ``encoders``, ``heads``, ...) and what declaring it promises."""

    name: str
    kinds: frozenset[str]
    meaning: str


def _capability(name: str, kinds: tuple[str, ...], meaning: str) -> Capability:
    return Capability(name, frozenset(kinds), meaning)


_ALL = (
    _capability("text", ("encoders",),
                "`embed_texts` gives label texts in the joint space of the frame features, "
                "for heads that match frames to texts"),
    _capability("no-pixels", ("encoders",),
                "features come from the encoder's own per-video signal through "
                "`encode_video`; no frame is decoded"),
    _capability("reads-files", ("encoders",),
                "`files_read` names the files besides the frames that it reads per video; "
                "stages are keyed by their content"),
    _capability("label-texts", ("heads",),
                "`use_label_texts` receives the classes' label-text embeddings (the encoder "
                "must declare `text`)"),
    _capability("video-users", ("heads",),
                "`use_video_users` receives the user of each training video"),
    _capability("generate", ("datasets",),
                "the class's `generate` writes a generated dataset (`gesturebench data "
                "synth`)"),
    _capability("fixture", ("datasets",),
                "the class's `write_fixture` writes a small real-layout tree for loader tests "
                "(`gesturebench.testing.write_fixture`)"),
    _capability("in-process", ("executors",),
                "runs `work` in the calling process, so the runner can show per-stage "
                "progress"),
    _capability("default", ("heads", "datasets", "protocols", "executors"),
                "the one used where a suite (or `data synth`, or the testing kit) names none; "
                "one per kind"),
)

#: Every capability by name.
CAPABILITIES: Mapping[str, Capability] = MappingProxyType({c.name: c for c in _ALL})

TEXT = CAPABILITIES["text"].name
NO_PIXELS = CAPABILITIES["no-pixels"].name
READS_FILES = CAPABILITIES["reads-files"].name
LABEL_TEXTS = CAPABILITIES["label-texts"].name
VIDEO_USERS = CAPABILITIES["video-users"].name
GENERATE = CAPABILITIES["generate"].name
FIXTURE = CAPABILITIES["fixture"].name
IN_PROCESS = CAPABILITIES["in-process"].name
DEFAULT = CAPABILITIES["default"].name


def for_kind(kind: str) -> list[str]:
    """The capability names a ``kind`` (``encoders``, ...) may declare, sorted."""
    return sorted(c.name for c in _ALL if kind in c.kinds)


def capability_problem(kind: str, declared: object) -> str | None:
    """Why ``declared`` (a registration's ``capabilities``) is not valid for a ``kind``
    entry, in a few words with "did you mean"; ``None`` when every name is known and meant
    for that kind. The runtime's ``register()`` and the testing kit share this line."""
    import difflib

    if isinstance(declared, str):
        return (f"capabilities={declared!r} is a string, not a tuple of names: write "
                f"capabilities=({declared!r},)")
    allowed = for_kind(kind)
    for name in declared:  # type: ignore[attr-defined]
        cap = CAPABILITIES.get(name)
        if cap is not None and kind in cap.kinds:
            continue
        close = difflib.get_close_matches(str(name), allowed, n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        head = (f"unknown capability {name!r}" if cap is None else
                f"capability {name!r} is for {', '.join(sorted(cap.kinds))}, not {kind}")
        return f"{head}{hint}; {kind} may declare: {', '.join(allowed) or '(none)'}"
    return None


def markdown_table() -> str:
    """The capability table of the reference: name, who may declare it, and its meaning."""
    lines = ["| capability | declared by | meaning |", "|---|---|---|"]
    for c in sorted(_ALL, key=lambda c: c.name):
        lines.append(f"| `{c.name}` | {', '.join(sorted(c.kinds))} | {c.meaning} |")
    return "\n".join(lines) + "\n"
