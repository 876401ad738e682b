"""A plugin whose hook lacks ``@hookimpl``: pluggy never calls it."""

from typing import Any


def gesturebench_register_heads(register: Any) -> None:
    register("never-registered", "gbfix_objects:CentroidHead")
