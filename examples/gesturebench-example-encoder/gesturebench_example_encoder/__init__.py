"""gesturebench-example-encoder: registers the ``colour-histogram`` encoder."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    # The factory and the options model are "module:attr" strings: encoder.py (and torch) is
    # imported only when someone builds this encoder; options.py, which imports no torch, when
    # a suite is checked. `gesturebench plugins --lazy` imports neither; plain
    # `gesturebench plugins` imports both, to check that they resolve.
    register("colour-histogram", "gesturebench_example_encoder.encoder:ColourHistogramEncoder",
             options="gesturebench_example_encoder.options:ColourHistogramOptions",
             label="ColourHist", family="histogram",
             summary="per-cell RGB colour histograms of each frame; no weights")
