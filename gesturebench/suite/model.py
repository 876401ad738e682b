"""Suite files: the schema (pydantic v2) and its checks, with ``file:line: key.path: message``.

A suite names a dataset, folds, seeds, a head and a list of experiments; each experiment names a
protocol, encoders and an optional ``grid`` of axes whose cartesian product gives its cells.
``${VAR}`` in a string is replaced by that environment variable (``${VAR:-default}`` too); an
unset variable is an error when the value is needed, and only a note for ``validate`` and
``--dry-run``. Reading the file (YAML with the line of every key, ``${VAR}``) is
:mod:`gesturebench.suite.reading`'s job; this module says what the keys mean.
"""

from __future__ import annotations

import difflib
import itertools
import re
import typing
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from gesturebench.capabilities import DEFAULT
from gesturebench.errors import GestureBenchError
from gesturebench.options import error_text, is_union_branch
from gesturebench.plugins import did_you_mean
from gesturebench.suite.reading import (
    Path_,
    SuiteError,
    format_path,
    load_yaml_mapping,
    substitute_env,
)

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


#: A seed names result folders and seeds numpy, which refuses negative ones.
Seed = Annotated[int, Field(ge=0, strict=True)]


def misspelt_key_hint(wanted: str, given: Iterable[Any]) -> str:
    """`` ('nmae' is given: a misspelling?)`` where a mapping that lacks ``wanted`` has a key
    close to it; a mapping of plugin options takes any key, so none is "unknown"."""
    close = difflib.get_close_matches(wanted, [str(k) for k in given], n=1, cutoff=0.6)
    return f" ({close[0]!r} is given: a misspelling?)" if close else ""


def _distinct(values: Any, what: str) -> Any:
    """A list of seeds, folds, tasks or a grid axis's values runs each once: a repeat is a
    typo (``seeds: [0, 0]`` would count one run twice in a mean ± std), and an empty list
    would run nothing, silently."""
    if isinstance(values, list):
        if not values:
            raise ValueError(f"no {what} listed: name at least one, or leave the key out")
        for i, v in enumerate(values):
            if v in values[:i]:  # by equality: a grid's values may be lists
                raise ValueError(f"{what} {v!r} is listed twice")
    return values


class DatasetConfig(_Open):
    """A suite's ``dataset:``: a registered dataset, its folder, its tasks and its options."""

    name: str = Field(description="a registered dataset (`jigsaws`, `rarp45`, `synthetic`, ...)")
    root: str | None = Field(None, description=(
        "its folder, usually `${JIGSAWS_ROOT}`-style; `synthetic` takes `auto` (generate it "
        "once into the cache). The factory gets it as `root=`; a dry run without it plans "
        "from the catalogue"))
    tasks: list[str] | None = Field(None, description=(
        "the tasks this instance serves; unset: the dataset's default (its tasks)"))

    @field_validator("tasks")
    @classmethod
    def _each_once(cls, v: Any) -> Any:
        return _distinct(v, "task")


class HeadConfig(_Open):
    """A suite's ``head:``: a registered head and its hyper-parameters."""

    name: str | None = Field(None, description=(  # type: ignore[assignment]
        "a registered head; unset: the one whose plugin declares the capability `default` "
        "(`mstcn++`)"))


class EncoderConfig(_Open):
    """An entry of ``encoders:``: a registered encoder and its options, or a combined one."""

    name: str | None = Field(None, description=(  # type: ignore[assignment]
        "a registered encoder; required unless `combine` (a combined entry's name is its "
        "parts' names joined by `+`)"))
    label: str | None = Field(None, description=(
        "the display label (`label: BP-ViT`): in reports (unset: the plugin's registered "
        "`label`, else the name) and in cell names (unset: the name); two entries of one "
        "experiment with the same label are numbered. Never part of a key"))

    @field_validator("label")
    @classmethod
    def _visible_label(cls, v: str | None) -> str | None:
        if v is not None and not v.strip():
            raise ValueError("an empty label would leave its rows unnamed; leave it out for "
                             "the plugin's label")
        return v

    torchrun: int | None = Field(None, ge=1, description=(
        "run this encoder's tune stages under `torchrun --nproc_per_node N` (multi-GPU DDP, "
        "as the paper's two GPUs); unset: in the stage's own process"))
    combine: list[str | EncoderConfig] | None = Field(None, description=(
        "a combined encoder: its parts' features, each extracted and cached exactly as when "
        "the part is used alone, joined per frame (`gesturebench.stages.combine`)"))
    how: Literal["concat"] = Field("concat", description=(
        "how a combined encoder joins its parts' features"))

    @model_validator(mode="after")
    def _name_or_parts(self) -> EncoderConfig:
        if self.combine is None:
            if self.name is None:
                raise ValueError("an encoder needs a name (or combine: [encoder, ...])"
                                 f"{misspelt_key_hint('name', self.options)}")
            return self
        parts = [EncoderConfig(name=p) if isinstance(p, str) else p for p in self.combine]
        if len(parts) < 2 or any(p.combine is not None for p in parts):
            raise ValueError("combine: needs two or more encoders, none of them combined")
        joined = "+".join(str(p.name) for p in parts)
        if self.name not in (None, joined):
            raise ValueError("give an encoder's name or combine, not both")
        self.name = joined
        return self


