"""A plugin that imports torch when its list is read: the kit's laziness check must fail."""

from typing import Any

import torch  # noqa: F401 - the mistake under test

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("heavy-encoder", "gbfix_objects:FixtureEncoder", summary="imports torch too early")
