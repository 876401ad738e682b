"""Plugin discovery and the lazy, typed registries behind ``create_*``.

Entry points of the ``gesturebench`` group are loaded one by one; one that raises is recorded
as broken and the others load on. ``GESTUREBENCH_DISABLE_PLUGINS=a,b`` skips plugins by name.
Registering stores factories only: nothing heavy is imported until an object is created.
"""

from __future__ import annotations

import difflib
import importlib
import os
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import pluggy

from gesturebench import hookspecs
from gesturebench.errors import UnknownNameError

KINDS = ("encoders", "heads", "datasets", "protocols", "executors")
DISABLE_ENV = "GESTUREBENCH_DISABLE_PLUGINS"


@dataclass
class PluginInfo:
    name: str
    version: str | None
    error: str | None = None
    module: str | None = None


@dataclass
class Entry:
    name: str
    factory: Callable[..., Any] | str
    plugin: str
    summary: str = ""

    def resolve(self) -> Callable[..., Any]:
        if isinstance(self.factory, str):
            module, _, attr = self.factory.partition(":")
            obj: Any = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
            self.factory = obj
        return self.factory


@dataclass
class Registry:
    """Name → lazy factory for one kind of plugin object."""

    kind: str
    entries: dict[str, Entry] = field(default_factory=dict)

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

    def create(self, name: str, **config: Any) -> Any:
        return self.get(name).resolve()(**config)


def unknown_message(what: str, name: str, known: list[str]) -> str:
    """``unknown encoder 'x' (did you mean 'y'?); known: a, b``."""
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown {what} {name!r}{hint}; known: {', '.join(known) or '(none)'}"


class PluginHost:
    """The pluggy manager plus the registries its hooks fill."""

    def __init__(self, *, load_entry_points: bool = True) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self.plugins: list[PluginInfo] = []
        self.registries = {kind: Registry(kind) for kind in KINDS}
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
                self.pm.register(module, name=ep.name)
            except Exception as exc:  # a broken plugin must not break the others
                last = traceback.format_exception_only(type(exc), exc)[-1].strip()
                self.plugins.append(PluginInfo(ep.name, version, error=last, module=ep.value))
                continue
            self.plugins.append(PluginInfo(ep.name, version, module=ep.value))

    def register(self, plugin: Any, name: str, version: str | None = None) -> None:
        """Register an in-process plugin object or module (tests, notebooks)."""
        self.pm.register(plugin, name=name)
        self.plugins.append(PluginInfo(name, version, module=getattr(plugin, "__name__", None)))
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

                def register(name: str, factory: Callable[..., Any] | str, summary: str = "",
                             _plugin: str = plugin_name, _registry: Registry = registry) -> None:
                    _registry.add(Entry(name, factory, _plugin, summary))

                try:
                    impl.function(register=register)
                except Exception as exc:
                    self._mark_broken(plugin_name, f"{kind} hook failed: {exc}")

    def _mark_broken(self, plugin: str, error: str) -> None:
        for info in self.plugins:
            if info.name == plugin:
                info.error = error

    def registry(self, kind: str) -> Registry:
        self._collect()
        return self.registries[kind]

    def describe(self) -> dict[str, Any]:
        """The ``gesturebench plugins --json`` document."""
        self._collect()
        doc: dict[str, Any] = {"plugins": [{"name": p.name, "version": p.version,
                                            "error": p.error} for p in self.plugins]}
        for kind in KINDS:
            doc[kind] = [{"name": e.name, "plugin": e.plugin, "summary": e.summary}
                         for e in self.registries[kind]]
        return doc

    def versions(self) -> dict[str, str | None]:
        return {p.name: p.version for p in self.plugins if p.error is None}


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


def registry(kind: str) -> Registry:
    return host().registry(kind)