class ExtractConfig(_Strict):
    """A suite's ``extract:``: how features are extracted."""

    stride: int = Field(1, ge=1, description=(
        "a feature every `stride` frames; the labels are subsampled alike (part of the "
        "features key)"))
    batch_size: int = Field(32, ge=1, description=(
        "frames (or clips) per `encode()` call: speed only, never in a key"))
    precision: Literal["auto", "fp32", "bf16"] = Field("auto", description=(
        "`auto`: bf16 autocast on GPUs, and on CPUs with native bf16 whose bf16 inference "
        "kernels pass this machine's self-test (`gesturebench.bf16check`), fp32 elsewhere; an "
        "explicit `bf16` that fails the self-test is refused at its line; the resolved value "
        "is part of the features key"))
    workers: int | None = Field(None, ge=1, description=(
        "video decoder processes: speed only, never in a key; unset: from the cores and the "
        "device"))


class ExecutorConfig(_Open):
    """A suite's ``executor:``: where stages run."""

    name: str | None = Field(None, description=(  # type: ignore[assignment]
        "a registered executor; unset: the one whose plugin declares the capability "
        "`default` (`local`)"))


class ScoringConfig(_Strict):
    """How a cell's head is sized and its predictions scored. The defaults are the settled
    definitions (``gesturebench.metrics``); the paper's code used ``classes: dataset`` (its
    MS-TCN++ has the dataset's 15 JIGSAWS classes on every task), ``segment_end:
    last-frame`` (MS-TCN2's ``eval.py`` ends the last segment at ``len - 1``) and ``empty:
    0`` (its F1 is ``nan_to_num(0/0)`` when there is nothing to score)."""

    classes: Literal["task", "dataset"] = Field("task", description=(
        "the head's classes: the task's gestures, or at least the dataset's whole label space "
        "(`Dataset.full_vocabulary()`: JIGSAWS' 15, the code's MS-TCN++); the extra classes "
        "are never a target; not for a head that matches label texts"))
    segment_end: Literal["exclusive", "last-frame"] = Field("exclusive", description=(
        "where a video's last segment ends for edit/F1: `len`, or `len - 1` as MS-TCN2's "
        "`eval.py`"))
    empty: Literal[100, 0] = Field(100, description=(
        "the score of a metric with nothing to score (no scored frame, no segment on either "
        "side); the code's F1 gives 0"))

    def changed(self) -> dict[str, Any]:
        """The settings that differ from the defaults (only these enter stage keys)."""
        return self.model_dump(exclude_defaults=True)


FoldsSpec = Literal["all"] | list[str]


