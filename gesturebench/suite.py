"""Suite files: the YAML schema (pydantic v2) and loading with ``file:line: key.path: message``.

A suite names a dataset, folds, seeds, a head and a list of experiments; each experiment names a
protocol, encoders and an optional ``grid`` of axes whose cartesian product gives its cells.
``${VAR}`` in a string is replaced by that environment variable (``${VAR:-default}`` too); an
unset variable is an error when the value is needed, and only a note for ``validate`` and
``--dry-run``.
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gesturebench.errors import GestureBenchError

_ENV = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")
_RANGE = re.compile(r"^G(\d+)\s*-\s*G?(\d+)$")


class SuiteError(GestureBenchError):
    """A suite file is invalid; the message starts with ``file:line:``."""


# --------------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False)


class _Open(BaseModel):
    """A plugin entry: ``name`` plus the plugin's own options (checked by the plugin)."""

    model_config = ConfigDict(extra="allow")
    name: str

    @property
    def options(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class DatasetConfig(_Open):
    root: str | None = None
    tasks: list[str] | None = None


class HeadConfig(_Open):
    name: str = "mstcn++"


class EncoderConfig(_Open):
    label: str | None = None  #: display name in reports (e.g. ``BP-ViT``)
    #: tune under ``torchrun --nproc_per_node N`` (multi-GPU DDP, as the paper's two GPUs)
    torchrun: int | None = Field(None, ge=1)


class ExtractConfig(_Strict):
    stride: int = Field(1, ge=1)
    batch_size: int = Field(32, ge=1)
    precision: Literal["auto", "fp32", "bf16"] = "auto"


class ExecutorConfig(_Open):
    name: str = "local"


FoldsSpec = Literal["all"] | list[str]


class ExperimentConfig(_Strict):
    name: str
    protocol: str
    table: str | None = None  #: the paper table this experiment reproduces (for `report`)
    encoders: list[str | EncoderConfig]
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    options: dict[str, Any] = Field(default_factory=dict)  #: fixed protocol options
    dataset: DatasetConfig | None = None
    tasks: list[str] | None = None
    head: HeadConfig | None = None
    extract: ExtractConfig | None = None
    seeds: list[int] | None = None
    folds: FoldsSpec | None = None

    @field_validator("encoders")
    @classmethod
    def _non_empty(cls, v: list[Any]) -> list[Any]:
        if not v:
            raise ValueError("at least one encoder is required")
        return v

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", v):
            raise ValueError("use letters, digits, '-', '_' or '.' only")
        return v


class SuiteConfig(_Strict):
    name: str
    description: str = ""
    dataset: DatasetConfig
    folds: FoldsSpec = "all"
    seeds: list[int] = Field(default_factory=lambda: [0])
    head: HeadConfig = Field(default_factory=lambda: HeadConfig(name="mstcn++"))
    extract: ExtractConfig = Field(default_factory=ExtractConfig)
    executor: ExecutorConfig = Field(default_factory=lambda: ExecutorConfig(name="local"))
    device: Literal["auto", "cpu", "cuda"] = "auto"
    experiments: list[ExperimentConfig]

    @field_validator("experiments")
    @classmethod
    def _unique(cls, v: list[ExperimentConfig]) -> list[ExperimentConfig]:
        seen: set[str] = set()
        for e in v:
            if e.name in seen:
                raise ValueError(f"experiment name {e.name!r} is used twice")
            seen.add(e.name)
        return v


# --------------------------------------------------------------------------------------------
# Loading with line numbers
# --------------------------------------------------------------------------------------------


Path_ = tuple[str | int, ...]


def _construct(node: yaml.Node, path: Path_, lines: dict[Path_, int],
               loader: yaml.SafeLoader) -> Any:
    """Build Python data from a composed YAML node, recording the line of every key path."""
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key = str(loader.construct_object(key_node, deep=True))
            line = key_node.start_mark.line + 1
            lines[path + (key,)] = line
            if key in out:
                raise SuiteError(f"{{file}}:{line}: {_fmt(path + (key,))}: duplicate key")
            out[key] = _construct(value_node, path + (key,), lines, loader)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, path + (i,), lines, loader) for i, v in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def _fmt(path: Path_) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top)"


