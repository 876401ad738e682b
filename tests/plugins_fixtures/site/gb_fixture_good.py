"""A working plugin, installed next to a broken one."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("fixture-encoder", "gbfix_objects:FixtureEncoder", summary="fixture encoder")
