"""Write the generated parts of the docs from the code, so that they cannot drift from it.

    python docs/generate.py          # rewrite every stale generated region of docs/*.md
                                     # and docs/plugins.md (``gesturebench plugins --markdown``)
    python docs/generate.py --check  # exit 1, naming the stale pages, without writing

A page holds hand-written prose around generated regions::

    <!-- generated: hook encoders (python docs/generate.py) -->
    ...
    <!-- end generated -->

Each region's text is made by one function of this script from the code: a hook's contract
from its docstring (``gesturebench/hookspecs.py``) and its interface's docstrings
(``gesturebench/interfaces.py``), the CLI reference from the argparse parser, the built-in
plugins from the entry points in ``pyproject.toml``, the test kit from ``gesturebench.testing``,
the result schema from ``ResultDoc``. ``tests/test_docs.py`` fails when a page is stale.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import importlib
import inspect
import re
import sys
import textwrap
import typing
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from gesturebench.cache import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
REGION = re.compile(r"(?P<open><!-- generated: (?P<name>[^()]+?) \(python docs/generate\.py\) -->\n)"
                    r"(?P<body>.*?)(?P<close><!-- end generated -->)", re.S)

#: Each plugin kind: its hook, the interfaces it returns (module:attr; an absent one is skipped,
#: so a page follows the code it is generated from) and the contract check of the test kit.
KIND_INTERFACES: dict[str, tuple[str, ...]] = {
    "encoders": ("gesturebench.interfaces:Encoder", "gesturebench.interfaces:EncoderSpec"),
    "heads": ("gesturebench.interfaces:Head", "gesturebench.interfaces:LabelTexts"),
    "datasets": ("gesturebench.interfaces:Dataset",),
    "protocols": ("gesturebench.interfaces:Protocol", "gesturebench.interfaces:ProtocolOptions"),
    "executors": ("gesturebench.interfaces:Executor", "gesturebench.interfaces:Work",
                  "gesturebench.interfaces:StageRef"),
    "tables": ("gesturebench.report.layouts:TableLayout",),
}


# --------------------------------------------------------------------------------------------
# Docstrings to Markdown
# --------------------------------------------------------------------------------------------

_ROLE = re.compile(r":(?:class|meth|func|data|attr|mod|exc):`~?([^`]+)`")


def markdown(doc: str | None) -> str:
    """A docstring as Markdown: Sphinx roles and double backquotes become code spans."""
    text = inspect.cleandoc(doc or "")
    text = _ROLE.sub(lambda m: f"`{m[1]}`", text)
    return re.sub(r"``(.+?)``", r"`\1`", text, flags=re.S)


def call_signature(fn: Callable[..., Any], name: str | None = None) -> str:
    """``fit(features, labels, *, seed=0, device='cpu', progress=None)``: names and
    defaults, without ``self`` and without annotations (they are in the source)."""
    sig = inspect.signature(fn)
    params = [p.replace(annotation=inspect.Parameter.empty) for p in sig.parameters.values()
              if p.name not in ("self", "cls")]
    bare = sig.replace(parameters=params, return_annotation=inspect.Signature.empty)
    return f"{name or fn.__name__}{bare}"


def attribute_comments(cls: type) -> dict[str, str]:
    """The ``#:`` comments of a class's attributes (the line or lines before the attribute,
    or the end of its own line), by attribute name."""
    try:
        lines, start = inspect.getsourcelines(cls)
    except (OSError, TypeError):
        return {}
    tree = ast.parse(textwrap.dedent("".join(lines)))
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out: dict[str, str] = {}
    for node in body:
        target = (node.target if isinstance(node, ast.AnnAssign) else
                  node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1
                  else None)
        if not isinstance(target, ast.Name):
            continue
        own = lines[node.lineno - 1]
        comment = own.split("#:", 1)[1].strip() if "#:" in own else ""
        if not comment:
            above, i = [], node.lineno - 2
            while i >= 0 and lines[i].strip().startswith("#:"):
                above.insert(0, lines[i].strip()[2:].strip())
                i -= 1
            comment = " ".join(above)
        if comment:
            out[target.id] = markdown(comment)
    return out


def _resolve(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr, None)


def _members(cls: type) -> Iterator[tuple[str, Any]]:
    """The public members a class defines itself, in source order (``__call__`` included:
    it is how a callable protocol such as ``Work`` is used)."""
    for name, value in vars(cls).items():
        if not name.startswith("_") or name == "__call__":
            yield name, value


def interface_reference(cls: type, level: int = 3) -> list[str]:
    """A class's contract: its docstring, then each public member with its docstring."""
    head = "#" * level
    out = [f"{head} `{cls.__module__}.{cls.__qualname__}`", "", markdown(cls.__doc__), ""]
    abstract = set(getattr(cls, "__abstractmethods__", frozenset()))
    if typing.Protocol in cls.__mro__:  # a protocol's every member is required
        abstract |= {name for name, _ in _members(cls)}
    comments = attribute_comments(cls)
    if dataclasses.is_dataclass(cls):
        out += ["Fields:", ""]
        for f in dataclasses.fields(cls):
            default = ("" if f.default is dataclasses.MISSING else f" (default `{f.default!r}`)")
            note = comments.get(f.name, "")
            out.append(f"- `{f.name}`{default}" + (f": {note}" if note else ""))
        out.append("")
    else:
        attrs = [(n, c) for n, c in comments.items() if not n.startswith("_")]
        if attrs:
            out += ["Attributes:", ""]
            out += [f"- `{n}`: {c}" for n, c in attrs]
            out.append("")
    protocol = typing.Protocol in cls.__mro__
    bare: list[str] = []  # a protocol's members that its class docstring describes
    for name, value in _members(cls):
        if isinstance(value, property):
            title, fn, kind = f"`{name}`", value.fget, "property"
        elif isinstance(value, classmethod):
            fn = value.__func__
            title, kind = f"`{call_signature(fn, name)}`", "classmethod"
        elif isinstance(value, staticmethod):
            fn = value.__func__
            title, kind = f"`{call_signature(fn, name)}`", "staticmethod"
        elif inspect.isfunction(value):
            title, fn, kind = f"`{call_signature(value, name)}`", value, ""
        else:
            continue
        if dataclasses.is_dataclass(cls) and not fn.__doc__:
            continue  # a record's helpers without a docstring say nothing its fields don't
        if protocol and not (fn is not None and fn.__doc__):
            bare.append(f"- {title}" + (f" ({kind})" if kind else ""))
            continue
        marks = [m for m in (("required" if name in abstract else "optional"), kind) if m]
        out += [f"{head}# {title} ({', '.join(marks)})", ""]
        doc = markdown(fn.__doc__) if fn is not None else ""
        out += [doc or "(no docstring)", ""]
    if bare:
        out += ["Members (the docstring above says what each is):", "", *bare, ""]
    return out


