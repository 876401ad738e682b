"""CONTRIBUTING.md keeps up with the code: every hook is documented where it is declared and in
CONTRIBUTING.md, every hook has a ``test_hook_<name>`` test, every registration field, suite key
and record field is documented, and the tutorials' code blocks are the example plugins' files,
line for line."""

from __future__ import annotations

import dataclasses
import inspect
import re
import shlex
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from gesturebench import hookspecs, interfaces
from gesturebench.plugins import DISABLE_ENV, Entry
from gesturebench.suite import model as suite

ROOT = Path(__file__).resolve().parents[1]
CONTRIBUTING = ROOT / "CONTRIBUTING.md"
#: The example plugins that CONTRIBUTING.md's tutorials build, and the module each is about.
EXAMPLES = {"examples/gesturebench-example-encoder": "gesturebench_example_encoder/encoder.py",
            "examples/gesturebench-example-head": "gesturebench_example_head/head.py",
            "examples/gesturebench-example-dataset": "gesturebench_example_dataset/dataset.py",
            "examples/gesturebench-example-protocol": "gesturebench_example_protocol/protocol.py"}
#: ``<!-- file: PATH -->`` right before a fenced block: the block is an excerpt of PATH
_TAGGED_BLOCK = re.compile(r"<!-- file: (?P<path>\S+) -->\n```[\w-]*\n(?P<body>.*?)^```$",
                           re.M | re.S)
_FENCED_BLOCK = re.compile(r"^```(?P<lang>[\w-]*)\n(?P<body>.*?)^```$", re.M | re.S)


def _hookspecs() -> dict[str, object]:
    return {name: fn for name, fn in vars(hookspecs).items()
            if callable(fn) and hasattr(fn, f"{hookspecs.PROJECT}_spec")}


def _signature(fn: object) -> str:
    """``gesturebench_register_encoders(register)``: the name and the parameter names."""
    params = inspect.signature(fn).parameters  # type: ignore[arg-type]
    return f"{fn.__name__}({', '.join(params)})"  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def contributing() -> str:
    return CONTRIBUTING.read_text()


HOOKS = sorted(hookspecs.HOOKS)


def test_there_are_hooks() -> None:
    assert {"gesturebench_register_encoders", "gesturebench_register_heads",
            "gesturebench_register_datasets", "gesturebench_register_protocols",
            "gesturebench_register_executors"} <= set(HOOKS)
    assert sorted(_hookspecs()) == HOOKS  # the list that typo detection uses is every hook


@pytest.mark.parametrize("hook", HOOKS)
def test_hook_is_documented_where_it_is_declared(hook: str) -> None:
    doc = inspect.getdoc(_hookspecs()[hook]) or ""
    assert len(doc.split()) >= 5, f"{hook} in gesturebench/hookspecs.py needs a docstring"


@pytest.mark.parametrize("hook", HOOKS)
def test_hook_is_documented_in_contributing(hook: str, contributing: str) -> None:
    signature = _signature(_hookspecs()[hook])
    assert re.search(rf"^#+ `{re.escape(signature)}`$", contributing, re.M), (
        f"CONTRIBUTING.md needs a heading `{signature}` in its hook reference")


def test_contributing_documents_no_hook_that_does_not_exist(contributing: str) -> None:
    mentioned = set(re.findall(r"\bgesturebench_register_\w+", contributing))
    assert mentioned - set(HOOKS) == set()


def test_contributing_documents_disabling_plugins(contributing: str) -> None:
    assert DISABLE_ENV in contributing


@pytest.mark.parametrize("hook", HOOKS)
def test_hook_has_a_test(hook: str) -> None:
    """datasette's rule: each hook is exercised by a test named ``test_hook_<hook>``."""
    pattern = re.compile(rf"^\s*def test_hook_{hook}\b", re.M)
    files = [p for p in (ROOT / "tests").rglob("test_*.py") if pattern.search(p.read_text())]
    assert files, f"no test named test_hook_{hook} in tests/"


# --------------------------------------------------------------------------------------------
# Every registration field, suite key and record field is documented
# --------------------------------------------------------------------------------------------

_HEADING = re.compile(r"^(#+) (.+)$", re.M)


def _section(contributing: str, heading: str) -> str:
    """The text under the one heading whose title is ``heading`` or ends with it, up to the next
    heading of its level or above; code blocks are left out (their ``#`` lines are comments)."""
    text = _FENCED_BLOCK.sub("", contributing)
    found = [m for m in _HEADING.finditer(text) if m[2] == heading or m[2].endswith(heading)]
    assert len(found) == 1, f"CONTRIBUTING.md needs one heading {heading!r}, has {len(found)}"
    level = len(found[0][1])
    after = [m.start() for m in _HEADING.finditer(text, found[0].end()) if len(m[1]) <= level]
    return text[found[0].end():after[0] if after else len(text)]


def _row(section: str, key: str) -> bool:
    return re.search(rf"^\| `{re.escape(key)}` \|", section, re.M) is not None


#: What a plugin may declare in ``register(...)``: every field of a registry entry but the two
#: the core fills in.
REGISTRATION_FIELDS = [f.name for f in dataclasses.fields(Entry) if f.name not in ("plugin",
                                                                                    "kind")]


@pytest.mark.parametrize("field", REGISTRATION_FIELDS)
def test_registration_field_is_documented(field: str, contributing: str) -> None:
    assert _row(_section(contributing, "Registration fields"), field), (
        f"CONTRIBUTING.md → Registration fields needs a row for `{field}`: what it is and "
        "what the core does with it")