class ExperimentConfig(_Strict):
    """An entry of ``experiments:``. Its ``dataset``, ``head``, ``extract``, ``scoring``,
    ``seeds`` and ``folds`` replace the suite's, whole."""

    name: str = Field(description=(
        "letters, digits, `-`, `_`, `.`; it names the experiment's cells and result folders"))
    protocol: str = Field(description=(
        "a registered protocol (`within-task`, `zero-shot`, `cross-task`, ...)"))
    table: str | None = Field(None, description=(
        "a tag for report layouts: a layout claims the experiments whose tag it knows (the "
        "built-in `paper` layout: `\"1\"` to `\"7\"`, the paper's tables); an untagged or "
        "unclaimed experiment gets a generic table of its own (rows: its conditions; columns: "
        "task × metric)"))
    encoders: list[str | EncoderConfig] = Field(description=(
        "encoder names or encoder mappings; at least one"))

    @field_validator("table", mode="before")
    @classmethod
    def _table_tag(cls, v: Any) -> Any:  # `table: 1` is the paper's Table 1, as `"1"`
        return str(v) if isinstance(v, int) and not isinstance(v, bool) else v
    grid: dict[str, list[Any]] = Field(default_factory=dict, description=(
        "protocol options whose cartesian product gives the experiment's conditions; an axis "
        "must be an option of the protocol's options model"))
    options: dict[str, Any] = Field(default_factory=dict, description=(
        "protocol options fixed for every condition"))
    dataset: DatasetConfig | None = Field(None, description=(
        "this experiment's dataset; unset: the suite's"))
    tasks: list[str] | None = Field(None, description=(
        "the tasks it evaluates; unset: every task of the dataset"))
    head: HeadConfig | None = Field(None, description=(
        "this experiment's head; unset: the suite's. Two experiments with different heads on "
        "the same encoders compare heads on the same features, extracted once"))
    extract: ExtractConfig | None = Field(None, description=(
        "this experiment's extraction; unset: the suite's"))
    scoring: ScoringConfig | None = Field(None, description=(
        "this experiment's scoring; unset: the suite's"))
    seeds: list[Seed] | None = Field(None, description=(
        "this experiment's seeds; unset: the suite's"))
    folds: FoldsSpec | None = Field(None, description=(
        "this experiment's folds; unset: the suite's"))

    @field_validator("encoders")
    @classmethod
    def _non_empty(cls, v: list[Any]) -> list[Any]:
        if not v:
            raise ValueError("at least one encoder is required")
        seen: list[Any] = []
        for i, entry in enumerate(v):  # the same entry twice would be one row, shown twice
            same = (EncoderConfig(name=entry) if isinstance(entry, str) else entry).model_dump()
            if same in seen:
                raise ValueError(f"encoders[{i}] repeats encoders[{seen.index(same)}], options "
                                 "and label alike; give one of them other options or remove it")
            seen.append(same)
        return v

    @field_validator("seeds", "folds", "tasks")
    @classmethod
    def _each_once(cls, v: Any, info: Any) -> Any:
        return _distinct(v, info.field_name[:-1])

    @field_validator("grid")
    @classmethod
    def _values_once(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for axis, values in v.items():
            _distinct(values, f"{axis} value")
        return v

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", v):
            raise ValueError("a letter or digit, then letters, digits, '-', '_' or '.' (it names "
                             "a folder of the run)")
        return v


class SuiteConfig(_Strict):
    """A suite file: its experiments and what they share."""

    name: str = Field(description=(
        "the suite's name; its run folder is `runs/<name>` unless `run --out` says otherwise "
        "(so no `/`, at most 100 characters)"))
    description: str = Field("", description="free text")
    dataset: DatasetConfig = Field(description="the dataset of every experiment that names none")
    folds: FoldsSpec = Field("all", description=(
        "the folds that run; a name the dataset does not have is an error with \"did you "
        "mean\""))
    seeds: list[Seed] = Field(default_factory=lambda: [0], description=(
        "every cell runs once per seed (tuning and head training); each a whole number >= 0"))
    head: HeadConfig = Field(default_factory=HeadConfig, description=(
        "the head of every experiment that names none"))
    extract: ExtractConfig = Field(default_factory=ExtractConfig, description=(
        "how features are extracted"))
    scoring: ScoringConfig = Field(default_factory=ScoringConfig, description=(
        "how heads are sized and predictions scored"))
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig, description=(
        "where stages run; `run --executor NAME` replaces it, `run --executor-option "
        "KEY=VALUE` adds options"))
    device: Literal["auto", "cpu", "cuda"] = Field("auto", description=(
        "where models run (`auto`: CUDA when present); `run --device` overrides"))
    experiments: list[ExperimentConfig] = Field(description=(
        "the experiments; their names are unique"))

    @field_validator("seeds", "folds")
    @classmethod
    def _each_once(cls, v: Any, info: Any) -> Any:
        return _distinct(v, info.field_name[:-1])

    @field_validator("name")
    @classmethod
    def _folder_name(cls, v: str) -> str:  # the default run folder is runs/<name>
        if not v.strip(". ") or any(c in "/\\" or ord(c) < 32 for c in v) or len(v) > 100:
            raise ValueError("the suite name is its run folder's name: at most 100 characters, "
                             "no '/', '\\', control characters, and not only dots")
        return v

    @field_validator("experiments")
    @classmethod
    def _unique(cls, v: list[ExperimentConfig]) -> list[ExperimentConfig]:
        if not v:
            raise ValueError("no experiment listed: a suite runs at least one")
        seen: set[str] = set()
        for e in v:
            if e.name in seen:
                raise ValueError(f"experiment name {e.name!r} is used twice")
            seen.add(e.name)
        return v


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
        return SuiteError(f"{self.where(path)}: {format_path(path)}: {message}")

    def experiments(self) -> Iterator[tuple[int, ExperimentConfig]]:
        yield from enumerate(self.config.experiments)