# --------------------------------------------------------------------------------------------
# Regions
# --------------------------------------------------------------------------------------------


def hook_region(kind: str) -> str:
    """One kind's hook and the contract of what its factories return, from their docstrings."""
    from gesturebench import hookspecs

    hook = getattr(hookspecs, f"gesturebench_register_{kind}")
    out = [f"### `{call_signature(hook)}`", "", markdown(hook.__doc__), ""]
    for ref in KIND_INTERFACES[kind]:
        cls = _resolve(ref)
        if cls is not None:
            out += interface_reference(cls)
    return "\n".join(out).rstrip() + "\n"


def builtins_region() -> str:
    """The built-in plugins: pyproject's entry points, each with what it registers."""
    from gesturebench.plugins import KINDS, host

    entry_points = pyproject_entry_points()
    doc = host().describe(check=False)
    needs = {p["name"]: p.get("needs") or [] for p in doc["plugins"]}
    out = ["| plugin | package | registers | needs |", "|---|---|---|---|"]
    for name, module in sorted(entry_points.items()):
        registered = []
        for kind in KINDS:
            names = [e["name"] for e in doc[kind] if e["plugin"] == name]
            if names:
                registered.append(f"{kind}: " + ", ".join(f"`{n}`" for n in names))
        needed = ", ".join(f"`{n}`" for n in needs.get(name, [])) or "-"
        out.append(f"| `{name}` | `plugins/{module}/` | {'; '.join(registered) or '-'} "
                   f"| {needed} |")
    return "\n".join(out) + "\n"


