"""gesturebench: a plugin-based benchmark harness for surgical gesture recognition."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - typing only
    from gesturebench.interfaces import Dataset, Encoder, Executor, Head, Protocol

__version__ = "0.1.0"

__all__ = ["__version__", "create_dataset", "create_encoder", "create_executor", "create_head",
           "create_protocol"]


def _create(kind: str, name: str, config: dict[str, Any]) -> Any:
    """Build through the registry, which checks the object against its kind's base class."""
    from gesturebench.plugins import registry

    return registry(kind).create(name, **config)


def create_encoder(name: str, **config: Any) -> Encoder:
    """Build encoder ``name`` (e.g. ``clip-vit-b16``) with its options (``weights=...``)."""
    return _create("encoders", name, config)


def create_head(name: str, **config: Any) -> Head:
    """Build head ``name`` (e.g. ``mstcn++``); pass ``in_dim`` and ``num_classes``."""
    return _create("heads", name, config)


def create_dataset(name: str, **config: Any) -> Dataset:
    """Build dataset ``name`` (e.g. ``jigsaws``); pass ``root`` and its options."""
    return _create("datasets", name, config)


def create_protocol(name: str, **config: Any) -> Protocol:
    """Build protocol ``name`` (e.g. ``within-task``)."""
    return _create("protocols", name, config)


def create_executor(name: str, **config: Any) -> Executor:
    """Build executor ``name`` (``local`` or ``slurm``)."""
    return _create("executors", name, config)