@dataclass
class Suite:
    """A validated suite with the line of every key, for later error messages."""

    config: SuiteConfig
    path: Path
    lines: dict[Path_, int]
    raw: dict[str, Any]
    unresolved_env: list[tuple[str, int]] = field(default_factory=list)

    def where(self, path: Path_) -> str:
        """``file:line`` of the longest prefix of ``path`` that has a line."""
        for n in range(len(path), -1, -1):
            if path[:n] in self.lines:
                return f"{self.path}:{self.lines[path[:n]]}"
        return str(self.path)

    def error(self, path: Path_, message: str) -> SuiteError:
        return SuiteError(f"{self.where(path)}: {_fmt(path)}: {message}")

    def experiments(self) -> Iterator[tuple[int, ExperimentConfig]]:
        yield from enumerate(self.config.experiments)


def _substitute_env(obj: Any, path: Path_, lines: dict[Path_, int], unresolved: list,
                    strict: bool, file: Path) -> Any:
    if isinstance(obj, dict):
        return {k: _substitute_env(v, path + (k,), lines, unresolved, strict, file)
                for k, v in obj.items()}
    if isinstance(obj, list):
        return [_substitute_env(v, path + (i,), lines, unresolved, strict, file)
                for i, v in enumerate(obj)]
    if not isinstance(obj, str) or "${" not in obj:
        return obj

    def repl(m: re.Match[str]) -> str:
        var, default = m.group(1), m.group(2)
        value = os.environ.get(var) or default
        if value is None:
            line = lines.get(path, 0)
            if strict:
                raise SuiteError(f"{file}:{line}: {_fmt(path)}: environment variable {var} is "
                                 f"not set (export {var}=/path/to/data)")
            unresolved.append((var, line))
            return m.group(0)
        return value

    return _ENV.sub(repl, obj)


