"""The ``clip-vit-b16`` and ``clip-rn50`` encoders: frozen CLIP image towers, one frame at a time.

This is the paper's feature extraction: every frame is encoded on its own (no temporal
context). Options (all keyword, all in :meth:`ClipEncoder.config` if they change features):

- ``weights``: ``openai`` (default), another open_clip tag, ``actionclip-k400`` (ViT-B/16:
  ActionCLIP's Kinetics-400 checkpoint, the paper code's weights), a file path, or ``random``.
- ``feature``: ``pre_proj`` (default; ViT-B/16 768-D CLS token after ``ln_post``, the paper's)
  or ``proj`` (512-D joint-space embedding). RN50 always gives its 1024-D attention-pool output.
  In the joint space, :meth:`ClipEncoder.embed_texts` gives the label texts to match frames to.
- ``preset``: ``tiny`` for tests and the demo (random weights, 64 px).
- ``quick_gelu``: ``None`` infers (True for OpenAI weights, from a tag *or* a path).
- ``cache_dir``: where tagged weights are looked for and downloaded to.
- ``batch_size``: frames per forward pass (speed only; not part of the config).
- ``seed``: seed of random initialisation.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, EncoderSpec, Gesture, LabelText
from gesturebench.weights import weights_kind
from gesturebench_clip import actionclip
from gesturebench_clip.models import (
    FEATURES,
    HUB_LOCATIONS,
    Arch,
    build_clip,
    clip_preprocess_spec,
    clip_weights,
    clip_weights_sha256,
    feature_dim,
    hub_cached_file,
    hub_files,
    hub_repo,
    image_features,
    is_vit,
    own_tag_file,
    own_tag_target,
)

if TYPE_CHECKING:  # pragma: no cover
    import torch


class ClipEncoder(Encoder):
    """A CLIP image tower as a frame encoder (``spec.frames_per_clip == 1``)."""

    def __init__(self, arch: Arch, name: str, *, weights: str = "openai",
                 feature: str = "pre_proj", preset: str | None = None,
                 cache_dir: str | None = None, quick_gelu: bool | None = None,
                 batch_size: int = 64, seed: int = 0) -> None:
        if feature not in FEATURES:
            raise GestureBenchError(f"{name}: unknown feature {feature!r}; use "
                                    f"{' or '.join(FEATURES)}")
        self.arch = arch
        self.model = build_clip(arch, str(weights), preset=preset, cache_dir=cache_dir,
                                quick_gelu=quick_gelu, seed=int(seed))
        for p in self.model.parameters():
            p.requires_grad_(False)
        # RN50 has one image feature whatever is asked for: keep the cache key honest.
        self.feature = feature if is_vit(self.model) else "attnpool"
        self.preset = preset
        self.seed = int(seed)
        self.batch_size = int(batch_size)
        size, mean, std = clip_preprocess_spec(self.model)
        self.spec = EncoderSpec(
            name=name,
            feature_dim=feature_dim(self.model, arch, feature),
            input_size=size, mean=mean, std=std,
            weights=str(weights),
            frames_per_clip=1, clip_stride=1, tuning="none",
            channels_last=not is_vit(self.model),
        )

    @property
    def module(self) -> torch.nn.Module:
        """The image tower (the text tower is not needed to encode frames)."""
        return self.model.visual

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        """``(N, 3, H, W)`` normalised frames → ``(N, feature_dim)``."""
        feature = "proj" if self.feature == "proj" else "pre_proj"
        return image_features(self.model, batch, feature)  # type: ignore[arg-type]

    def config(self) -> dict[str, Any]:
        resolved = clip_weights(self.model)
        cfg: dict[str, Any] = {
            "arch": self.arch,
            "weights": resolved.value if resolved.kind != "path" else "file",
            "feature": self.feature,
            "preset": self.preset,
            "quick_gelu": bool(getattr(self.model, "gesturebench_quick_gelu", True)),
        }
        if resolved.kind == "random":
            cfg["seed"] = self.seed
        return cfg

    def weights_sha256(self) -> str:
        """sha256 of the loaded file; of ``random:<seed>`` for random init."""
        return clip_weights_sha256(self.model)

    def embed_texts(self, gestures: Sequence[Gesture], *,
                    label_text: LabelText = "description") -> np.ndarray:
        """The label texts in the joint space (:mod:`gesturebench_clip.text`)."""
        import open_clip

        from gesturebench_clip.text import check_joint_space, embed_prompts, gesture_text

        check_joint_space(self.spec.name, self.feature, is_vit(self.model))
        texts = [gesture_text(g, label_text) for g in gestures]
        return embed_prompts(self.model, open_clip.get_tokenizer(self.arch), texts)


def clip_weights_files(arch: Arch, options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """The local file behind ``weights``, for ``validate`` and ``--dry-run``: a path, the
    ``actionclip-k400`` file, or an ``openai`` tag's file where it was found (put by hand, or in
    the Hugging Face cache) and else where the offline error asks for it. Rarer open_clip tags
    are left out: looking them up imports open_clip (and torch)."""
    weights = str(options.get("weights", "openai"))
    cache_dir = options.get("cache_dir")
    if weights == actionclip.TAG:
        return [(actionclip.tag_file(cache_dir),
                 f"CLIP weights {weights!r}, published in {actionclip.ZOO}")]
    if weights_kind(weights) == "path":
        return [(Path(weights).expanduser(), "CLIP weights")]
    hub = HUB_LOCATIONS.get((arch, weights))
    if hub is None:
        return []
    found = own_tag_file(arch, weights, cache_dir) or hub_cached_file(hub, cache_dir)
    if found is not None:
        return [(found, f"CLIP {arch} weights {weights!r}")]
    name = hub_files(hub)[0]
    target = own_tag_target(arch, weights, name, cache_dir)
    return [(target, f"CLIP {arch} weights {weights!r}, from "
                     f"https://huggingface.co/{hub_repo(hub)}/resolve/main/{name}")]


def vit_b16_weights_files(options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """:func:`clip_weights_files` of ViT-B/16 (``clip-vit-b16``, ``bridge-prompt-vit-b16``)."""
    return clip_weights_files("ViT-B-16", options)


def rn50_weights_files(options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """:func:`clip_weights_files` of RN50 (``clip-rn50``, ``bridge-prompt-rn50``)."""
    return clip_weights_files("RN50", options)


def check_options(name: str, cls: type, options: dict[str, Any], skip: int = 2) -> None:
    """Unknown options are a one-line user error listing the known ones."""
    params = list(inspect.signature(cls.__init__).parameters)[skip + 1:]
    unknown = sorted(set(options) - set(params))
    if unknown:
        raise GestureBenchError(f"{name}: unknown option(s) {', '.join(unknown)}; "
                                f"known: {', '.join(params)}")


def clip_vit_b16(**options: Any) -> ClipEncoder:
    """Factory for ``clip-vit-b16``."""
    check_options("clip-vit-b16", ClipEncoder, options)
    return ClipEncoder("ViT-B-16", "clip-vit-b16", **options)


def clip_rn50(**options: Any) -> ClipEncoder:
    """Factory for ``clip-rn50``."""
    check_options("clip-rn50", ClipEncoder, options)
    return ClipEncoder("RN50", "clip-rn50", **options)
