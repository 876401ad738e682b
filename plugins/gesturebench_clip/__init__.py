"""Built-in gesturebench plugin: CLIP image encoders (open_clip ViT-B/16 and RN50).

Registration only; open_clip and torch are imported when an encoder is created.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    files = "gesturebench_clip.encoder:{}_weights_files"
    # "text": embed_texts gives label texts in the joint space (with feature: proj)
    register("clip-vit-b16", "gesturebench_clip.encoder:clip_vit_b16",
             options="gesturebench_clip.options:ClipVitB16Options", label="CLIP-ViT",
             family="clip", capabilities=("text",),
             weights_files=files.format("vit_b16"),
             summary="CLIP ViT-B/16 frame features (open_clip; 768-D pre-projection CLS by "
                     "default, as the paper)")
    register("clip-rn50", "gesturebench_clip.encoder:clip_rn50",
             options="gesturebench_clip.options:ClipRn50Options", label="CLIP-ResNet50",
             family="clip", capabilities=("text",),
             weights_files=files.format("rn50"),
             summary="CLIP RN50 frame features (open_clip; 1024-D attention-pool output)")
