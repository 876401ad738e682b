"""Plugin discovery and the lazy, typed registries behind ``create_*``.

Entry points of the ``gesturebench`` group are loaded one by one; one that raises is recorded
as broken and the others load on. ``GESTUREBENCH_DISABLE_PLUGINS=a,b`` skips plugins by name.
Registering stores factories and their declared metadata only: nothing heavy is imported until
an object is created, so listing plugins and validating suites never import torch.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import os
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Generic, TypeVar

import pluggy

from gesturebench import hookspecs
from gesturebench.errors import GestureBenchError, UnknownNameError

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


def _import_ref(ref: str) -> Any:
    module, _, attr = ref.partition(":")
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
        """The declared pydantic options model, or ``None``."""
        if isinstance(self.options, str):
            try:
                self.options = _import_ref(self.options)
            except Exception as exc:
                raise self._fail(f"cannot load options model {self.options!r}", exc) from None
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
                "tuning": self.tuning if isinstance(self.tuning, str) else "by options",
                "capabilities": sorted(self.capabilities),
                "options": sorted(getattr(self.options_model(), "model_fields", {}) or {})}


class Registry(Generic[T]):
    """Name → lazy factory for one kind of plugin object, checked against its base class."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.entries: dict[str, Entry] = {}

    def add(self, entry: Entry) -> None:
        if entry.name in self.entries:
            other = self.entries[entry.name].plugin
            raise ValueError(f"{self.kind[:-1]} {entry.name!r} registered by both "
                             f"{other!r} and {entry.plugin!r}")
        self.entries[entry.name] = entry

    def names(self) -> list[str]:
        return sorted(self.entries)

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    def __iter__(self) -> Iterator[Entry]:
        return iter(self.entries[n] for n in self.names())

    def get(self, name: str) -> Entry:
        try:
            return self.entries[name]
        except KeyError:
            raise UnknownNameError(unknown_message(self.kind[:-1], name, self.names())) from None

    def create(self, name: str, **config: Any) -> T:
        return self.get(name).create(**config)


def unknown_message(what: str, name: str, known: list[str]) -> str:
    """``unknown encoder 'x' (did you mean 'y'?); known: a, b``."""
    return f"unknown {what} {name!r}{did_you_mean(name, known)}; known: " \
           f"{', '.join(known) or '(none)'}"


def did_you_mean(name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


_METADATA = ("options", "label", "family", "tuning", "capabilities", "catalogue",
             "weights_files")


class PluginHost:
    """The pluggy manager plus the registries its hooks fill."""

    def __init__(self, *, load_entry_points: bool = True) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self.plugins: list[PluginInfo] = []
        self.registries: dict[str, Registry[Any]] = {kind: Registry(kind) for kind in KINDS}
        self._collected = False
        if load_entry_points:
            self._load_entry_points()

    def _load_entry_points(self) -> None:
        disabled = {n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",") if n.strip()}
        seen: set[str] = set()
        for ep in sorted(metadata.entry_points(group=hookspecs.PROJECT), key=lambda e: e.name):
            if ep.name in seen or ep.name in disabled:
                continue
            seen.add(ep.name)
            version = ep.dist.version if ep.dist is not None else None
            try:
                module = ep.load()
                self._register_module(module, ep.name)
            except Exception as exc:  # a broken plugin must not break the others
                self.plugins.append(PluginInfo(
                    ep.name, version, module=ep.value,
                    error=f"cannot import entry point {ep.name} = {ep.value!r}: {_cause(exc)}"))
                continue
            self.plugins.append(PluginInfo(ep.name, version, module=ep.value,
                                           unknown_hooks=unknown_hooks(module)))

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
        for kind in KINDS:
            hook = getattr(self.pm.hook, f"gesturebench_register_{kind}")
            registry = self.registries[kind]
            for impl in hook.get_hookimpls():
                plugin_name = self.pm.get_name(impl.plugin) or "?"
                try:
                    impl.function(register=self._registrar(kind, plugin_name, registry))
                except Exception as exc:
                    self._mark_broken(plugin_name, f"{kind} hook failed: {_cause(exc)}")

    def _registrar(self, kind: str, plugin: str, registry: Registry[Any]) -> Callable[..., None]:
        def register(name: str, factory: Callable[..., Any] | str, summary: str = "",
                     **declared: Any) -> None:
            unknown = sorted(set(declared) - set(_METADATA))
            if unknown:
                raise TypeError(f"register() got unknown field {unknown[0]!r}"
                                f"{did_you_mean(unknown[0], list(_METADATA))}")
            if "capabilities" in declared:
                declared["capabilities"] = frozenset(declared["capabilities"] or ())
            registry.add(Entry(name, factory, plugin, kind, summary, **declared))
            for info in self.plugins:
                if info.name == plugin:
                    info.registered += 1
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
                                 "capabilities": sorted(e.capabilities), "options": [],
                                 "error": str(exc)})
                    self._mark_broken(e.plugin, str(exc), keep_first=True)
            kinds[kind] = rows
        doc: dict[str, Any] = {"plugins": [
            {"name": p.name, "version": p.version, "error": p.error,
             "problem": self.problems(p)} for p in self.plugins]}
        doc.update(kinds)
        return doc

    def versions(self) -> dict[str, str | None]:
        return {p.name: p.version for p in self.plugins if p.error is None}

    def check_resolves(self, kind: str, name: str) -> None:
        """Import ``name``'s factory and check its interface now (before any work)."""
        self.registry(kind).get(name).resolve()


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
