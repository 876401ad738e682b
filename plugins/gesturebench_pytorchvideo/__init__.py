"""Built-in gesturebench plugin: Kinetics-400 3D ResNets from pytorchvideo (I3D-R50, Slow-R50).

Registration only; torch and pytorchvideo are imported when an encoder is created.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    options = "gesturebench_pytorchvideo.options:VideoResNetOptions"
    tuning = "gesturebench_pytorchvideo.options:tuning_mode"
    files = "gesturebench_pytorchvideo.models:{}_weights_files"
    register("i3d-r50", "gesturebench_pytorchvideo.encoder:i3d_r50",
             options=options, label="I3D", family="pytorchvideo", tuning=tuning,
             weights_files=files.format("i3d_r50"),
             summary="I3D-R50 (pytorchvideo, Kinetics-400 8x8): 2048-D per frame from a "
                     "centred clip; supervised fine-tuning optional")
    register("resnet3d", "gesturebench_pytorchvideo.encoder:resnet3d",
             options=options, label="3DResNet", family="pytorchvideo", tuning=tuning,
             weights_files=files.format("slow_r50"),
             summary="3D ResNet-50 = pytorchvideo Slow-R50 (Kinetics-400 8x8): 2048-D per "
                     "frame; supervised fine-tuning optional")
