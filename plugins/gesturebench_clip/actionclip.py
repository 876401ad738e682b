"""The ``actionclip-k400`` weights tag: ActionCLIP's Kinetics-400 ViT-B/16 (32 frames).

Why a tag of its own: the paper's code starts Bridge-Prompt tuning (and its untuned "CLIP"
extraction) from this file, not from OpenAI CLIP; its configs name it ``./models/vit-16-32f.pt``
and it silently falls back to OpenAI CLIP when the file is missing. Here a missing file is a
one-line error instead. The file is not downloadable by script (the ActionCLIP project's model
zoo links to a cloud drive), so it is looked for at one place only:
``$GESTUREBENCH_WEIGHTS/actionclip/vit-b-16-32f.pt`` (or ``cache_dir``); a file elsewhere is
passed as ``weights: <path>``.

Layout read (what ActionCLIP's training saves and what the paper's code loads): a ``torch.save``
dict whose ``model_state_dict`` is the OpenAI-layout CLIP state dict (keys possibly prefixed
``module.``, tensors possibly fp16), next to ``fusion_model_state_dict``, ``optimizer_state_dict``
and ``epoch``. Only ``model_state_dict`` is taken: ActionCLIP's fusion module is not part of
CLIP. Every CLIP key must fit the model exactly; the first that does not is named in the error.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gesturebench.errors import GestureBenchError
from gesturebench.weights import ResolvedWeights, error_line, missing_weights, weights_dir

if TYPE_CHECKING:  # pragma: no cover
    import torch

TAG = "actionclip-k400"
ARCH = "ViT-B-16"
SUBDIR = "actionclip"
FILE_NAME = "vit-b-16-32f.pt"
#: Where the file is published (the paper's code calls it ``vit-16-32f.pt``).
ZOO = "the ActionCLIP project's model zoo, https://github.com/sallymmx/ActionCLIP"
#: Top-level keys of an ActionCLIP training checkpoint that are not CLIP.
NOT_CLIP = ("fusion_model_state_dict", "optimizer_state_dict", "epoch")


def tag_file(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where the tag's file must be: ``<weights_dir>/actionclip/vit-b-16-32f.pt``."""
    return weights_dir(cache_dir) / SUBDIR / FILE_NAME


def resolve(arch: str, *, cache_dir: str | None = None, seed: int = 0) -> ResolvedWeights:
    """The tag's file, or a one-line :class:`WeightsNotFoundError` naming it and the zoo."""
    if arch != ARCH:
        raise GestureBenchError(f"weights {TAG!r} are a ViT-B/16 checkpoint; CLIP {arch} cannot "
                                "load them (use weights: openai, random or a path)")
    target = tag_file(cache_dir)
    if not target.is_file():
        raise missing_weights(f"ActionCLIP Kinetics-400 ViT-B/16 weights {TAG!r}", target,
                              reason=f"published in {ZOO}")
    return ResolvedWeights("tag", TAG, target, seed)


def clip_state(checkpoint: Any, path: Path) -> dict[str, Any]:
    """The CLIP state dict inside an ActionCLIP-layout checkpoint, ``module.`` stripped."""
    if not isinstance(checkpoint, Mapping):
        raise GestureBenchError(f"{path}: not an ActionCLIP checkpoint (found "
                                f"{type(checkpoint).__name__}, expected a dict with "
                                "model_state_dict)")
    state = checkpoint.get("model_state_dict", checkpoint)
    if not isinstance(state, Mapping):
        raise GestureBenchError(f"{path}: model_state_dict is a {type(state).__name__}, not a "
                                "state dict")
    if state is checkpoint:  # a bare state dict: leave the training extras out all the same
        state = {k: v for k, v in state.items() if k not in NOT_CLIP}
    return {(k[len("module."):] if k.startswith("module.") else k): v for k, v in state.items()}


def first_bad_key(expected: Mapping[str, Any], state: Mapping[str, Any]) -> str | None:
    """Why ``state`` does not fit ``expected`` (a model's state dict), naming the first key
    that is unexpected or misshapen (in the file's order), else the first missing one."""
    for key, value in state.items():
        if key not in expected:
            return f"unexpected key {key!r}"
        want, got = tuple(expected[key].shape), tuple(getattr(value, "shape", ()))
        if want != got:
            return f"key {key!r} has shape {got}, expected {want}"
    missing = [k for k in expected if k not in state]
    return f"missing key {missing[0]!r}" if missing else None


def is_training_checkpoint(checkpoint: Mapping[str, Any]) -> bool:
    """True for the layout ActionCLIP (and the paper's Bridge-Prompt code) saves."""
    return isinstance(checkpoint.get("model_state_dict"), Mapping) and any(
        k in checkpoint for k in NOT_CLIP)


def load(model: torch.nn.Module, path: Path) -> None:
    """Load the CLIP keys of the ActionCLIP checkpoint at ``path`` into ``model`` (fp16
    tensors are cast to the model's dtype), all of them or none."""
    import torch

    try:
        checkpoint = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise GestureBenchError(f"{path}: cannot read weights ({error_line(exc)})") from None
    load_checkpoint(model, checkpoint, path)


def load_checkpoint(model: torch.nn.Module, checkpoint: Any, path: Path,
                    what: str = "the CLIP ViT-B/16 of ActionCLIP") -> None:
    """:func:`load` for a checkpoint already read from ``path``."""
    state = clip_state(checkpoint, path)
    expected = model.state_dict()
    bad = first_bad_key(expected, state)
    if bad is not None:
        raise GestureBenchError(f"{path}: weights do not fit {what}: {bad}")
    model.load_state_dict(state, strict=True)