def pyproject_entry_points() -> dict[str, str]:
    """``[project.entry-points.gesturebench]`` of pyproject.toml: plugin name -> module (read
    by hand: ``tomllib`` is Python 3.11+, and the table is ``name = "module"`` lines)."""
    text = (ROOT / "pyproject.toml").read_text()
    table = re.search(r"^\[project\.entry-points\.gesturebench\]\n(.*?)(?=^\[|\Z)", text, re.M | re.S)
    if table is None:
        return {}
    return dict(re.findall(r'^(\w+)\s*=\s*"([\w.]+)"', table[1], re.M))


def capabilities_region() -> str:
    """The declared capabilities (``gesturebench/capabilities.py``), each with its kinds and
    meaning."""
    from gesturebench.capabilities import markdown_table

    return markdown_table().rstrip() + "\n"


def kit_region() -> str:
    """The test kit's public functions and fixtures, from ``gesturebench.testing``."""
    from gesturebench import testing

    out = []
    for name in testing.__all__:
        value = getattr(testing, name)
        if inspect.isfunction(value):
            out += [f"### `{call_signature(value)}`", "", markdown(value.__doc__), ""]
    comments = attribute_comments_of_module(testing)
    constants = [n for n in testing.__all__ if not inspect.isfunction(getattr(testing, n))]
    if constants:
        out += ["### Constants", ""]
        out += [f"- `{n}`: {comments.get(n, '')}".rstrip(": ") for n in constants]
        out.append("")
    fixtures = [(n, getattr(testing, n)) for n in ("tiny_jigsaws_root", "tiny_suite")
                if hasattr(testing, n)]
    if fixtures:
        out += ["### Fixtures", ""]
        for name, fixture in fixtures:
            fn = getattr(fixture, "__wrapped__", fixture)
            out.append(f"- `{name}`: {markdown(fn.__doc__).replace(chr(10), ' ')}")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def attribute_comments_of_module(module: Any) -> dict[str, str]:
    """``#:`` comments of a module's constants (the line before the assignment)."""
    lines = inspect.getsource(module).splitlines()
    out: dict[str, str] = {}
    for i, line in enumerate(lines):
        m = re.match(r"^([A-Z_][A-Z0-9_]*)\s*[:=]", line)
        if m and i and lines[i - 1].startswith("#:"):
            out[m[1]] = markdown(lines[i - 1][2:].strip())
    return out


def _help(action: argparse.Action) -> str:
    """An option's help as argparse prints it (``%(default)s`` filled in, ``%%`` as ``%``)."""
    text = action.help or ""
    if "%" in text:
        params = {**vars(action), "prog": "gesturebench", "default": action.default}
        with contextlib.suppress(KeyError, TypeError, ValueError):
            text = text % params
    return _cell(text)


def _cell(text: str) -> str:
    """``text`` fit for one cell of a Markdown table."""
    return text.replace("|", "\\|").replace("\n", " ")


