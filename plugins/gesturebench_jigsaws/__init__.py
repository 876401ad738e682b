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
             options="gesturebench_jigsaws.options:JigsawsOptions", label="JIGSAWS",
             catalogue="gesturebench_jigsaws.catalogue:jigsaws_catalogue",
             summary="JIGSAWS (Suturing, Knot_Tying, Needle_Passing), release layout, LOUO/LOSO")
    register("rarp45", "gesturebench_jigsaws.rarp45:Rarp45Dataset",
             options="gesturebench_jigsaws.options:Rarp45Options", label="RARP-45",
             catalogue="gesturebench_jigsaws.catalogue:rarp45_catalogue",
             summary="RARP-45 radical prostatectomy, 60 fps, official train/test split")
    register("synthetic", "gesturebench_jigsaws.synthetic:SyntheticDataset",
             options="gesturebench_jigsaws.options:SyntheticOptions", label="synthetic",
             capabilities=("generate", "default"),  # data synth's default layout
             catalogue="gesturebench_jigsaws.catalogue:synthetic_catalogue",
             summary="generated JIGSAWS-layout data (root: auto generates it once into the cache)")
