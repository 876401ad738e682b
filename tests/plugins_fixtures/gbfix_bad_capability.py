"""A third-party plugin that misspells a capability (``txet`` for ``text``) on its encoder,
and declares an executor's capability on its head: registration must refuse both, in one line
each, and the kit must say the same (``tests/test_plugin_mistakes.py``)."""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("typo-encoder", "gbfix_objects:FixtureEncoder", summary="a misspelt capability",
             capabilities=("txet",))


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("misplaced-head", "gbfix_objects:CentroidHead", summary="an executor's capability",
             capabilities=("in-process",))