def _option_rows(parser: argparse.ArgumentParser, sub: bool = False) -> list[str]:
    rows = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if action.help == argparse.SUPPRESS or (sub and action.dest == "debug"):
            continue  # ``--debug``, which every command takes, is listed once, at the top
        if action.option_strings:
            flags = ", ".join(action.option_strings)
            if action.nargs != 0:
                flags += f" {action.metavar or action.dest.upper()}"
        else:
            flags = str(action.metavar or action.dest)
        extra = []
        if action.choices and not isinstance(action.choices, dict):
            extra.append("one of " + ", ".join(f"`{c}`" for c in action.choices))
        rows.append(f"| `{_cell(flags)}` | {'; '.join([_help(action), *extra]).strip('; ')} |")
    return rows


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _helps(parser: argparse.ArgumentParser) -> dict[str, str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return {a.dest: a.help or "" for a in action._choices_actions}
    return {}


def cli_region() -> str:
    """Every command, sub-command and option of ``gesturebench``, from its parser."""
    from gesturebench.cli import build_parser

    parser = build_parser()
    out = ["| option | meaning |", "|---|---|", *_option_rows(parser), ""]

    def walk(p: argparse.ArgumentParser, words: list[str], helps: dict[str, str]) -> None:
        for name, child in _subparsers(p).items():
            path = [*words, name]
            out.extend([f"### `gesturebench {' '.join(path)}`", ""])
            summary = helps.get(name) or child.description or ""
            if summary:
                out.extend([summary[0].upper() + summary[1:] + ("" if summary.endswith(".")
                                                                else "."), ""])
            rows = _option_rows(child, sub=True)
            if rows:
                out.extend(["| argument | meaning |", "|---|---|", *rows, ""])
            walk(child, path, _helps(child))

    walk(parser, [], _helps(parser))
    return "\n".join(out).rstrip() + "\n"


def result_schema_region() -> str:
    """``result.json``'s fields, from the pydantic model that writes and reads it."""
    from gesturebench import results

    out = [f"`SCHEMA_VERSION` = {results.SCHEMA_VERSION}.", ""]

    def table(model: Any, title: str) -> None:
        comments = attribute_comments(model)
        out.extend([f"{title}", "", "| field | type | meaning |", "|---|---|---|"])
        for name, info in model.model_fields.items():
            kind = str(info.annotation).replace("typing.", "").replace("|", "\\|")
            kind = re.sub(r"<class '([\w.]+)'>", r"\1", kind)
            meaning = (info.description or comments.get(name, "")).replace("|", "\\|")
            out.append(f"| `{name}` | `{kind}` | {meaning} |")
        out.append("")

    seen: set[Any] = set()
    todo = [results.ResultDoc]
    while todo:
        model = todo.pop(0)
        if model in seen:
            continue
        seen.add(model)
        table(model, f"`{model.__name__}`: {markdown(model.__doc__)}".replace("\n", " "))
        for info in model.model_fields.values():
            todo += [t for t in _models_in(info.annotation) if t not in seen]
    return "\n".join(out).rstrip() + "\n"


def _type_text(annotation: Any, metadata: list[Any]) -> str:
    """A suite key's type in words: ``integer ≥ 1``, ```all` or a list of strings``, ..."""
    from pydantic import BaseModel

    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        words = [f"`{a}`" for a in typing.get_args(annotation)]
        return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if len(args) == 1:
            return _type_text(args[0], metadata)
        if all(a is str or (isinstance(a, type) and issubclass(a, BaseModel)) for a in args):
            return "a name or a mapping"
        texts = [_type_text(a, metadata) for a in args]
        return " or ".join(t if i == 0 or not t.startswith("list") else "a " + t
                           for i, t in enumerate(texts))
    if origin is list:
        (item,) = typing.get_args(annotation)
        plural = {str: "strings", int: "integers"}.get(item) or (
            "mappings" if isinstance(item, type) and issubclass(item, BaseModel) else None)
        if plural is None and typing.get_origin(item) in (
                typing.Union, getattr(__import__("types"), "UnionType", None)):
            plural = "names or mappings"
        return f"list of {plural}" if plural else "list"
    if origin is dict or annotation is dict or (isinstance(annotation, type)
                                               and issubclass(annotation, BaseModel)):
        return "mapping"
    base = {str: "string", int: "integer", bool: "boolean", float: "number"}.get(annotation,
                                                                              "value")
    bounds = [f"≥ {m.ge}" for m in metadata if getattr(m, "ge", None) is not None]
    return " ".join([base, *bounds])


def _default_text(info: Any) -> str:
    import json

    from pydantic import BaseModel

    if info.is_required():
        return "required"
    value = info.get_default(call_default_factory=True)
    if isinstance(value, BaseModel):
        return "default: its keys' defaults"
    if value is None:
        return "optional"
    if isinstance(value, str) and value:
        return f"default `{value}`"
    return f"default `{json.dumps(value)}`"


def suite_region(model_name: str) -> str:
    """One suite model's keys: type and default from the model, meaning from its fields'
    descriptions (``gesturebench/suite/model.py``)."""
    from gesturebench.suite import model as suite

    model = getattr(suite, model_name)
    out = ["| key | type, default | meaning |", "|---|---|---|"]
    for name, info in model.model_fields.items():
        column = f"{_type_text(info.annotation, info.metadata)}; {_default_text(info)}"
        out.append(f"| `{name}` | {_cell(column)} | {_cell(info.description or '')} |")
    if model.model_config.get("extra") == "allow":
        out.append("| any other key | | an option of the plugin, checked against the options "
                   "model it declared |")
    return "\n".join(out) + "\n"


SUITE_MODELS = ("SuiteConfig", "ExperimentConfig", "DatasetConfig", "HeadConfig",
                "EncoderConfig", "ExtractConfig", "ScoringConfig", "ExecutorConfig")


def _models_in(annotation: Any) -> list[Any]:
    """The pydantic models an annotation holds (``CellDoc``, ``MetricsDoc | None``, ...)."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


REGIONS: dict[str, Callable[[], str]] = {
    **{f"hook {kind}": (lambda kind=kind: hook_region(kind)) for kind in KIND_INTERFACES},
    "builtins": builtins_region,
    "capabilities": capabilities_region,
    **{f"suite {m}": (lambda m=m: suite_region(m)) for m in SUITE_MODELS},
    "kit": kit_region,
    "cli": cli_region,
    "result schema": result_schema_region,
}


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def contents(text: str) -> str:
    """A page's table of contents: a link to each of its ``##`` headings."""
    prose = re.sub(r"^```.*?^```$", "", REGION.sub("", text), flags=re.M | re.S)
    titles = re.findall(r"^## (.+)$", prose, re.M)
    return "".join(f"- [{t.replace('`', '')}](#{slug(t)})\n" for t in titles)


def render(text: str) -> str:
    """``text`` with every generated region made anew from the code."""
    def fill(m: re.Match[str]) -> str:
        name = m["name"].strip()
        if name == "contents":
            return f"{m['open']}\n{contents(text).rstrip()}\n\n{m['close']}"
        if name not in REGIONS:
            raise SystemExit(f"docs: unknown generated region {name!r}; known: contents, "
                             f"{', '.join(REGIONS)}")
        return f"{m['open']}\n{REGIONS[name]().rstrip()}\n\n{m['close']}"

    return REGION.sub(fill, text)


def pages() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


#: the page that ``gesturebench plugins --markdown`` writes whole
PLUGINS_PAGE = DOCS / "plugins.md"


def expected(page: Path) -> str:
    """What ``page`` should hold: the plugins page whole, any other with its regions anew."""
    if page == PLUGINS_PAGE:
        from gesturebench.commands.plugins import reference_markdown

        return reference_markdown()
    return render(page.read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only say which pages are stale")
    args = parser.parse_args(argv)
    stale = []
    for page in pages():
        text = page.read_text()
        new = expected(page)
        if new != text:
            stale.append(page.relative_to(ROOT).as_posix())
            if not args.check:
                atomic_write_text(page, new)
    if stale:
        print(("stale: " if args.check else "rewrote: ") + ", ".join(stale))
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
