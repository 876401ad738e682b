"""An in-process plugin for ``tests/test_faults.py``: a deterministic weight-free encoder and a
head that can be told to fail, with lazy factories in ``gbfix_faults_objects``."""

from typing import Any, Literal

from pydantic import BaseModel, Field

from gesturebench.hookspecs import hookimpl


class FaultEncoderOptions(BaseModel):
    input_size: int = Field(8, description="frame side after resizing")
    weights: str = Field("none", description="nothing is learned")


class FaultHeadOptions(BaseModel):
    fail: Literal["none", "fit", "oserror", "exit"] = Field("none", description="how to fail")


class FaultDatasetOptions(BaseModel):
    root: str | None = Field(None, description="ignored")
    fail: Literal["bug", "permission", "module", "unicode"] = Field(
        "bug", description="what opening the dataset raises")


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("fault-encoder", "gbfix_faults_objects:PoolEncoder", options=FaultEncoderOptions,
             summary="2x2 average pooling of each frame; deterministic")


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("fault-head", "gbfix_faults_objects:FaultHead", options=FaultHeadOptions,
             summary="nearest class mean; raises where told to")


@hookimpl
def gesturebench_register_datasets(register: Any) -> None:
    register("fault-dataset", "gbfix_faults_objects:open_fault_dataset",
             options=FaultDatasetOptions, summary="a dataset that cannot be opened")