def load_suite(path: str | Path, *, strict_env: bool = True, check_plugins: bool = True) -> Suite:
    """Parse and validate a suite file. Every error is a one-line :class:`SuiteError`."""
    path = Path(path)
    raw, lines = load_yaml_mapping(path)
    unresolved: list[tuple[str, int]] = []
    shared = {k: v for k, v in raw.items() if not is_extension_key(k)}  # anchors' holders
    data = substitute_env(shared, (), lines, unresolved, strict_env, path)
    try:
        config = SuiteConfig.model_validate(data)
    except ValidationError as exc:
        schema = _validation_error(exc, path, lines)
        # Unknown keys alone still let the rest be checked, so that every typo of the file
        # is reported in one go, each at its own line.
        rest = _without_unknown_keys(data, exc) if check_plugins else None
        if rest is not None:
            try:
                load_checked(SuiteConfig.model_validate(rest), path, lines, raw, unresolved,
                             check_plugins)
            except SuiteError as more:
                raise SuiteError(f"{schema}\n{more}") from None
            except (ValidationError, GestureBenchError):
                pass
        raise schema from None
    return load_checked(config, path, lines, raw, unresolved, check_plugins)


def is_extension_key(key: Any) -> bool:
    """A top-level ``x-...`` key: a place for YAML anchors that no model reads."""
    return isinstance(key, str) and key.startswith("x-")


def load_checked(config: SuiteConfig, path: Path, lines: dict[Path_, int], raw: dict[str, Any],
                 unresolved: list[tuple[str, int]], check_plugins: bool) -> Suite:
    suite = Suite(config, path, lines, raw, unresolved)
    _fill_defaults(suite)
    _check_grid(suite)
    _check_contradictions(suite)
    if check_plugins:
        check_plugin_names(suite)
    return suite


def _without_unknown_keys(data: Any, exc: ValidationError) -> Any:
    """``data`` without the keys the schema rejected as unknown; ``None`` if other errors."""
    import copy

    if any(e["type"] != "extra_forbidden" for e in exc.errors()):
        return None
    out = copy.deepcopy(data)
    for err in exc.errors():
        node = out
        loc = [p for p in err["loc"] if not (isinstance(p, str) and (
            p in ("str", "list[str]", "EncoderConfig") or p.startswith(("function-",
                                                                       "literal["))))]
        for part in loc[:-1]:
            node = node[part]
        node.pop(loc[-1], None)
    return out


def _model_at(loc: Path_) -> type[BaseModel] | None:
    """The schema model that the mapping at ``loc`` is validated against."""
    model: type[BaseModel] | None = SuiteConfig
    for part in loc:
        if model is None or isinstance(part, int):
            continue
        info = model.model_fields.get(str(part))
        if info is None:
            return None
        model = _inner_model(info.annotation)
    return model


