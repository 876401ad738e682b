"""Plugin discovery and the lazy, typed registries behind ``create_*``.

Entry points of the ``gesturebench`` group are loaded one by one; one that raises is recorded
as broken and the others load on. ``GESTUREBENCH_DISABLE_PLUGINS=a,b`` skips plugins by name
(their modules are never imported), and with them every plugin that declares it ``needs`` one
of them (their entries are dropped before anything but their registration module is imported).
Registering stores factories and their declared metadata only: nothing heavy is imported until
an object is created, so listing plugins and validating suites never import torch.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import inspect
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Generic, TypeVar

import pluggy

from gesturebench import hookspecs
from gesturebench.capabilities import capability_problem
from gesturebench.errors import GestureBenchError, GestureBenchWarning, UnknownNameError

KINDS = ("encoders", "heads", "datasets", "protocols", "executors", "tables")
DISABLE_ENV = "GESTUREBENCH_DISABLE_PLUGINS"
#: The base class each kind's objects must derive from (``module:attr``; imported on demand).
BASES = {"encoders": "gesturebench.interfaces:Encoder", "heads": "gesturebench.interfaces:Head",
         "datasets": "gesturebench.interfaces:Dataset",
         "protocols": "gesturebench.interfaces:Protocol",
         "executors": "gesturebench.interfaces:Executor", "tables": None}

T = TypeVar("T")


class PluginError(GestureBenchError):
    """A plugin cannot be built: its factory does not resolve, its module fails to import, or
    it does not implement its interface. The message names the plugin and the cause."""


def plugin_stdout() -> contextlib.AbstractContextManager[Any]:
    """Where plugin code's ``print`` goes while it is imported, its hooks run and its
    objects are built: stderr, so that ``--json`` and CSV output on stdout stays parseable."""
    return contextlib.redirect_stdout(sys.stderr)


def _import_ref(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    with plugin_stdout():
        obj: Any = importlib.import_module(module)
    for part in attr.split(".") if attr else ():
        obj = getattr(obj, part)
    return obj


def _cause(exc: BaseException) -> str:
    return traceback.format_exception_only(type(exc), exc)[-1].strip()


@dataclass
class PluginInfo:
    name: str
    version: str | None
    error: str | None = None
    module: str | None = None
    #: ``gesturebench_*`` names the module defines that are no known hook (typos)
    unknown_hooks: tuple[str, ...] = ()
    registered: int = 0
    #: names this plugin claims that another plugin claims too (one line each: who, and how
    #: to choose)
    conflicts: list[str] = field(default_factory=list)
    #: the other plugins its registrations declare they need
    needs: tuple[str, ...] = ()
    #: why it is disabled although it loaded (a plugin it needs is disabled, broken or absent)
    disabled: str | None = None


@dataclass
class Entry:
    """One registered name: its lazy factory plus what the plugin declares about it."""

    name: str
    factory: Callable[..., Any] | str
    plugin: str
    kind: str = ""
    summary: str = ""
    #: pydantic model of the accepted options (or ``module:attr``); ``None``: undeclared
    options: Any = None
    label: str | None = None  #: display label in reports
    family: str | None = None  #: a group of related entries (``clip``, ``bridge-prompt``)
    #: the tuning phase: a mode string, or ``(options) -> mode`` (or ``module:attr``)
    tuning: Any = "none"
    capabilities: frozenset[str] = frozenset()
    #: datasets: factory of the no-data catalogue that dry runs plan from
    catalogue: Any = None
    #: encoders: ``(options) -> [(path, note)]`` (or ``module:attr``): the local weights files
    #: those options read, so ``run --dry-run`` can list what a real run needs
    weights_files: Any = None
    #: True: this entry replaces another plugin's entry of the same name (a built-in's, say)
    override: bool = False
    #: the other plugins (their entry-point names) whose modules this entry's code imports
    needs: tuple[str, ...] = ()

    @property
    def factory_ref(self) -> str:
        f = self.factory
        return f if isinstance(f, str) else f"{f.__module__}:{f.__qualname__}"

    def _fail(self, what: str, exc: BaseException | None = None) -> PluginError:
        cause = f": {_cause(exc)}" if exc is not None else ""
        return PluginError(f"plugin {self.plugin!r}: {self.kind[:-1]} {self.name!r}: "
                           f"{what}{cause}")

    def resolve(self) -> Callable[..., Any]:
        """The factory, imported on first use; one-line :class:`PluginError` on failure."""
        if isinstance(self.factory, str):
            try:
                obj = _import_ref(self.factory)
            except Exception as exc:
                raise self._fail(f"cannot load factory {self.factory!r}", exc) from None
            if not callable(obj):
                raise self._fail(f"factory {self.factory!r} is not callable")
            self.factory = obj
        factory = self.factory
        base = self.base()
        if isinstance(factory, type) and base is not None:
            if not issubclass(factory, base):
                raise self._fail(f"{factory.__qualname__} is not a subclass of "
                                 f"{base.__module__}.{base.__qualname__}")
            missing = sorted(getattr(factory, "__abstractmethods__", ()))
            if missing:
                raise self._fail(f"{factory.__qualname__} does not implement "
                                 f"{', '.join(missing)}")
        return factory

    def base(self) -> type | None:
        ref = BASES.get(self.kind)
        return _import_ref(ref) if ref else None

    def create(self, **config: Any) -> Any:
        """Build the object; interface violations become one-line :class:`PluginError`."""
        factory = self.resolve()
        try:
            with plugin_stdout():
                obj = factory(**config)
        except GestureBenchError:
            raise
        except TypeError as exc:
            if "abstract" in str(exc) or "unexpected keyword" in str(exc):
                raise self._fail("cannot be built", exc) from None
            raise
        base = self.base()
        if base is not None and not isinstance(obj, base):
            raise self._fail(f"factory returned {type(obj).__qualname__}, not a "
                             f"{base.__qualname__}")
        return obj

    def options_model(self) -> Any:
        """The declared pydantic options model, or ``None``; one that is no pydantic model
        (a dataclass, say) is a one-line error."""
        if isinstance(self.options, str):
            try:
                model = _import_ref(self.options)
            except Exception as exc:
                raise self._fail(f"cannot load options model {self.options!r}", exc) from None
            problem = options_model_problem(model, self.options)
            if problem:
                raise self._fail(problem)
            self.options = model
        elif self.options is not None:
            problem = options_model_problem(self.options, None)
            if problem:
                raise self._fail(problem)
        return self.options

    def tuning_mode(self, options: dict[str, Any]) -> str:
        """The tuning phase that ``options`` select, as the plugin declared it."""
        tuning = self.tuning
        if isinstance(tuning, str) and ":" in tuning:
            try:
                tuning = self.tuning = _import_ref(tuning)
            except Exception as exc:
                raise self._fail(f"cannot load tuning rule {self.tuning!r}", exc) from None
        return str(tuning(dict(options)) if callable(tuning) else tuning)

    def needed_files(self, options: dict[str, Any]) -> list[tuple[str, str]]:
        """The weights files ``options`` read, as the plugin declared (none if undeclared)."""
        rule = self.weights_files
        if rule is None:
            return []
        if isinstance(rule, str):
            try:
                rule = self.weights_files = _import_ref(rule)
            except Exception as exc:
                raise self._fail(f"cannot load weights-files rule {rule!r}", exc) from None
        return [(str(path), str(note)) for path, note in rule(dict(options))]

    def source_fingerprint(self) -> str | None:
        """Fingerprint of the plugin package's installed code (``RECORD`` sha256s of a regular
        install, the sources of an editable one), so that changed code re-keys its stages."""
        from gesturebench.code_fingerprint import package_fingerprint

        module = self.factory_ref.partition(":")[0]
        return package_fingerprint(module.split(".")[0])

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "plugin": self.plugin, "summary": self.summary,
                "label": self.label, "family": self.family,
                "tuning": self.tuning if isinstance(self.tuning, str) and ":" not in self.tuning
                else "by options",  # a rule (loaded or still a ``module:attr`` ref)
                "capabilities": sorted(self.capabilities), "needs": list(self.needs),
                "options": sorted(getattr(self.options_model(), "model_fields", {}) or {}),
                "option_fields": option_fields(self.options_model())}


def options_model_problem(model: Any, ref: str | None) -> str | None:
    """Why ``model`` cannot be an options model (the runtime and the kit share this line);
    ``None`` when it is a pydantic model (best: a
    :class:`~gesturebench.options.PluginOptions` subclass, which forbids unknown keys)."""
    from pydantic import BaseModel

    if isinstance(model, type) and issubclass(model, BaseModel):
        return None
    what = f"options model {ref!r}" if ref else "options model"
    got = model.__qualname__ if isinstance(model, type) else type(model).__name__
    return (f"{what} is {got}, not a pydantic model: declare it as `class MyOptions("
            "PluginOptions)` (from gesturebench.options) with one field per option")


def option_fields(model: Any) -> list[dict[str, Any]]:
    """Each option of an options model: name, type, default (JSON) and description, in the
    model's order (``plugins --json`` and the generated plugin reference show them)."""
    import json

    if model is None:
        return []
    out = []
    for name, info in model.model_fields.items():
        required = info.is_required()
        default = None if required else info.get_default(call_default_factory=True)
        out.append({"name": name, "type": _type_text(info.annotation),
                    "default": json.loads(json.dumps(default, default=str)),
                    "required": required, "description": info.description or ""})
    return out


