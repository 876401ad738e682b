"""gesturebench-example-protocol: registers the ``user-halves`` protocol."""

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_protocols(register: Any) -> None:
    # a string keeps the plugin lazy; the options model is what `validate` checks a suite's
    # `options:` and `grid:` against, and what `plan` receives, defaults filled in.
    register("user-halves", "gesturebench_example_protocol.protocol:UserHalves",
             options="gesturebench_example_protocol.options:UserHalvesOptions",
             summary="two folds: each tests half of the users and trains (and tunes) on the "
                     "other half")
