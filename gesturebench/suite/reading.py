"""Suite files as plain data: YAML read with the line of every key, and ``${VAR}`` expanded.

Why apart from the schema (:mod:`gesturebench.suite.model`): reading a file safely (size, encoding,
aliases, tags, nesting) and remembering where each key stands is one job; what the keys mean is
another. Every problem is a one-line :class:`SuiteError` that starts with ``file:line:``.
The command line reads ``KEY=VALUE`` values with :func:`parse_value`, so that ``2``, ``0.5``,
``true`` or ``[a, b]`` mean there what they mean in a suite.
"""

from __future__ import annotations

import datetime
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gesturebench.errors import GestureBenchError

__all__ = ["MAX_ALIAS_VALUES", "MAX_DEPTH", "MAX_SUITE_BYTES", "Path_", "SuiteError",
           "format_path", "load_yaml_mapping", "parse_value", "substitute_env"]

_ENV = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")


class SuiteError(GestureBenchError):
    """A suite file is invalid; the message starts with ``file:line:``."""


#: where a value stands in the suite: keys and list positions, e.g. ``("experiments", 0, "name")``
Path_ = tuple[str | int, ...]


#: A suite that uses anchors for shared options repeats a few hundred values at most; a YAML
#: "billion laughs" file repeats billions. Alias expansion past this bound is refused.
MAX_ALIAS_VALUES = 10_000
MAX_DEPTH = 64  #: nesting of mappings and lists
MAX_SUITE_BYTES = 4 << 20
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_PLAIN_TYPES = (str, int, float, bool, type(None))


@dataclass
class _Budget:
    """Nodes already built (a second visit is an alias expanding) and the current branch."""

    seen: set[int] = field(default_factory=set)
    branch: set[int] = field(default_factory=set)
    expanded: int = 0


def _construct(node: yaml.Node, path: Path_, lines: dict[Path_, int],
               loader: yaml.SafeLoader, budget: _Budget | None = None) -> Any:
    """Build Python data from a composed YAML node, recording the line of every key path.

    Only plain data: mappings with plain keys (``<<`` merges included), lists, strings,
    numbers, booleans and null (a date stays the text it was written as). Aliases may repeat
    at most :data:`MAX_ALIAS_VALUES` values in all, and never contain themselves."""
    budget = budget if budget is not None else _Budget()
    line = node.start_mark.line + 1
    lines.setdefault(path, line)
    where = f"{{file}}:{line}: {format_path(path)}"
    if id(node) in budget.branch:
        raise SuiteError(f"{where}: a YAML alias that contains itself")
    if id(node) in budget.seen:
        budget.expanded += 1
        if budget.expanded > MAX_ALIAS_VALUES:
            raise SuiteError(f"{where}: YAML aliases expand to more than {MAX_ALIAS_VALUES} "
                             "values; refused (write the repeated part out, or alias less)")
    budget.seen.add(id(node))
    if len(path) > MAX_DEPTH:
        raise SuiteError(f"{where}: nested more than {MAX_DEPTH} levels deep")
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
        if node.tag not in (_MAP_TAG, _SEQ_TAG):
            raise SuiteError(f"{where}: unsupported YAML tag {node.tag!r}")
        budget.branch.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                return [_construct(v, path + (i,), lines, loader, budget)
                        for i, v in enumerate(node.value)]
            return _construct_mapping(node, path, lines, loader, budget)
        finally:
            budget.branch.discard(id(node))
    try:
        value = loader.construct_object(node, deep=True)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SuiteError(f"{where}: {problem}") from None
    if isinstance(value, (datetime.date, datetime.datetime)):
        return node.value  # `seed: 2024-01-01` means the text, not a timestamp
    if not isinstance(value, _PLAIN_TYPES):
        raise SuiteError(f"{where}: unsupported YAML value of type {type(value).__name__} "
                         f"({node.tag})")
    return value


def _construct_mapping(node: yaml.MappingNode, path: Path_, lines: dict[Path_, int],
                       loader: yaml.SafeLoader, budget: _Budget) -> dict[str, Any]:
    merged: dict[str, Any] = {}
    out: dict[str, Any] = {}
    for key_node, value_node in node.value:
        line = key_node.start_mark.line + 1
        if key_node.tag == _MERGE_TAG:  # `<<: *defaults` (explicit keys win)
            sources = value_node.value if isinstance(value_node, yaml.SequenceNode) \
                else [value_node]
            for source in sources:
                value = _construct(source, path, lines, loader, budget)
                if not isinstance(value, dict):
                    raise SuiteError(f"{{file}}:{line}: {format_path(path)}: `<<` merges a "
                                     f"mapping, not {type(value).__name__}")
                for k, v in value.items():
                    merged.setdefault(k, v)
            continue
        if not isinstance(key_node, yaml.ScalarNode):
            raise SuiteError(f"{{file}}:{line}: {format_path(path)}: a key must be a plain "
                             "name, not a list or a mapping")
        key = str(_construct(key_node, path + ("<key>",), {}, loader, budget))
        lines[path + (key,)] = line
        if key in out:
            raise SuiteError(f"{{file}}:{line}: {format_path(path + (key,))}: duplicate key")
        out[key] = _construct(value_node, path + (key,), lines, loader, budget)
    return {**{k: v for k, v in merged.items() if k not in out}, **out}