def _inner_model(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _inner_model(arg)
        if found is not None:
            return found
    return None


def _line(lines: dict[Path_, int], loc: Path_) -> int:
    return next((lines[loc[:n]] for n in range(len(loc), -1, -1) if loc[:n] in lines), 1)


def _plainly_other_branch(err: Any) -> bool:
    """A union branch's type error for a value that is plainly of the other branch (a
    mapping or a list where a string or a literal was one choice): noise beside the errors
    of the branch it is."""
    raw = err["loc"]
    return (bool(raw) and is_union_branch(raw[-1]) and isinstance(err.get("input"), (dict, list))
            and err["type"] in ("string_type", "literal_error"))


def _validation_error(exc: ValidationError, path: Path, lines: dict[Path_, int]) -> SuiteError:
    """Every schema problem, one line each; unknown keys first (a misspelt key is usually
    also the cause of the "missing" error that follows it)."""
    unknown: list[str] = []
    other: dict[Path_, list[str]] = {}  # a union's branches at one key: one line
    meant: set[Path_] = set()  # keys an unknown key was probably meant to be
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    for err in errors:
        if _plainly_other_branch(err):
            continue
        loc: Path_ = tuple(p for p in err["loc"]
                           if not (is_union_branch(p) or p == "EncoderConfig"))
        if err["type"] == "extra_forbidden":
            model = _model_at(loc[:-1])
            known = sorted(model.model_fields) if model is not None else []
            meant.update(loc[:-1] + (k,) for k in
                         difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.5))
            unknown.append(f"{path}:{_line(lines, loc)}: {format_path(loc)}: unknown key "
                           f"{loc[-1]!r}{did_you_mean(str(loc[-1]), known)}")
            continue
        if err["type"] == "missing":
            if loc in meant:
                continue
            msg = f"missing required key {loc[-1]!r}"
            given = err.get("input")
            if isinstance(given, dict):  # a mapping that takes plugin options: no unknown key
                msg += misspelt_key_hint(str(loc[-1]), given)
        else:
            msg = error_text(err)
        if msg not in other.setdefault(loc, []):
            other[loc].append(msg)
    joined = [f"{path}:{_line(lines, loc)}: {format_path(loc)}: {'; or '.join(msgs)}"
              for loc, msgs in other.items()]
    return SuiteError("\n".join(dict.fromkeys(unknown + joined)))


def _fill_defaults(suite: Suite) -> None:
    """A head or executor left unnamed is the one a plugin declares as the default."""
    from gesturebench.plugins import registry

    cfg = suite.config
    for head, at in [(cfg.head, ("head",))] + [(e.head, ("experiments", i, "head"))
                                               for i, e in suite.experiments() if e.head]:
        if head.name is None:
            head.name = _default(registry("heads"), suite, at)
    if cfg.executor.name is None:
        cfg.executor.name = _default(registry("executors"), suite, ("executor",))


def _default(reg: Any, suite: Suite, at: Path_) -> str:
    names = [e.name for e in reg if DEFAULT in e.capabilities]
    if len(names) != 1:
        raise suite.error(at, f"name a {reg.kind[:-1]}: installed plugins declare "
                              f"{len(names)} defaults ({', '.join(names) or 'none'})")
    return names[0]


#: Protocol options an encoder entry may set for its own cells (the planner hands them to the
#: protocol): ``tuning_users: paper`` on one encoder runs the code's leak for that row only.
ENCODER_PROTOCOL_OPTIONS = ("tuning_users",)


def condition_options(point: dict[str, Any], entry: EncoderConfig) -> dict[str, Any]:
    """The protocol options of one cell: the grid point's, with those the encoder entry sets
    for its own cells (``validate`` refused a different experiment value)."""
    return {**point, **{k: entry.options[k] for k in ENCODER_PROTOCOL_OPTIONS
                        if k in entry.options}}


def _check_contradictions(suite: Suite) -> None:
    """An option set on an encoder entry and, differently, on its experiment (``options`` or a
    ``grid`` value) is a contradiction: the planner would have to drop one value silently."""
    problems = []
    for i, exp in suite.experiments():
        for j, enc in enumerate(exp.encoders):
            if isinstance(enc, str) or enc.combine is not None:
                continue
            for key in ENCODER_PROTOCOL_OPTIONS:
                if key not in enc.options:
                    continue
                mine = enc.options[key]
                theirs: list[tuple[Path_, Any]] = []
                if key in exp.options:
                    theirs.append((("experiments", i, "options", key), exp.options[key]))
                theirs += [(("experiments", i, "grid", key, k), v)
                           for k, v in enumerate(exp.grid.get(key, ()))]
                for at, value in theirs:
                    if value != mine:
                        problems.append(str(suite.error(
                            ("experiments", i, "encoders", j, key),
                            f"{key}: {mine} contradicts the experiment's {key}: {value} "
                            f"({suite.where(at)}); set it in one place")))
                        break
    if problems:
        raise SuiteError("\n".join(problems))


def _check_grid(suite: Suite) -> None:
    problems = []
    for i, exp in suite.experiments():
        for axis, values in exp.grid.items():
            if not values:
                problems.append(str(suite.error(("experiments", i, "grid", axis),
                                                "an axis needs values")))
    if problems:
        raise SuiteError("\n".join(problems))


