"""A plugin whose options model is a plain dataclass, not a ``PluginOptions``."""

from dataclasses import dataclass
from typing import Any

from gesturebench.hookspecs import hookimpl


@dataclass
class NotAModel:
    depth: int = 2


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("badly-optioned", "gbfix_objects:CentroidHead",
             options="gbfix_bad_options:NotAModel")
