"""Building pytorchvideo 3D ResNets (I3D-R50, Slow-R50) and reading their pooled embedding.

Only ``pytorchvideo.models`` / ``.models.hub`` are imported: pytorchvideo 0.1.5's transforms
package is broken on torchvision >= 0.17.

Weights: ``kinetics400`` (the pytorchvideo model-zoo checkpoint, looked for in torch.hub's
cache ``$TORCH_HOME/hub/checkpoints/<file>.pyth`` — or ``cache_dir`` — and downloaded there
when the network allows), a local file (a ``{"model_state": ...}`` checkpoint as the zoo ships,
or a plain state dict), or ``random`` (seeded).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from gesturebench.errors import GestureBenchError
from gesturebench.weights import (
    ResolvedWeights,
    download,
    load_state_strictly,
    read_state_dict,
    require_file,
    weights_kind,
)
from gesturebench_pytorchvideo.options import TAGS, VideoResNetOptions

if TYPE_CHECKING:  # pragma: no cover
    import torch

VideoArch = Literal["i3d_r50", "slow_r50"]
ZOO_ROOT = "https://dl.fbaipublicfiles.com/pytorchvideo/model_zoo/kinetics"
PRESETS: tuple[str, ...] = ("tiny",)
#: Kinetics normalisation of the pytorchvideo model zoo (hub/README.md).
KINETICS_MEAN = (0.45, 0.45, 0.45)
KINETICS_STD = (0.225, 0.225, 0.225)


@dataclass(frozen=True)
class ZooEntry:
    """What the pytorchvideo model zoo says about one model (8x8: 8 frames, 8 apart)."""

    builder: str  #: function name in ``pytorchvideo.models.hub``
    checkpoint: str  #: file name under :data:`ZOO_ROOT`
    frames_per_clip: int
    clip_stride: int
    input_size: int = 224


ZOO: dict[str, ZooEntry] = {
    "i3d_r50": ZooEntry("i3d_r50", "I3D_8x8_R50.pyth", 8, 8),
    "slow_r50": ZooEntry("slow_r50", "SLOW_8x8_R50.pyth", 8, 8),
}

#: The tiny preset: the same builder at 1/8 of the width (256-D output) with one residual
#: block per stage (the first, which carries the stride and projection), fed 64 px frames.
TINY_KWARGS: dict[str, Any] = {"stem_dim_out": 8}
TINY_BLOCKS_PER_STAGE = 1
TINY_INPUT_SIZE = 64


def torch_hub_dir() -> Path:
    """``torch.hub.get_dir()`` without importing torch, so that ``validate`` stays light:
    ``$TORCH_HOME/hub``, where ``$TORCH_HOME`` defaults to ``$XDG_CACHE_HOME/torch`` and that
    to ``~/.cache/torch`` (a test checks it against torch's)."""
    cache = os.environ.get("XDG_CACHE_HOME", os.path.join("~", ".cache"))
    return Path(os.environ.get("TORCH_HOME", os.path.join(cache, "torch"))).expanduser() / "hub"


def hub_checkpoint_dir(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """``cache_dir``, else torch.hub's checkpoint folder (``$TORCH_HOME/hub/checkpoints``)."""
    if cache_dir:
        return Path(cache_dir).expanduser()
    return torch_hub_dir() / "checkpoints"


def video_weights_files(arch: VideoArch, options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """The local file a real run reads ``weights`` from (``validate`` and ``--dry-run`` list
    it): a path, or the ``kinetics400`` checkpoint in torch.hub's cache (or ``cache_dir``)."""
    weights = str(options.get("weights", VideoResNetOptions.model_fields["weights"].default))
    if weights_kind(weights) == "path":
        return [(Path(weights).expanduser(), "video ResNet weights")]
    if weights in TAGS:
        entry = ZOO[arch]
        return [(hub_checkpoint_dir(options.get("cache_dir")) / entry.checkpoint,
                 f"{arch} weights {weights!r}, from {ZOO_ROOT}/{entry.checkpoint}")]
    return []


def i3d_r50_weights_files(options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """:func:`video_weights_files` of ``i3d-r50``."""
    return video_weights_files("i3d_r50", options)


def slow_r50_weights_files(options: Mapping[str, Any]) -> list[tuple[Path, str]]:
    """:func:`video_weights_files` of ``resnet3d`` (Slow-R50)."""
    return video_weights_files("slow_r50", options)


def resolve_video_weights(arch: VideoArch, weights: str = "kinetics400", *,
                          cache_dir: str | None = None, seed: int = 0) -> ResolvedWeights:
    """The file behind ``weights`` (downloaded into torch.hub's cache if missing and online)."""
    kind = weights_kind(weights)
    if kind == "random":
        return ResolvedWeights("random", "random", None, seed)
    if kind == "path":
        return ResolvedWeights("path", str(weights), require_file(weights), seed)
    if weights not in TAGS:
        raise GestureBenchError(f"unknown weights {weights!r} for {arch}; use random, a file "
                                f"path, or one of the tags: {', '.join(TAGS)}")
    entry = ZOO[arch]
    target = hub_checkpoint_dir(cache_dir) / entry.checkpoint
    if target.is_file():
        return ResolvedWeights("tag", weights, target, seed)
    path = download(f"{ZOO_ROOT}/{entry.checkpoint}", target, f"{arch} weights {weights!r}")
    return ResolvedWeights("tag", weights, path, seed)


def build_video_model(arch: VideoArch, weights: str = "kinetics400", *,
                      preset: str | None = None, cache_dir: str | None = None,
                      seed: int = 0) -> tuple[torch.nn.Module, ResolvedWeights]:
    """``(net, resolved weights)``: a pytorchvideo ``Net`` in eval mode on the CPU."""
    import torch
    from pytorchvideo.models import hub

    if arch not in ZOO:
        raise GestureBenchError(f"unknown video architecture {arch!r}; known: {', '.join(ZOO)}")
    if preset is not None and preset not in PRESETS:
        raise GestureBenchError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    if preset is not None and weights_kind(weights) == "tag":
        raise GestureBenchError(f"preset {preset!r} has no pretrained weights; use "
                                f"weights=random or a file saved from a {preset} model")
    resolved = resolve_video_weights(arch, weights, cache_dir=cache_dir, seed=seed)
    kwargs = dict(TINY_KWARGS) if preset == "tiny" else {}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = getattr(hub, ZOO[arch].builder)(pretrained=False, **kwargs)
    if preset == "tiny":
        for block in net.blocks:
            if hasattr(block, "res_blocks"):
                block.res_blocks = block.res_blocks[:TINY_BLOCKS_PER_STAGE]
    if resolved.path is not None:
        load_video_state(net, resolved.path, arch=arch)
    net.eval()
    return net, resolved


def load_video_state(net: torch.nn.Module, path: Path, *, arch: str = "model") -> None:
    """Load ``path`` into ``net`` strictly; one-line errors naming the file."""
    state = read_state_dict(path, ("model_state", "state_dict", "model_state_dict"))
    load_state_strictly(net, state, path=path, what=arch)


def embedding_dim(net: torch.nn.Module) -> int:
    """Width of :func:`video_features` (the head's input: 2048 for the R50s)."""
    return int(net.blocks[-1].proj.in_features)


def video_features(net: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """The penultimate pooled embedding of ``(N, 3, T, H, W)`` clips: every block but the
    head, then a global average over time and space — what the head's pooling computes for
    the zoo's 8x224² input, but valid for any ``T`` and size.

    A temporal max-pool longer than the clip (I3D's stage-1 pool on a single frame, the
    paper's "frame fed alone" mode) is shortened to the clip, as the paper shortened I3D's
    average-pool kernel to ``[1, 7, 7]``.
    """
    import torch
    import torch.nn.functional as F

    for block in net.blocks[:-1]:
        if isinstance(block, torch.nn.MaxPool3d) and x.shape[2] < _t(block.kernel_size):
            k, s = _tuple3(block.kernel_size), _tuple3(block.stride or block.kernel_size)
            x = F.max_pool3d(x, (x.shape[2], k[1], k[2]), (x.shape[2], s[1], s[2]),
                             padding=(0, *_tuple3(block.padding)[1:]))
        else:
            x = block(x)
    return x.mean(dim=(2, 3, 4))


def _tuple3(v: Any) -> tuple[int, int, int]:
    return tuple(v) if isinstance(v, (tuple, list)) else (v, v, v)  # type: ignore[return-value]


def _t(kernel: Any) -> int:
    return int(_tuple3(kernel)[0])