def check_plugin_names(suite: Suite) -> None:
    """Every plugin name must be registered and every option declared by its plugin; all
    problems are reported at once, one line each, at their own file:line."""
    from gesturebench.options import option_problems
    from gesturebench.plugins import missing_name_message, registry, unknown_message

    problems: list[str] = []

    def entry(kind: str, name: str, at: Path_) -> Any:
        reg = registry(kind)
        if name not in reg:
            problems.append(str(suite.error(at, reg.contested.get(name) or missing_name_message(
                kind[:-1], name, reg.names(), reg.disabled_plugins))))
            return None
        return reg.get(name)

    def check(kind: str, name: str, options: dict[str, Any], at: Path_, name_at: Path_,
              grid: dict[str, list[Any]] | None = None) -> None:
        found = entry(kind, name, name_at)
        if found is None:
            return
        try:
            model = found.options_model()
        except GestureBenchError as exc:
            problems.append(str(suite.error(name_at, str(exc))))
            return
        what = f"{kind[:-1]} {name!r}"
        for loc, message in option_problems(model, options, what, found.plugin):
            problems.append(str(suite.error(at + loc, message)))
        for axis, values in (grid or {}).items():
            if model is not None and axis not in model.model_fields:
                problems.append(str(suite.error(
                    at[:-1] + ("grid", axis),
                    unknown_message(f"axis of protocol {name!r}:", axis,
                                    sorted(model.model_fields)))))
                continue
            for j, value in enumerate(values):
                for loc, message in option_problems(model, {axis: value}, what, found.plugin):
                    problems.append(str(suite.error(at[:-1] + ("grid", axis, j) + loc[1:],
                                                    message)))

    def check_dataset(d: DatasetConfig, at: Path_) -> None:
        options = d.options
        for key in ("root", "tasks"):
            if getattr(d, key) is not None:
                options[key] = getattr(d, key)
        check("datasets", d.name, options, at, at + ("name",))

    def check_head(head: HeadConfig, at: Path_) -> None:
        check("heads", head.name, head.options, at, at + ("name",))

    cfg = suite.config
    check_dataset(cfg.dataset, ("dataset",))
    check_head(cfg.head, ("head",))
    check("executors", cfg.executor.name, cfg.executor.options, ("executor",),
          ("executor", "name"))
    for i, exp in suite.experiments():
        at_exp: Path_ = ("experiments", i)
        check("protocols", exp.protocol, exp.options, at_exp + ("options",),
              at_exp + ("protocol",), grid=exp.grid)
        for j, enc in enumerate(exp.encoders):
            at: Path_ = at_exp + ("encoders", j)
            if isinstance(enc, str):
                check("encoders", enc, {}, at, at)
            elif enc.combine is not None:
                for k, (raw, part) in enumerate(zip(enc.combine, combine_parts(enc),
                                                    strict=True)):
                    check("encoders", part.name, part.options, at + ("combine", k),
                          at + ("combine", k) + (() if isinstance(raw, str) else ("name",)))
                problems.extend(str(suite.error(at + (key,), f"unknown key {key!r} of a "
                                                "combined encoder; known: combine, how, label"))
                                for key in enc.options)
            else:
                check("encoders", enc.name, enc.options, at, at + ("name",))
        if exp.head:
            check_head(exp.head, at_exp + ("head",))
        if exp.dataset:
            check_dataset(exp.dataset, at_exp + ("dataset",))
    problems.extend(fold_problems(suite))
    if problems:
        raise SuiteError("\n".join(dict.fromkeys(problems)))