def _type_text(annotation: Any) -> str:
    """``int``, ``str | None``, ``Literal['drop', 'class']``: a type as a reader writes it."""
    if isinstance(annotation, type) and not getattr(annotation, "__args__", None):
        return annotation.__name__
    return str(annotation).replace("typing.", "").replace("NoneType", "None")


_BUILTIN: frozenset[str] | None = None


def builtin_plugins() -> frozenset[str]:
    """The plugin names that gesturebench's own distribution declares (its entry points)."""
    global _BUILTIN
    if _BUILTIN is None:
        try:
            eps = metadata.distribution(hookspecs.PROJECT).entry_points
            _BUILTIN = frozenset(ep.name for ep in eps if ep.group == hookspecs.PROJECT)
        except metadata.PackageNotFoundError:
            _BUILTIN = frozenset()
    return _BUILTIN


class Registry(Generic[T]):
    """Name → lazy factory for one kind of plugin object, checked against its base class.

    A name claimed by two plugins: the one registered with ``override=True`` takes it; else
    a built-in keeps it (the other claim is ignored, with a problem line for its plugin);
    else neither does, and using the name is an error naming both."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.entries: dict[str, Entry] = {}
        self.contested: dict[str, str] = {}  #: names two plugins claim → the error
        self.kept: dict[str, str] = {}  #: names a built-in kept from another plugin → why
        self._warned: set[str] = set()
        #: installed plugins that are off (GESTUREBENCH_DISABLE_PLUGINS, or a need of theirs)
        self.disabled_plugins: tuple[str, ...] = ()

    def add(self, entry: Entry) -> tuple[str, tuple[str, ...]] | None:
        """Add ``entry``; a name claimed twice gives ``(problem, plugins to blame)``."""
        name, what = entry.name, f"{self.kind[:-1]} {entry.name!r}"
        if name in self.contested:
            return self.contested[name], (entry.plugin,)
        old = self.entries.get(name)
        if old is None:
            self.entries[name] = entry
            return None
        if old.plugin == entry.plugin:
            return (f"plugin {entry.plugin!r} registers {what} twice: register each name "
                    "once"), (entry.plugin,)
        if entry.override != old.override:
            self.entries[name] = entry if entry.override else old
            return None
        builtin = builtin_plugins()
        if (old.plugin in builtin) != (entry.plugin in builtin):
            keep, other = (old, entry) if old.plugin in builtin else (entry, old)
            self.entries[name] = keep
            self.kept[name] = problem = (
                f"{what} of plugin {other.plugin!r} is ignored: the built-in plugin "
                f"{keep.plugin!r} has that name; rename yours, register it with "
                f"override=True to replace the built-in, or set {DISABLE_ENV}={keep.plugin}")
            return problem, (other.plugin,)
        del self.entries[name]
        self.contested[name] = problem = (
            f"{what} is registered by both {old.plugin!r} and {entry.plugin!r}: set "
            f"{DISABLE_ENV}={entry.plugin} (or {old.plugin}), or register one of them with "
            "override=True")
        return problem, (old.plugin, entry.plugin)

    def names(self) -> list[str]:
        return sorted(self.entries)

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    def __iter__(self) -> Iterator[Entry]:
        return iter(self.entries[n] for n in self.names())

    def get(self, name: str) -> Entry:
        if name in self.contested:
            raise PluginError(self.contested[name])
        if name in self.kept and name not in self._warned:
            self._warned.add(name)
            warnings.warn(self.kept[name], GestureBenchWarning, stacklevel=2)
        try:
            return self.entries[name]
        except KeyError:
            raise UnknownNameError(missing_name_message(self.kind[:-1], name, self.names(),
                                                        self.disabled_plugins)) from None

    def create(self, name: str, **config: Any) -> T:
        return self.get(name).create(**config)


def unknown_message(what: str, name: str, known: list[str]) -> str:
    """``unknown encoder 'x' (did you mean 'y'?); known: a, b``."""
    return f"unknown {what} {name!r}{did_you_mean(name, known)}; known: " \
           f"{', '.join(known) or '(none)'}"


def missing_name_message(what: str, name: str, known: list[str],
                         disabled: Sequence[str] = ()) -> str:
    """:func:`unknown_message` for a plugin name; with no close match, where names come
    from: a plugin that is off (``disabled``), or one not installed (an installed plugin
    without an entry point registers nothing)."""
    message = unknown_message(what, name, known)
    if did_you_mean(name, known):
        return message
    if disabled:
        return (f"{message}; installed plugins that are off may register it: "
                f"{', '.join(disabled)} ({DISABLE_ENV}, or a plugin they need is off; "
                "`gesturebench plugins` says which)")
    return (f"{message}; no installed plugin registers it: install the plugin that does, "
            "with an entry point in the group 'gesturebench' ([project.entry-points."
            "gesturebench] in its pyproject.toml); `gesturebench plugins` lists what is found")


def did_you_mean(name: str, known: list[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest known name, or ``""``. A name that differs
    in case alone (fold ``b`` for ``B``) is the closest, though too short for difflib."""
    same_case = [k for k in known if str(k).casefold() == str(name).casefold()]
    close = same_case or difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