def load_suite(path: str | Path, *, strict_env: bool = True, check_plugins: bool = True) -> Suite:
    """Parse and validate a suite file. Every error is a one-line :class:`SuiteError`."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SuiteError(f"{path}: cannot read suite: {exc.strerror or exc}") from None
    lines: dict[Path_, int] = {}
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SuiteError(f"{path}{line}: invalid YAML: {problem}") from None
    if node is None:
        raise SuiteError(f"{path}:1: the suite is empty")
    try:
        raw = _construct(node, (), lines, yaml.SafeLoader(""))
    except SuiteError as exc:
        raise SuiteError(str(exc).replace("{file}", str(path))) from None
    if not isinstance(raw, dict):
        raise SuiteError(f"{path}:1: a suite is a mapping (name, dataset, experiments, ...)")
    unresolved: list[tuple[str, int]] = []
    data = _substitute_env(raw, (), lines, unresolved, strict_env, path)
    try:
        config = SuiteConfig.model_validate(data)
    except ValidationError as exc:
        raise _validation_error(exc, path, lines) from None
    suite = Suite(config, path, lines, raw, unresolved)
    _check_grid(suite)
    if check_plugins:
        check_plugin_names(suite)
    return suite


def _validation_error(exc: ValidationError, path: Path, lines: dict[Path_, int]) -> SuiteError:
    err = exc.errors()[0]
    loc: Path_ = tuple(p for p in err["loc"] if not (isinstance(p, str) and (
        p in ("str", "list[str]", "EncoderConfig", "literal['all']")
        or p.startswith(("function-", "literal[")))))
    if err["type"] == "extra_forbidden":
        msg = f"unknown key {loc[-1]!r}"
    elif err["type"] == "missing":
        msg = f"missing required key {loc[-1]!r}"
    else:
        msg = err["msg"].removeprefix("Value error, ")
    where = next((lines[loc[:n]] for n in range(len(loc), -1, -1) if loc[:n] in lines), 1)
    return SuiteError(f"{path}:{where}: {_fmt(loc)}: {msg}")


def _check_grid(suite: Suite) -> None:
    for i, exp in suite.experiments():
        for axis, values in exp.grid.items():
            if not values:
                raise suite.error(("experiments", i, "grid", axis), "an axis needs values")
            if axis == "gestures":
                for j, v in enumerate(values):
                    try:
                        parse_gestures(v)
                    except ValueError as exc:
                        raise suite.error(("experiments", i, "grid", axis, j), str(exc)) from None


def check_plugin_names(suite: Suite) -> None:
    """Every encoder, head, dataset, protocol and executor name must be registered."""
    from gesturebench.plugins import registry, unknown_message

    def check(kind: str, name: str, at: Path_) -> None:
        reg = registry(kind)
        if name not in reg:
            raise suite.error(at, unknown_message(kind[:-1], name, reg.names()))

    def check_head(head: HeadConfig, at: Path_) -> None:
        check("heads", head.name, at + ("name",))
        factory = registry("heads").get(head.name).resolve()
        check_options = getattr(factory, "check_options", None)
        if check_options is None:
            return
        for key, value in head.options.items():
            try:
                check_options({key: value})
            except GestureBenchError as exc:
                raise suite.error(at + (key,), str(exc)) from None

    cfg = suite.config
    check("datasets", cfg.dataset.name, ("dataset", "name"))
    check_head(cfg.head, ("head",))
    check("executors", cfg.executor.name, ("executor", "name"))
    for i, exp in suite.experiments():
        check("protocols", exp.protocol, ("experiments", i, "protocol"))
        for j, enc in enumerate(exp.encoders):
            name = enc if isinstance(enc, str) else enc.name
            at: Path_ = ("experiments", i, "encoders", j)
            check("encoders", name, at if isinstance(enc, str) else at + ("name",))
        if exp.head:
            check_head(exp.head, ("experiments", i, "head"))
        if exp.dataset:
            check("datasets", exp.dataset.name, ("experiments", i, "dataset", "name"))
        protocol = registry("protocols").create(exp.protocol)
        for axis in list(exp.grid) + list(exp.options):
            if axis not in protocol.axes:
                key = "grid" if axis in exp.grid else "options"
                raise suite.error(("experiments", i, key, axis),
                                  unknown_message(f"axis of protocol {exp.protocol!r}:", axis,
                                                  list(protocol.axes)))


# --------------------------------------------------------------------------------------------
# Helpers used by the planner
# --------------------------------------------------------------------------------------------


def parse_gestures(value: Any) -> tuple[str, ...] | str | None:
    """``none``/null → None (no tuning); ``all`` → "all"; ``G1-G5`` or a list → ids."""
    if value is None or (isinstance(value, str) and value.lower() == "none"):
        return None
    if isinstance(value, str) and value.lower() == "all":
        return "all"
    items = value if isinstance(value, list) else [value]
    out: list[str] = []
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"a gesture is written like 'G3', not {item!r}")
        m = _RANGE.match(item.strip())
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            if lo > hi:
                raise ValueError(f"empty gesture range {item!r}")
            out.extend(f"G{k}" for k in range(lo, hi + 1))
        elif re.fullmatch(r"G\d+", item.strip()):
            out.append(item.strip())
        else:
            raise ValueError(f"a gesture is written like 'G3' or 'G1-G5', not {item!r}")
    return tuple(dict.fromkeys(out))


def encoder_entries(exp: ExperimentConfig) -> list[EncoderConfig]:
    return [EncoderConfig(name=e) if isinstance(e, str) else e for e in exp.encoders]


def grid_points(exp: ExperimentConfig) -> list[dict[str, Any]]:
    """The cartesian product of the grid axes, each merged over the fixed options."""
    axes = list(exp.grid)
    points = []
    for combo in itertools.product(*(exp.grid[a] for a in axes)):
        point = dict(exp.options)
        point.update(zip(axes, combo, strict=True))
        points.append(point)
    return points or [dict(exp.options)]
