"""The options of ``clip-vit-b16`` and ``clip-rn50``, declared for validation (no torch here)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gesturebench.options import PluginOptions


class ClipOptions(PluginOptions):
    weights: str = Field("openai", description="random, an open_clip tag (openai), "
                         "actionclip-k400 (ViT-B/16 only: ActionCLIP's Kinetics-400 checkpoint, "
                         "the paper code's starting weights) or a file path")
    feature: Literal["pre_proj", "proj"] = Field(
        "pre_proj", description="ViT: 768-D CLS after ln_post (the paper's) or 512-D joint space")
    preset: Literal["tiny"] | None = Field(None, description="tiny: random 64 px towers (tests)")
    cache_dir: str | None = Field(None, description="where tagged weights are looked for")
    quick_gelu: bool | None = Field(None, description="None infers (OpenAI weights: True)")
    batch_size: int = Field(64, ge=1, description="frames per forward pass (speed only)")
    seed: int = Field(0, description="seed of random initialisation")