_METADATA = ("options", "label", "family", "tuning", "capabilities", "catalogue",
             "weights_files", "override", "needs")


class PluginHost:
    """The pluggy manager plus the registries its hooks fill."""

    def __init__(self, *, load_entry_points: bool = True) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self.plugins: list[PluginInfo] = []
        self.registries: dict[str, Registry[Any]] = {kind: Registry(kind) for kind in KINDS}
        self._collected = False
        #: plugin names that GESTUREBENCH_DISABLE_PLUGINS skipped
        self.disabled: frozenset[str] = frozenset()
        if load_entry_points:
            self._load_entry_points()

    def _load_entry_points(self) -> None:
        disabled = {n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",") if n.strip()}
        self.disabled = frozenset(disabled)
        seen: set[str] = set()
        points = sorted(metadata.entry_points(group=hookspecs.PROJECT), key=lambda e: e.name)
        for ep in points:
            if ep.name in seen or ep.name in disabled:
                continue
            seen.add(ep.name)
            version = ep.dist.version if ep.dist is not None else None
            try:
                with plugin_stdout():
                    module = ep.load()
                self._register_module(module, ep.name)
            except Exception as exc:  # a broken plugin must not break the others
                self.plugins.append(PluginInfo(
                    ep.name, version, module=ep.value,
                    error=f"cannot import entry point {ep.name} = {ep.value!r}: {_cause(exc)}"))
                continue
            self.plugins.append(PluginInfo(ep.name, version, module=ep.value,
                                           unknown_hooks=unknown_hooks(module)))
        installed = sorted({ep.name for ep in points})
        for name in sorted(disabled - set(installed)):
            warnings.warn(f"{DISABLE_ENV} names {name!r}, which is no installed plugin"
                          f"{did_you_mean(name, installed)}; installed: "
                          f"{', '.join(installed) or '(none)'}", GestureBenchWarning,
                          stacklevel=2)

    def _register_module(self, plugin: Any, name: str) -> None:
        # pluggy refuses hookimpls of unknown hooks only on check_pending(); leave typos to
        # unknown_hooks() so that the plugin's good hooks still register.
        self.pm.register(plugin, name=name)

    def register(self, plugin: Any, name: str, version: str | None = None) -> None:
        """Register an in-process plugin object or module (tests, notebooks)."""
        self._register_module(plugin, name)
        self.plugins.append(PluginInfo(name, version, module=getattr(plugin, "__name__", None),
                                       unknown_hooks=unknown_hooks(plugin)))
        self._collected = False
        self.registries = {kind: Registry(kind) for kind in KINDS}

    def _collect(self) -> None:
        if self._collected:
            return
        self._collected = True
        for info in self.plugins:  # all recomputed below (a register() collects anew)
            info.registered, info.conflicts, info.disabled = 0, [], None
        staged: list[Entry] = []
        for kind in KINDS:
            hook = getattr(self.pm.hook, f"gesturebench_register_{kind}")
            for impl in hook.get_hookimpls():
                plugin_name = self.pm.get_name(impl.plugin) or "?"
                entries: list[Entry] = []
                try:
                    with plugin_stdout():
                        impl.function(register=self._registrar(kind, plugin_name, entries))
                except Exception as exc:
                    # a hook that raises half-way registers nothing: what it did register
                    # might be half-configured, and would pass `validate` as if it worked
                    self._mark_broken(plugin_name, str(exc) if isinstance(exc, PluginError)
                                      else f"{kind} hook failed: {_cause(exc)}",
                                      keep_first=True)
                    continue
                staged.extend(entries)
        self._disable_dependants(staged)
        for entry in staged:
            if any(info.name == entry.plugin and info.disabled for info in self.plugins):
                continue
            claimed = self.registries[entry.kind].add(entry)
            for info in self.plugins:
                if info.name == entry.plugin:
                    info.registered += 1
                if claimed and info.name in claimed[1]:
                    info.conflicts.append(claimed[0])
        off = sorted(self.disabled | {i.name for i in self.plugins if i.disabled})
        for registry in self.registries.values():
            registry.disabled_plugins = tuple(off)

    def _disable_dependants(self, staged: list[Entry]) -> None:
        """Record each plugin's needs (the union over its entries: a plugin's modules share
        their imports) and disable, transitively, each plugin that needs one that is
        disabled, broken or not installed, so that nothing imports the missing one."""
        infos = {info.name: info for info in self.plugins}
        for info in self.plugins:
            info.needs = tuple(sorted({n for e in staged if e.plugin == info.name
                                       for n in e.needs}))
        changed = True
        while changed:
            changed = False
            for info in self.plugins:
                if info.disabled:
                    continue
                for need in info.needs:
                    other = infos.get(need)
                    why = ("disabled" if need in self.disabled or (other and other.disabled)
                           else "not installed" if other is None
                           else "broken" if other.error else None)
                    if why:
                        info.disabled = f"disabled: needs {need!r}, which is {why}"
                        changed = True
                        break

    def _registrar(self, kind: str, plugin: str, staged: list[Entry]) -> Callable[..., None]:
        def register(name: str, factory: Callable[..., Any] | str, summary: str = "",
                     **declared: Any) -> None:
            unknown = sorted(set(declared) - set(_METADATA))
            if unknown:
                raise TypeError(f"register() got unknown field {unknown[0]!r}"
                                f"{did_you_mean(unknown[0], list(_METADATA))}")
            where = f"plugin {plugin!r}: {kind[:-1]} {name!r}"
            if "capabilities" in declared:
                problem = capability_problem(kind, declared["capabilities"] or ())
                if problem:
                    raise PluginError(f"{where}: {problem}")
                declared["capabilities"] = frozenset(declared["capabilities"] or ())
            if "needs" in declared:
                needs = declared["needs"] or ()
                if isinstance(needs, str) or not all(isinstance(n, str) for n in needs):
                    raise PluginError(f"{where}: needs={needs!r} is not a tuple of plugin "
                                      "names (entry-point names, e.g. needs=('clip',))")
                declared["needs"] = tuple(needs)
            staged.append(Entry(name, factory, plugin, kind, summary, **declared))
        return register

    def _mark_broken(self, plugin: str, error: str, *, keep_first: bool = False) -> None:
        for info in self.plugins:
            if info.name == plugin and not (keep_first and info.error):
                info.error = error

    def registry(self, kind: str) -> Registry[Any]:
        self._collect()
        return self.registries[kind]

    def problems(self, info: PluginInfo) -> str | None:
        """Why a loaded plugin is broken or registers nothing; ``None`` when it is fine."""
        self._collect()
        if info.error:
            return info.error
        if info.disabled:
            return info.disabled
        unmarked = unmarked_hooks(self.pm.get_plugin(info.name))
        if unmarked:
            return unmarked_message(unmarked)
        if info.conflicts:
            more = f" (and {len(info.conflicts) - 1} more)" if len(info.conflicts) > 1 else ""
            return info.conflicts[0] + more
        if info.registered == 0:
            defines = ", ".join(f"{h}{did_you_mean(h, hookspecs.HOOKS)}"
                                for h in info.unknown_hooks)
            if not defines:
                return "registers nothing: it defines no gesturebench hook"
            verb = "is no gesturebench hook" if len(info.unknown_hooks) == 1 else \
                "are no gesturebench hooks"
            return f"registers nothing: it defines {defines}, which {verb}"
        if info.unknown_hooks:
            return "defines unknown hooks: " + ", ".join(
                f"{h}{did_you_mean(h, hookspecs.HOOKS)}" for h in info.unknown_hooks)
        return None

    def describe(self, *, check: bool = False) -> dict[str, Any]:
        """The ``gesturebench plugins --json`` document. With ``check``, every factory and
        options model is imported too (no longer lazy), so a plugin whose factory string does
        not resolve, or whose module fails to import, is listed as broken."""
        self._collect()
        kinds: dict[str, list[dict[str, Any]]] = {}
        for kind in KINDS:
            rows = []
            for e in self.registries[kind]:
                try:
                    if check:
                        e.resolve()
                    rows.append(e.describe())
                except PluginError as exc:
                    rows.append({"name": e.name, "plugin": e.plugin, "summary": e.summary,
                                 "label": e.label, "family": e.family, "tuning": None,
                                 "capabilities": sorted(e.capabilities),
                                 "needs": list(e.needs), "options": [],
                                 "error": str(exc)})
                    self._mark_broken(e.plugin, str(exc), keep_first=True)
            kinds[kind] = rows
        doc: dict[str, Any] = {"plugins": [
            {"name": p.name, "version": p.version, "error": p.error,
             "problem": self.problems(p), "needs": list(p.needs)} for p in self.plugins]}
        doc.update(kinds)
        return doc

    def versions(self) -> dict[str, str | None]:
        return {p.name: p.version for p in self.plugins if p.error is None and not p.disabled}

    def check_resolves(self, kind: str, name: str) -> None:
        """Import ``name``'s factory and check its interface now (before any work)."""
        self.registry(kind).get(name).resolve()


