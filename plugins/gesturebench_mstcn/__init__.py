"""Built-in temporal heads: MS-TCN++ (the paper's head), the original MS-TCN and a linear probe.

Registration is lazy: the factories are ``module:attr`` strings, so listing plugins imports
no torch.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl


@hookimpl
def gesturebench_register_heads(register: Any) -> None:
    register("mstcn++", "gesturebench_mstcn.heads:MSTCNPlusPlusHead", label="MS-TCN++",
             options="gesturebench_mstcn.options:MSTCNPlusPlusOptions", family="mstcn",
             capabilities=("default",),
             summary="MS-TCN++: dual-dilated prediction stage + 3 refinement stages (the paper)")
    register("mstcn", "gesturebench_mstcn.heads:MSTCNHead", label="MS-TCN",
             options="gesturebench_mstcn.options:MSTCNOptions", family="mstcn",
             summary="MS-TCN: 4 stages of 10 dilated residual layers")
    register("linear", "gesturebench_mstcn.heads:LinearHead", label="Linear",
             options="gesturebench_mstcn.options:LinearOptions", family="mstcn",
             summary="per-frame linear probe (no temporal context)")
