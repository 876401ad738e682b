"""Built-in gesturebench plugin: Bridge-Prompt prompt tuning of CLIP (ViT-B/16 and RN50).

Registration only; torch and open_clip are imported when an encoder is created.
"""

from __future__ import annotations

from typing import Any

from gesturebench.hookspecs import hookimpl

__version__ = "0.1.0"


@hookimpl
def gesturebench_register_encoders(register: Any) -> None:
    register("bridge-prompt-vit-b16", "gesturebench_bridge_prompt.encoder:bridge_prompt_vit_b16",
             options="gesturebench_bridge_prompt.schema:BridgePromptVitB16Options",
             label="BP-ViT", family="bridge-prompt", tuning="bridge-prompt",
             capabilities=("text",),  # embed_texts: the tuned text tower (feature: proj)
             needs=("clip",),  # the CLIP towers, their weights and prompt templates
             weights_files="gesturebench_clip.encoder:vit_b16_weights_files",
             summary="CLIP ViT-B/16 prompt-tuned with Bridge-Prompt per fold; frame features "
                     "from the tuned image tower (768-D pre-projection by default)")
    register("bridge-prompt-rn50", "gesturebench_bridge_prompt.encoder:bridge_prompt_rn50",
             options="gesturebench_bridge_prompt.schema:BridgePromptRn50Options",
             label="BP-ResNet50", family="bridge-prompt", tuning="bridge-prompt",
             capabilities=("text",), needs=("clip",),
             weights_files="gesturebench_clip.encoder:rn50_weights_files",
             summary="CLIP RN50 prompt-tuned with Bridge-Prompt per fold; 1024-D attention-pool "
                     "frame features from the tuned image tower")