def unmarked_hooks(plugin: Any) -> tuple[str, ...]:
    """Hooks that ``plugin`` defines without ``@hookimpl``: pluggy never calls them."""
    marker = f"{hookspecs.PROJECT}_impl"
    return tuple(attr for attr in hookspecs.HOOKS
                 if callable(getattr(plugin, attr, None))
                 and not hasattr(getattr(plugin, attr), marker))


def unmarked_message(hooks: tuple[str, ...]) -> str:
    """The one line for hooks without ``@hookimpl`` (the runtime and the kit share it)."""
    names = ", ".join(hooks)
    return (f"{names} {'is' if len(hooks) == 1 else 'are'} not decorated with @hookimpl, so "
            "gesturebench never calls it: add `from gesturebench.hookspecs import hookimpl` "
            "and put `@hookimpl` above each hook")


def unknown_hooks(plugin: Any) -> tuple[str, ...]:
    """Names that look like hooks (``gesturebench_*`` callables) but are not hooks."""
    return tuple(attr for attr in dir(plugin)
                 if attr.startswith("gesturebench_") and attr not in hookspecs.HOOKS
                 and inspect.isfunction(getattr(plugin, attr, None)))


_host: PluginHost | None = None


def host() -> PluginHost:
    """The process-wide plugin host, loaded on first use."""
    global _host
    if _host is None:
        _host = PluginHost()
    return _host


def reset(new: PluginHost | None = None) -> None:
    """Forget the loaded plugins (tests use this to install their own host)."""
    global _host
    _host = new


def registry(kind: str) -> Registry[Any]:
    return host().registry(kind)
