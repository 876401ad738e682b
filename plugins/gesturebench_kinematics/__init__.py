"""JIGSAWS robot kinematics as an encoder: 76 values per video frame, standardised per fold.

Registered lazily (``"module:attr"`` strings): listing plugins imports this file and the
options model only. The tuning phase ``standardise`` is the fold's tune stage: it computes the
standardisation statistics from the fold's tuning videos (its training users) only.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("jigsaws-kinematics", "gesturebench_kinematics.encoder:KinematicsEncoder",
             options="gesturebench_kinematics.options:KinematicsOptions", label="Kinematics",
             family="kinematics", tuning="gesturebench_kinematics.options:tuning_mode",
             capabilities=("no-pixels", "reads-files"),
             summary="JIGSAWS 76-D robot kinematics (all columns or named groups), aligned to "
                     "the video frames, standardised on the fold's training users")