def format_path(path: Path_) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top)"



def substitute_env(obj: Any, path: Path_, lines: dict[Path_, int], unresolved: list,
                    strict: bool, file: Path) -> Any:
    if isinstance(obj, dict):
        return {k: substitute_env(v, path + (k,), lines, unresolved, strict, file)
                for k, v in obj.items()}
    if isinstance(obj, list):
        return [substitute_env(v, path + (i,), lines, unresolved, strict, file)
                for i, v in enumerate(obj)]
    if not isinstance(obj, str) or "${" not in obj:
        return obj

    rest = _ENV.sub("", obj)
    bad = next((m.group(0) for m in _ENV.finditer(obj) if "${" in (m.group(2) or "")), None)
    if bad is not None or "${" in rest:
        shown = bad or rest[rest.index("${"):][:40]
        raise SuiteError(f"{file}:{lines.get(path, 0)}: {format_path(path)}: {shown!r} is not "
                         "a variable this reads: write ${VAR} or ${VAR:-default} (a default "
                         "holds no '}' and no '${')")

    def repl(m: re.Match[str]) -> str:
        var, default = m.group(1), m.group(2)
        value = os.environ.get(var) or default
        if value is None:
            line = lines.get(path, 0)
            if strict:
                raise SuiteError(f"{file}:{line}: {format_path(path)}: environment variable "
                                 f"{var} is not set (export {var}=/path/to/data)")
            unresolved.append((var, line))
            return m.group(0)
        return value

    return _ENV.sub(repl, obj)


def _read_text(path: Path) -> str:
    """The suite's text: UTF-8, at most :data:`MAX_SUITE_BYTES`; one-line errors."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_SUITE_BYTES + 1)
    except OSError as exc:
        raise SuiteError(f"{path}: cannot read suite: "
                         f"{(exc.strerror or str(exc)).lower()}") from None
    if len(data) > MAX_SUITE_BYTES:
        raise SuiteError(f"{path}: larger than {MAX_SUITE_BYTES >> 20} MiB: not a suite file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise SuiteError(f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                         "save the suite as UTF-8") from None


def load_yaml_mapping(path: Path) -> tuple[dict[str, Any], dict[Path_, int]]:
    """``(data, lines)``: the suite file's top-level mapping as plain data, and the line of
    every key path in it. ``${VAR}`` is left as written (see :func:`substitute_env`)."""
    text = _read_text(path)
    lines: dict[Path_, int] = {}
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        position = getattr(exc, "position", None)  # a ReaderError (a control character)
        line = f":{mark.line + 1}" if mark else (
            f":{text.count(chr(10), 0, position) + 1}" if isinstance(position, int) else "")
        at = text.splitlines()[mark.line:mark.line + 1] if mark else []
        hint = ('; inside { } a ${VAR} value is quoted: root: "${VAR}" (its braces are '
                "YAML's otherwise)") if at and "${" in at[0] else ""
        raise SuiteError(f"{path}{line}: invalid YAML: {_problem(exc)}{hint}") from None
    except RecursionError:  # the line where reading stopped: where the nesting ran too deep
        raise SuiteError(f"{path}:{loader.get_mark().line + 1}: invalid YAML: nested too "
                         "deeply") from None
    finally:
        loader.dispose()
    if node is None:
        raise SuiteError(f"{path}:1: the suite is empty")
    try:
        raw = _construct(node, (), lines, yaml.SafeLoader(""))
    except SuiteError as exc:
        raise SuiteError(str(exc).replace("{file}", str(path))) from None
    except RecursionError:
        raise SuiteError(f"{path}: invalid YAML: nested too deeply") from None
    if not isinstance(raw, dict):
        raise SuiteError(f"{path}:1: a suite is a mapping (name, dataset, experiments, ...)")
    return raw, lines


def parse_value(text: str) -> Any:
    """``text`` read as a suite file reads a value: ``2`` an int, ``0.5`` a float, ``true`` a
    bool, ``[a, b]`` a list, ``{k: v}`` a mapping, a date the text it is written as, nothing
    ``None``, anything else a string. ``ValueError`` (its reason, one line) otherwise."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as exc:
        raise ValueError(f"not a YAML value ({_problem(exc)})") from None
    except RecursionError:
        raise ValueError("not a YAML value (nested too deeply)") from None
    if node is None:
        return None
    try:
        return _construct(node, (), {}, yaml.SafeLoader(""))
    except SuiteError as exc:  # "{file}:line: path: reason"
        raise ValueError(str(exc).split(": ", 2)[-1]) from None
    except RecursionError:
        raise ValueError("not a YAML value (nested too deeply)") from None


def _problem(exc: yaml.YAMLError) -> str:
    return getattr(exc, "problem", None) or getattr(exc, "reason", None) or \
        str(exc).splitlines()[0]
