"""Built-in gesturebench plugin: the baselines the paper's code really used.

``i3d-inception`` (Inception-v1 I3D from ``rgb-imagenet``, fine-tuned with the code's BCE
recipe) and ``r3d-50`` (the code's 3D-ResNet-50, trained from scratch with 16 classes), beside
the modern pytorchvideo ``i3d-r50`` and ``resnet3d``. Registration only; torch is imported when
an encoder is created.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    tuning = "gesturebench_papercode.options:tuning_mode"
    # pytorchvideo: the clip sampling and weights hash; bridge_prompt: its clip augmentation
    needs = ("pytorchvideo", "bridge_prompt")
    register("i3d-inception", "gesturebench_papercode.encoder:i3d_inception",
             options="gesturebench_papercode.options:InceptionI3dOptions", label="I3D",
             family="paper-code", tuning=tuning, needs=needs,
             weights_files="gesturebench_papercode.options:InceptionI3dOptions.weights_files",
             summary="Inception-v1 I3D as the paper's code (rgb-imagenet, BCE fine-tuning per "
                     "fold): 1024-D per frame, each frame fed alone")
    register("r3d-50", "gesturebench_papercode.encoder:r3d_50",
             options="gesturebench_papercode.options:Resnet3dOptions", label="3DResNet",
             family="paper-code", tuning=tuning, needs=needs,
             weights_files="gesturebench_papercode.options:Resnet3dOptions.weights_files",
             summary="3D-ResNet-50 as the paper's code (from scratch per fold, 16 classes with "
                     "background): 2048-D per frame repeated 16 times")
