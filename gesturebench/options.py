"""Plugin options: the base model plugins declare theirs with, and the one check of them.

A plugin registers a pydantic model of the options its factory accepts. The core validates a
suite's options against it before any work (``validate`` and ``run`` alike), so a typo fails at
its own file:line with "did you mean", and never hours later inside a stage. Models live in
plugin modules that import no torch, so validation stays cheap.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Mapping
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError

from gesturebench.errors import GestureBenchError
from gesturebench.plugins import did_you_mean
from gesturebench.weights import weights_kind


class PluginOptions(BaseModel):
    """Base of every plugin's options model: unknown keys are errors, values are checked."""

    model_config = ConfigDict(extra="forbid", frozen=True, protected_namespaces=())


def option_problems(model: type[BaseModel] | None, options: dict[str, Any],
                    what: str, plugin: str | None = None
                    ) -> list[tuple[tuple[str | int, ...], str]]:
    """``[(path inside options, message)]`` for every bad option; empty when all are good.

    Unknown keys come first, each with the closest known option, because a misspelt key
    usually also causes the "missing" or "bad value" errors that follow it.
    """
    if model is None:
        return []
    known = sorted(model.model_fields)
    by = f" (plugin {plugin!r})" if plugin else ""
    unknown = [k for k in options if k not in model.model_fields]
    problems: list[tuple[tuple[str | int, ...], str]] = [
        ((k,), f"unknown {what} option {k!r}{did_you_mean(k, known)}{by}; known: "
               f"{', '.join(known) or '(none)'}") for k in unknown]
    try:
        model.model_validate({k: v for k, v in options.items() if k not in unknown})
    except ValidationError as exc:
        by_loc: dict[tuple[str | int, ...], list[str]] = {}
        for err in exc.errors():  # a union's branches are one option: their messages join
            loc = tuple(p for p in err["loc"] if not is_union_branch(p))
            msg = error_text(err)
            by_loc.setdefault(loc, [])
            if msg not in by_loc[loc]:
                by_loc[loc].append(msg)
        for loc, messages in by_loc.items():
            field = f"option {'.'.join(map(str, loc))}" if loc else "options"
            problems.append((loc, f"{what} {field}: {'; or '.join(messages)}{by}"))
    return problems


def error_text(err: Mapping[str, Any]) -> str:
    """One pydantic error as the user reads it: its message without pydantic's "Value error"
    prefix, and for a value outside a literal's choices (``bf61``, ``al``) the closest one."""
    msg = str(err["msg"]).removeprefix("Value error, ")
    given = err.get("input")
    if err.get("type") == "literal_error" and isinstance(given, str):
        choices = re.findall(r"'([^']*)'", str((err.get("ctx") or {}).get("expected", "")))
        msg += did_you_mean(given, choices)
    return msg


def is_union_branch(part: str | int) -> bool:
    """Whether a pydantic error location part names a union's branch (``str``,
    ``list[str]``, ``literal['all']``, ``function-after[...]``), not a key or an index."""
    return isinstance(part, str) and (part in ("str", "int", "float", "bool", "none")
                                      or "[" in part or part.startswith("function-"))


def refuse_bad_options(kind: str, name: str, options: dict[str, Any]) -> None:
    """The check a suite's options get, for the commands that take a plugin's options on
    the command line (``extract --option``, ``data inspect --set``): the first problem as a
    one-line :class:`GestureBenchError`, before any data is read or model built."""
    from gesturebench.plugins import registry

    entry = registry(kind).get(name)
    problems = option_problems(entry.options_model(), options, f"{kind[:-1]} {name!r}",
                               entry.plugin)
    if problems:
        raise GestureBenchError(problems[0][1])


def resolved_options(model: type[BaseModel] | None, options: dict[str, Any]) -> dict[str, Any]:
    """Every option with its default filled in, as JSON (what a cache key must see, so that
    a changed default re-keys the stages it affects)."""
    if model is None:
        return dict(options)
    return model.model_validate(options).model_dump(mode="json")


#: The ``json_schema_extra`` key with which an option declares that it is a precision, and for
#: which kind of work (:data:`gesturebench.bf16check.WORKS`): the core then refuses an explicit
#: ``bf16`` at plan time, at its file:line, where this machine computes that work wrongly.
PRECISION_OF = "precision_of"


def precision_option(default: Any, work: str, description: str) -> Any:
    """A pydantic ``Field`` for a precision option of ``work`` (``inference``, ``training``,
    ``training-3d``); its value ``"bf16"`` is the explicit request that the core checks."""
    from pydantic import Field

    return Field(default, description=description, json_schema_extra={PRECISION_OF: work})


def precision_fields(model: type[BaseModel] | None) -> dict[str, str]:
    """``{option: work}`` for the options of ``model`` declared by :func:`precision_option`."""
    out: dict[str, str] = {}
    for name, info in (model.model_fields.items() if model is not None else ()):
        extra = info.json_schema_extra
        if isinstance(extra, dict) and isinstance(extra.get(PRECISION_OF), str):
            out[name] = str(extra[PRECISION_OF])
    return out


def check_weights_tag(weights: str,
                      tags: Collection[str] | Callable[[], Collection[str]]) -> str:
    """``weights`` as given when it is ``random``, a file path or one of ``tags``; otherwise a
    ``ValueError`` with "did you mean", for an encoder's ``weights`` validator: a misspelt tag
    (``openia``, ``randon``) then fails at its file:line, not when a stage builds the encoder.
    ``tags`` may be a callable, called only for a tag, where listing them is costly."""
    if weights_kind(weights) != "tag":
        return weights
    known = list(tags() if callable(tags) else tags)
    if weights in known:
        return weights
    use = (f"random, a file path, or one of the tags: {', '.join(known)}" if known else
           "random or a file path (no weights tags)")
    raise ValueError(f"unknown weights {weights!r}{did_you_mean(weights, ['random', *known])}; "
                     f"use {use}")


def check_preset_weights(preset: str | None, weights: str) -> None:
    """A preset is a small random model of the family: no published weights fit it, so a tag
    with a preset (often the default tag, ``weights`` left unset) is a ``ValueError``."""
    if preset is not None and weights_kind(weights) == "tag":
        raise ValueError(f"preset {preset!r} has no pretrained weights, and weights is "
                         f"{weights!r}; use weights: random, or a file saved from a {preset} "
                         "model")
