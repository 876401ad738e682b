"""gesturebench-example-encoder: registers the ``colour-histogram`` encoder."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    # The factory is a "module:attr" string, so encoder.py (and torch) is imported only when
    # someone builds this encoder, never when `gesturebench plugins` lists it.
    register("colour-histogram", "gesturebench_example_encoder.encoder:ColourHistogramEncoder",
             summary="per-cell RGB colour histograms of each frame; no weights")
