"""An in-process plugin implementing all five hooks; tests register it on a PluginHost."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("fixture-encoder", "gbfix_objects:FixtureEncoder", summary="a random projection")


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("fixture-head", "gbfix_objects:CentroidHead", summary="nearest class mean")


@hookimpl
def gesturebench_register_datasets(register: Any) -> None:
    register("fixture-dataset", "gbfix_objects:FixtureDataset", summary="in memory")


@hookimpl
def gesturebench_register_protocols(register: Any) -> None:
    register("fixture-protocol", "gbfix_objects:FixtureProtocol", summary="untuned folds")


@hookimpl
def gesturebench_register_executors(register: Any) -> None:
    register("fixture-serial", "gbfix_objects:SerialExecutor", summary="in order, in process")