def _suite_models(model: type[BaseModel] = suite.SuiteConfig) -> set[type[BaseModel]]:
    """The suite schema's models: SuiteConfig and every model its fields hold."""
    found = {model}
    todo = [info.annotation for info in model.model_fields.values()]
    while todo:
        annotation = todo.pop()
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if annotation not in found:
                found |= _suite_models(annotation)
        else:
            todo.extend(typing.get_args(annotation))
    return found


SUITE_KEYS = sorted((m.__name__, key) for m in _suite_models() for key in m.model_fields)


def test_the_suite_schema_is_what_the_reference_covers() -> None:
    assert {m.__name__ for m in _suite_models()} == {
        "SuiteConfig", "ExperimentConfig", "DatasetConfig", "HeadConfig", "EncoderConfig",
        "ExtractConfig", "ExecutorConfig", "ScoringConfig"}


@pytest.mark.parametrize(("model", "key"), SUITE_KEYS)
def test_suite_key_is_documented(model: str, key: str, contributing: str) -> None:
    assert _row(_section(contributing, f"(`{model}`)"), key), (
        f"CONTRIBUTING.md → Suite reference → `{model}` needs a row for `{key}`")


RECORDS = ["Video", "Fold", "Gesture", "Vocabulary", "Segment", "Clip", "TuningData",
           "TuningPlan", "FoldPlan"]
RECORD_FIELDS = sorted((name, f.name) for name in RECORDS
                       for f in dataclasses.fields(getattr(interfaces, name)))


@pytest.mark.parametrize(("record", "field"), RECORD_FIELDS)
def test_record_field_is_documented(record: str, field: str, contributing: str) -> None:
    assert f"`{field}`" in _section(contributing, f"`{record}`"), (
        f"CONTRIBUTING.md → Records → `{record}` needs a line for `{field}`")


def test_unlabeled_is_documented(contributing: str) -> None:
    assert f"(`{interfaces.UNLABELED}`)" in _section(contributing, "`UNLABELED`")


# --------------------------------------------------------------------------------------------
# The tutorials are the examples, line for line
# --------------------------------------------------------------------------------------------


def _excerpts(contributing: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for m in _TAGGED_BLOCK.finditer(contributing):
        out.setdefault(m["path"], []).append(m["body"])
    return out


def _example_files() -> list[str]:
    files = []
    for example in EXAMPLES:
        base = ROOT / example
        files += [p.relative_to(ROOT).as_posix() for p in base.rglob("*")
                  if p.is_file() and p.suffix in {".py", ".toml", ".yaml"}
                  and not any(part.endswith((".egg-info", "__pycache__")) or part == "build"
                              for part in p.relative_to(base).parts)]
    return sorted(files)


def test_tutorial_shows_every_example_file(contributing: str) -> None:
    files = _example_files()
    assert {f"{example}/{module}" for example, module in EXAMPLES.items()} <= set(files)
    assert sorted(_excerpts(contributing)) == files


@pytest.mark.parametrize("path", _example_files())
def test_tutorial_blocks_are_the_example_file_line_for_line(path: str, contributing: str) -> None:
    """The blocks tagged with ``path`` are contiguous excerpts of it, in order, and together
    they hold every non-blank line of it."""
    lines = (ROOT / path).read_text().splitlines()
    covered = [False] * len(lines)
    start = 0
    for i, block in enumerate(_excerpts(contributing).get(path, [])):
        excerpt = block.splitlines()
        at = next((k for k in range(start, len(lines) - len(excerpt) + 1)
                   if lines[k:k + len(excerpt)] == excerpt), None)
        assert at is not None, (f"block {i + 1} tagged {path} in CONTRIBUTING.md is not a "
                                f"contiguous excerpt of the file after line {start}:\n{block}")
        covered[at:at + len(excerpt)] = [True] * len(excerpt)
        start = at + len(excerpt)
    missing = [n + 1 for n, (line, seen) in enumerate(zip(lines, covered, strict=True))
               if line.strip() and not seen]
    assert not missing, f"CONTRIBUTING.md leaves out lines {missing} of {path}"


def _commands(contributing: str) -> list[str]:
    commands = []
    for m in _FENCED_BLOCK.finditer(contributing):
        if m["lang"] not in ("console", "bash", "sh", "shell"):
            continue
        for line in m["body"].splitlines():
            line = line.removeprefix("$ ").split(" #")[0].split(" |")[0].strip()
            if line.startswith("gesturebench "):
                commands.append(line)
    return commands


def test_tutorial_uses_the_commands_it_documents(contributing: str) -> None:
    used = {c.split()[1] for c in _commands(contributing)}
    assert {"plugins", "validate", "run", "report"} <= used


@pytest.mark.parametrize("command", sorted(set(_commands(CONTRIBUTING.read_text())))
                         if CONTRIBUTING.exists() else [])
def test_tutorial_commands_parse(command: str) -> None:
    """Every ``gesturebench ...`` line of CONTRIBUTING.md is accepted by the real parser."""
    from gesturebench.cli import build_parser

    try:
        args = build_parser().parse_args(shlex.split(command)[1:])
    except SystemExit as exc:
        pytest.fail(f"`{command}` is rejected by the gesturebench parser (exit {exc.code})")
    assert getattr(args, "func", None), f"`{command}` names no sub-command"


def test_tutorial_paths_exist(contributing: str) -> None:
    for path in set(re.findall(r"\b(examples/[\w./-]+\.(?:py|toml|yaml|md))\b", contributing)):
        assert (ROOT / path).is_file(), f"CONTRIBUTING.md names {path}, which does not exist"
