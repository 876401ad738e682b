"""A factory module that only a lazy ``"module:attr"`` registration names: importing it is the
sign that the registry resolved the factory."""

from typing import Any


def make(**options: Any) -> dict[str, Any]:
    return options