def bf16_requests(suite: Suite) -> list[tuple[Path_, str]]:
    """``(path, work)`` of every explicit ``bf16`` in the suite: ``extract.precision``
    (inference) and the plugin options declared as precisions
    (:func:`gesturebench.options.precision_option`), so that the planner can refuse, at its
    file:line, a bf16 that this machine computes wrongly."""
    from gesturebench.options import precision_fields
    from gesturebench.plugins import registry

    out: list[tuple[Path_, str]] = []

    def declared(kind: str, name: str | None, options: dict[str, Any], at: Path_) -> None:
        reg = registry(kind)
        if name is None or name not in reg:
            return
        try:
            model = reg.get(name).options_model()
        except GestureBenchError:
            return
        for option, work in precision_fields(model).items():
            value = options.get(option, model.model_fields[option].default)
            if value == "bf16":
                out.append((at + (option,), work))

    cfg = suite.config
    if cfg.extract.precision == "bf16":
        out.append((("extract", "precision"), "inference"))
    declared("heads", cfg.head.name, cfg.head.options, ("head",))
    for i, exp in suite.experiments():
        at_exp: Path_ = ("experiments", i)
        if exp.extract is not None and exp.extract.precision == "bf16":
            out.append((at_exp + ("extract", "precision"), "inference"))
        if exp.head:
            declared("heads", exp.head.name, exp.head.options, at_exp + ("head",))
        for j, enc in enumerate(exp.encoders):
            at: Path_ = at_exp + ("encoders", j)
            if isinstance(enc, str):
                declared("encoders", enc, {}, at)
            elif enc.combine is not None:
                for k, part in enumerate(combine_parts(enc)):
                    declared("encoders", part.name, part.options, at + ("combine", k))
            else:
                declared("encoders", enc.name, enc.options, at)
    return out


def fold_problems(suite: Suite) -> list[str]:
    """Fold names that the dataset's catalogue does not know (checked without the data)."""
    out = []
    for i, exp in suite.experiments():
        spec = exp.folds if exp.folds is not None else suite.config.folds
        if spec == "all":
            continue
        dcfg = exp.dataset or suite.config.dataset
        known = catalogue_folds(dcfg, exp.protocol)
        if known is None:
            continue
        at: Path_ = ("experiments", i, "folds") if exp.folds is not None else ("folds",)
        for j, name in enumerate(spec):
            if name not in known:
                out.append(str(suite.error(at + (j,), f"unknown fold {name!r}"
                                           f"{did_you_mean(name, sorted(known))}; known: "
                                           f"{', '.join(sorted(known))}")))
    return out


def dataset_plugin_options(options: dict[str, Any],
                           tasks: Sequence[str] | None) -> dict[str, Any]:
    """The keyword arguments of a dataset's factory (or catalogue) besides ``root``: the one
    place they are assembled, for the planner, the worker and the suite's own checks."""
    out = dict(options)
    if tasks is not None:
        out["tasks"] = list(tasks)
    return out


def catalogue_folds(dcfg: DatasetConfig, protocol: str | None = None) -> set[str] | None:
    """Fold names from the dataset's declared catalogue (as ``protocol`` names them: a
    protocol may make folds of its own), or ``None`` if it has none."""
    from gesturebench.plugins import registry

    reg = registry("datasets")
    if dcfg.name not in reg or reg.get(dcfg.name).catalogue is None:
        return None
    options = dataset_plugin_options(dcfg.options, dcfg.tasks)
    try:
        catalogue = open_catalogue(dcfg.name, options)
        if protocol is not None and protocol in registry("protocols"):
            made = registry("protocols").create(protocol)
            return {n for t in catalogue.tasks for n in made.fold_names(catalogue, t)}
        return {f.name for t in catalogue.tasks for f in catalogue.folds(t)}
    except Exception:  # a bad option (or a broken protocol) is reported by its own check
        return None


def open_catalogue(name: str, options: dict[str, Any]) -> Any:
    """The dataset's no-data catalogue, as its plugin declared it."""
    from gesturebench.plugins import _import_ref, registry

    factory = registry("datasets").get(name).catalogue
    if isinstance(factory, str):
        factory = _import_ref(factory)
    return factory(**options)


# --------------------------------------------------------------------------------------------
# Helpers used by the planner
# --------------------------------------------------------------------------------------------


def encoder_entries(exp: ExperimentConfig) -> list[EncoderConfig]:
    return [EncoderConfig(name=e) if isinstance(e, str) else e for e in exp.encoders]


def combine_parts(entry: EncoderConfig) -> list[EncoderConfig]:
    """The encoders a combined entry joins, as entries of their own."""
    return [EncoderConfig(name=p) if isinstance(p, str) else p for p in entry.combine or ()]


def grid_points(exp: ExperimentConfig) -> list[dict[str, Any]]:
    """The cartesian product of the grid axes, each merged over the fixed options."""
    axes = list(exp.grid)
    points = []
    for combo in itertools.product(*(exp.grid[a] for a in axes)):
        point = dict(exp.options)
        point.update(zip(axes, combo, strict=True))
        points.append(point)
    return points or [dict(exp.options)]
