"""gesturebench-example-head: registers the ``gru`` temporal head."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    # head.py imports torch, so it is named by a string and imported on first use; the
    # options model is in options.py, which imports no torch, for `gesturebench validate`.
    register("gru", "gesturebench_example_head.head:GRUHead",
             options="gesturebench_example_head.options:GRUOptions",
             label="BiGRU", family="rnn",
             summary="a bidirectional GRU over each video's features; per-frame softmax")
