"""Built-in datasets: JIGSAWS, RARP-45 and the synthetic JIGSAWS-layout generator.

Registered through the public hook with lazy ``"module:attr"`` factories, so listing plugins
imports nothing but this file (no OpenCV, no torch).
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_datasets(register: Any) -> None:
    register("jigsaws", "gesturebench_jigsaws.jigsaws:JigsawsDataset",
             summary="JIGSAWS (Suturing, Knot_Tying, Needle_Passing), release layout, LOUO/LOSO")
    register("rarp45", "gesturebench_jigsaws.rarp45:Rarp45Dataset",
             summary="RARP-45 radical prostatectomy, 60 fps, official train/test split")
    register("synthetic", "gesturebench_jigsaws.synthetic:SyntheticDataset",
             summary="generated JIGSAWS-layout data (root: auto generates it once into the cache)")
