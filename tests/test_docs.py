"""CONTRIBUTING.md keeps up with the code: every hook is documented where it is declared and in
CONTRIBUTING.md, every hook has a ``test_hook_<name>`` test, and the tutorial's code blocks are
the example plugin's files, line for line."""

from __future__ import annotations

import inspect
import re
import shlex
from pathlib import Path

import pytest

from gesturebench import hookspecs
from gesturebench.plugins import DISABLE_ENV

ROOT = Path(__file__).resolve().parents[1]
CONTRIBUTING = ROOT / "CONTRIBUTING.md"
EXAMPLE = "examples/gesturebench-example-encoder"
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


HOOKS = sorted(_hookspecs())


def test_there_are_hooks() -> None:
    assert {"gesturebench_register_encoders", "gesturebench_register_heads",
            "gesturebench_register_datasets", "gesturebench_register_protocols",
            "gesturebench_register_executors"} <= set(HOOKS)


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
# The tutorial is the example, line for line
# --------------------------------------------------------------------------------------------


def _excerpts(contributing: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for m in _TAGGED_BLOCK.finditer(contributing):
        out.setdefault(m["path"], []).append(m["body"])
    return out


def _example_files() -> list[str]:
    base = ROOT / EXAMPLE
    return sorted(p.relative_to(ROOT).as_posix() for p in base.rglob("*")
                  if p.is_file() and p.suffix in {".py", ".toml", ".yaml"}
                  and not any(part.endswith((".egg-info", "__pycache__")) or part == "build"
                              for part in p.relative_to(base).parts))


def test_tutorial_shows_every_example_file(contributing: str) -> None:
    files = _example_files()
    assert f"{EXAMPLE}/gesturebench_example_encoder/encoder.py" in files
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
