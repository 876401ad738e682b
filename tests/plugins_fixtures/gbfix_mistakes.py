"""Plugins with the mistakes plugin authors commonly make, one plugin per mistake, for
``tests/test_author_mistakes.py``. Each is a class whose static methods are the hooks, so a
test registers it on a :class:`gesturebench.plugins.PluginHost` under its own name.

This module imports no torch: the objects the factories name live in ``gbfix_mistake_objects``
(and ``gbfix_import_error``, which fails to import on purpose).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from gesturebench.hookspecs import hookimpl
from gesturebench.options import PluginOptions


class FixtureEncoderOptions(PluginOptions):
    dim: int = Field(6, ge=1, description="feature dimension")
    input_size: int = Field(8, ge=2, description="frame side")


class PickyOptions(FixtureEncoderOptions):
    # The model accepts any integer; only the constructor knows that 3 <= bins <= 8.
    bins: int = Field(4, description="histogram bins (the encoder wants 3 to 8)")


class CentroidOptions(PluginOptions):
    # Any float passes the model; the picky head refuses a negative one when it is built.
    jitter: float = Field(0.05, description="seeded noise on the class means")


class Good:
    """A working encoder and head, so that each suite has cells that must still run."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("good-encoder", "gbfix_objects:FixtureEncoder", summary="works",
                 options=FixtureEncoderOptions)

    @staticmethod
    @hookimpl
    def gesturebench_register_heads(register: Any) -> None:
        register("good-head", "gbfix_objects:CentroidHead", summary="works",
                 options=CentroidOptions)


class BadFactory:
    """Mistake 1: ``module.attr`` where ``module:attr`` is meant, and a misspelt attribute."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("dotted-factory", "gbfix_objects.FixtureEncoder", summary="a dot for a colon")
        register("misspelt-factory", "gbfix_objects:FixtureEncodr", summary="a typo")


class ImportFails:
    """Mistake 2: the factory's module raises ImportError when imported."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("import-error", "gbfix_import_error:BrokenEncoder", summary="bad import")


class Abstract:
    """Mistake 3: the encoder class leaves an abstract method (``config``) out."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("no-config", "gbfix_mistake_objects:NoConfigEncoder", summary="no config()")

    @staticmethod
    @hookimpl
    def gesturebench_register_heads(register: Any) -> None:
        register("no-load", "gbfix_mistake_objects:NoLoadHead", summary="no load()")


class MisspeltHook:
    """Mistake 4: ``gesturebench_register_encoder`` (no s) is no hook: nothing registers."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoder(register: Any) -> None:
        register("never-registered", "gbfix_objects:FixtureEncoder")


class WrongOption:
    """Mistake 5: options checked by the constructor only, beyond what the model declares."""

    @staticmethod
    @hookimpl
    def gesturebench_register_encoders(register: Any) -> None:
        register("picky", "gbfix_mistake_objects:PickyEncoder", summary="3 to 8 bins",
                 options=PickyOptions)

    @staticmethod
    @hookimpl
    def gesturebench_register_heads(register: Any) -> None:
        register("picky-head", "gbfix_mistake_objects:PickyHead", summary="jitter >= 0",
                 options=CentroidOptions)
