"""Building open_clip CLIP models (ViT-B/16, RN50) and reading image features out of them.

Public API (the Bridge-Prompt plugin builds on it):

- :func:`build_clip` — random (seeded), an open_clip pretrained tag, the tag
  ``actionclip-k400`` (ActionCLIP's Kinetics-400 ViT-B/16, :mod:`.actionclip`), or a local
  ``.pt`` / ``.safetensors`` file; ``preset="tiny"`` for tests and the demo.
- :func:`image_features` — ``pre_proj`` (ViT: the CLS token after ``ln_post``, before ``proj``;
  768-D for ViT-B/16, what the paper fed MS-TCN++) or ``proj`` (the joint-space embedding).
  RN50 gives its attention-pool output (1024-D) for both, as the paper's code did.
- :func:`feature_dim`, :func:`clip_preprocess_spec`, :func:`clip_weights`,
  :func:`clip_weights_sha256`.

QuickGELU: OpenAI-trained weights need it, and open_clip turns it on only for the ``openai``
*tag*; a fine-tuned OpenAI-derived file loaded from a path would silently run with GELU and
score lower (open_clip #771). So ``quick_gelu=None`` infers True for tags trained with it
(``actionclip-k400`` too: it is fine-tuned from OpenAI CLIP) and for every path (and for random
init: the OpenAI architecture); pass ``quick_gelu=False`` to load a GELU-trained file.
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from gesturebench.errors import GestureBenchError, WeightsNotFoundError
from gesturebench.weights import (
    ResolvedWeights,
    download,
    error_line,
    is_offline,
    load_state_strictly,
    missing_weights,
    require_file,
    weights_dir,
    weights_kind,
)
from gesturebench_clip import actionclip

if TYPE_CHECKING:  # pragma: no cover
    import open_clip
    import torch

Arch = Literal["ViT-B-16", "RN50"]
Feature = Literal["pre_proj", "proj"]
ARCHS: tuple[str, ...] = ("ViT-B-16", "RN50")
FEATURES: tuple[str, ...] = ("pre_proj", "proj")
PRESETS: tuple[str, ...] = ("tiny",)

#: Tiny versions of each family (random weights only): same code paths, seconds on a CPU.
TINY_CONFIGS: dict[str, dict[str, Any]] = {
    "ViT-B-16": {
        "embed_dim": 64,
        "vision_cfg": {"image_size": 64, "patch_size": 16, "width": 64, "layers": 2,
                       "head_width": 32},
        "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 64, "heads": 2,
                     "layers": 2},
    },
    "RN50": {
        "embed_dim": 64,
        "vision_cfg": {"image_size": 64, "layers": [1, 1, 1, 1], "width": 16,
                       "patch_size": None},
        "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 64, "heads": 2,
                     "layers": 2},
    },
}

_WEIGHTS_ATTR = "gesturebench_weights"
_SHA_ATTR = "gesturebench_weights_sha256"
_HF_FILES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")
_WRAPPER_KEYS = ("state_dict", "model_state_dict", "model_state", "model")
_JIT_EXTRA_KEYS = ("input_resolution", "context_length", "vocab_size")


def _check(arch: str, preset: str | None) -> None:
    if arch not in ARCHS:
        raise GestureBenchError(f"unknown CLIP architecture {arch!r}; known: {', '.join(ARCHS)}")
    if preset is not None and preset not in PRESETS:
        raise GestureBenchError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")


@contextlib.contextmanager
def _quiet_open_clip() -> Iterator[None]:
    """open_clip logs "initialized randomly" even when we load the weights ourselves next."""
    logger = logging.getLogger("open_clip")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


#: open_clip's Hugging Face locations of the tags that are found without importing open_clip
#: (``validate`` and ``--dry-run`` stay torch-free); a test checks them against open_clip.
HUB_LOCATIONS: dict[tuple[str, str], str] = {
    ("ViT-B-16", "openai"): "timm/vit_base_patch16_clip_224.openai/",
    ("RN50", "openai"): "timm/resnet50_clip.openai/",
}


def own_tag_file(arch: str, tag: str, cache_dir: str | None = None) -> Path | None:
    """The file of ``tag`` put by hand (or downloaded) in ``<weights_dir>/open_clip/``."""
    own = weights_dir(cache_dir) / "open_clip"
    for suffix in (".safetensors", ".bin", ".pt"):
        candidate = own / f"{arch}-{tag}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def own_tag_target(arch: str, tag: str, source: str, cache_dir: str | None = None) -> Path:
    """Where the file of ``tag``, downloaded from ``source`` (its suffix kept), is saved, and
    where the offline error asks for it: ``<weights_dir>/open_clip/<arch>-<tag><suffix>``."""
    return weights_dir(cache_dir) / "open_clip" / f"{arch}-{tag}{Path(source).suffix or '.pt'}"


def hub_repo(hub: str) -> str:
    """The repository of an open_clip ``hf_hub`` location (``repo/`` or ``repo/file``)."""
    return hub.rstrip("/") if hub.endswith("/") else hub.rsplit("/", 1)[0]


def hub_files(hub: str) -> tuple[str, ...]:
    """The file names that an open_clip ``hf_hub`` location may hold, in open_clip's order."""
    return _HF_FILES if hub.endswith("/") else (hub.rsplit("/", 1)[1],)


def hub_cached_file(hub: str, cache_dir: str | None = None) -> Path | None:
    """The file of an open_clip ``hf_hub`` location in the Hugging Face cache, if it is there
    (no network: only the cache is read)."""
    from huggingface_hub import try_to_load_from_cache

    for name in hub_files(hub):
        hit = try_to_load_from_cache(hub_repo(hub), name, cache_dir=cache_dir)
        if isinstance(hit, str) and Path(hit).is_file():
            return Path(hit)
    return None


def resolve_clip_weights(arch: Arch, weights: str = "openai", *, cache_dir: str | None = None,
                         seed: int = 0) -> ResolvedWeights:
    """Find the file behind ``weights`` without loading it.

    A tag is looked for, in order, at ``<weights_dir>/open_clip/<arch>-<tag>.{safetensors,bin,pt}``
    (the place the offline error names), in the Hugging Face hub cache (where open_clip puts
    it), and in ``~/.cache/clip`` (open_clip's URL downloads); failing all three it is
    downloaded to the first place, or :class:`WeightsNotFoundError` says where to put it.
    """
    import open_clip

    kind = weights_kind(weights)
    if kind == "random":
        return ResolvedWeights("random", "random", None, seed)
    if kind == "path":
        return ResolvedWeights("path", str(weights), require_file(weights), seed)
    if weights == actionclip.TAG:
        return actionclip.resolve(arch, cache_dir=cache_dir, seed=seed)
    cfg = open_clip.get_pretrained_cfg(arch, weights)
    if not cfg:
        tags = open_clip.list_pretrained_tags_by_model(arch)
        raise GestureBenchError(f"unknown weights {weights!r} for CLIP {arch}; use random, a file "
                                f"path, or one of the tags: {', '.join(tags)}")
    found = own_tag_file(arch, weights, cache_dir)
    if found is not None:
        return ResolvedWeights("tag", weights, found, seed)
    sources: list[tuple[str, Path]] = []
    hub = cfg.get("hf_hub") or ""
    if hub:
        hit = hub_cached_file(hub, cache_dir)
        if hit is not None:
            return ResolvedWeights("tag", weights, hit, seed)
        for name in hub_files(hub):
            sources.append((f"https://huggingface.co/{hub_repo(hub)}/resolve/main/{name}",
                            own_tag_target(arch, weights, name, cache_dir)))
    url = cfg.get("url") or ""
    if url:
        legacy = Path(cache_dir or Path.home() / ".cache" / "clip").expanduser() / Path(url).name
        if legacy.is_file():
            return ResolvedWeights("tag", weights, legacy, seed)
        sources.append((url, own_tag_target(arch, weights, url, cache_dir)))
    if not sources:
        raise missing_weights(f"CLIP {arch} weights {weights!r}",
                              own_tag_target(arch, weights, "weights.pt", cache_dir))
    what = f"CLIP {arch} weights {weights!r}"
    if is_offline():
        raise missing_weights(what, sources[0][1], sources[0][0], "offline")
    errors = []
    for src, target in sources:
        try:
            return ResolvedWeights("tag", weights, download(src, target, what), seed)
        except WeightsNotFoundError as exc:
            errors.append(exc)
    raise errors[0]


def _tag_quick_gelu(arch: Arch, tag: str) -> bool:
    """Whether the weights of ``tag`` were trained with QuickGELU."""
    if tag == actionclip.TAG:
        return True  # fine-tuned from OpenAI CLIP
    import open_clip

    return bool(open_clip.get_pretrained_cfg(arch, tag).get("quick_gelu", False))


def infer_quick_gelu(arch: Arch, resolved: ResolvedWeights, quick_gelu: bool | None) -> bool:
    """QuickGELU unless told otherwise, except for tags trained with GELU (see module doc)."""
    if quick_gelu is not None:
        if resolved.kind == "tag":
            wanted = _tag_quick_gelu(arch, resolved.value)
            if wanted != quick_gelu:
                warnings.warn(f"CLIP {arch} weights {resolved.value!r} were trained with "
                              f"quick_gelu={wanted}, but quick_gelu={quick_gelu} was asked for",
                              UserWarning, stacklevel=3)
        return bool(quick_gelu)
    if resolved.kind == "tag":
        return _tag_quick_gelu(arch, resolved.value)
    return True


def build_clip(arch: Arch, weights: str = "openai", *, preset: str | None = None,
               cache_dir: str | None = None, quick_gelu: bool | None = None,
               seed: int = 0) -> open_clip.model.CLIP:
    """An open_clip ``CLIP`` in eval mode on the CPU, in fp32.

    ``weights``: ``random`` (seeded by ``seed``: the same model every time, so cache keys that
    use ``random:<seed>`` are honest), an open_clip tag (``openai``, ...), ``actionclip-k400``
    (ActionCLIP's Kinetics-400 ViT-B/16, loaded strictly from its training checkpoint; see
    :mod:`gesturebench_clip.actionclip`), or a file path
    (``.pt`` / ``.pth`` / ``.safetensors``; plain, ``{"state_dict": ...}``-wrapped, DataParallel
    ``module.``-prefixed, or an OpenAI TorchScript archive). ``preset="tiny"`` builds a small
    model of the same family (see :data:`TINY_CONFIGS`); it accepts random weights or a file
    saved from a tiny model. The resolved weights are kept on the model
    (:func:`clip_weights`).
    """
    import open_clip
    import torch

    _check(arch, preset)
    if preset is not None and weights_kind(weights) == "tag":
        raise GestureBenchError(f"preset {preset!r} has no pretrained weights; use "
                                f"weights=random or a file saved from a {preset} model")
    resolved = resolve_clip_weights(arch, weights, cache_dir=cache_dir, seed=seed)
    qg = infer_quick_gelu(arch, resolved, quick_gelu)
    overrides = dict(TINY_CONFIGS[arch]) if preset == "tiny" else {}
    with torch.random.fork_rng(devices=[]), _quiet_open_clip(), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # open_clip's own QuickGELU notice
        torch.manual_seed(seed)
        model = open_clip.create_model(arch, pretrained=None, force_quick_gelu=qg,
                                       device="cpu", precision="fp32", **overrides)
        if preset == "tiny" and resolved.path is None:
            _calibrate_batch_norm(model.visual, overrides["vision_cfg"]["image_size"])
    if resolved.kind == "tag" and resolved.value == actionclip.TAG:
        actionclip.load(model, resolved.path)  # type: ignore[arg-type]
    elif resolved.path is not None:
        load_clip_state(model, resolved.path, arch=arch)
    if resolved.kind == "tag" and resolved.value != actionclip.TAG:  # the tag's preprocessing
        cfg = open_clip.get_pretrained_cfg(arch, resolved.value)
        pp = dict(open_clip.get_model_preprocess_cfg(model))
        pp.update({k: cfg[k] for k in ("mean", "std", "interpolation", "resize_mode")
                   if k in cfg})
        open_clip.model.set_model_preprocess_cfg(model, pp)
    model.eval()
    setattr(model, _WEIGHTS_ATTR, resolved)
    # the identity of what was loaded, fixed now: a file replaced later must not change it
    setattr(model, _SHA_ATTR, resolved.sha256())
    model.gesturebench_quick_gelu = qg
    return model


def _calibrate_batch_norm(visual: torch.nn.Module, size: int) -> None:
    """A random tiny ResNet's BatchNorms hold running statistics 0 and 1 while its
    activations shrink about twofold per layer, so its features hardly depend on the frame
    (the demo's heads then all learn the same prior). One pass over a batch of smooth random
    images (frames are smooth, white noise is not), seeded by the caller, sets each
    BatchNorm's statistics to its own activations'. ViTs have none."""
    import torch

    norms = [m for m in visual.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    if not norms:
        return
    for norm in norms:
        norm.reset_running_stats()
        norm.momentum = None  # a cumulative average over the one batch
    visual.train()
    with torch.no_grad():
        coarse = torch.randn(16, 3, 4, 4)
        images = torch.nn.functional.interpolate(coarse, size=(size, size), mode="bilinear",
                                                 align_corners=False)
        visual(images + 0.1 * torch.randn_like(images))
    for norm in norms:
        norm.momentum = 0.1
    visual.eval()


def load_clip_state(model: torch.nn.Module, path: Path, *, arch: str = "CLIP") -> None:
    """Load a state dict file into ``model`` strictly; one-line errors naming the file."""
    import torch
    from open_clip.factory import load_state_dict
    from open_clip.model import convert_to_custom_text_state_dict, resize_pos_embed

    try:
        sd: Any = load_state_dict(str(path), device="cpu", weights_only=True)
    except Exception as first:
        try:  # the original OpenAI release files are TorchScript archives
            sd = torch.jit.load(str(path), map_location="cpu").state_dict()
        except Exception:
            raise GestureBenchError(f"{path}: cannot read weights ({error_line(first)})") from None
    if not isinstance(sd, dict) and callable(getattr(sd, "state_dict", None)):
        sd = sd.state_dict()  # torch.load may hand back a TorchScript module
    if isinstance(sd, dict) and actionclip.is_training_checkpoint(sd):
        actionclip.load_checkpoint(model, sd, path, f"CLIP {arch}")  # ActionCLIP layout
        return
    for key in _WRAPPER_KEYS:
        if isinstance(sd, dict) and isinstance(sd.get(key), dict):
            sd = sd[key]
    if not isinstance(sd, dict):
        raise GestureBenchError(f"{path}: not a state dict (found {type(sd).__name__})")
    sd = {(k[7:] if k.startswith("module.") else k): v for k, v in sd.items()}
    for key in _JIT_EXTRA_KEYS:
        sd.pop(key, None)
    if "positional_embedding" in sd and not hasattr(model, "positional_embedding"):
        sd = convert_to_custom_text_state_dict(sd)
    resize_pos_embed(sd, model)
    load_state_strictly(model, sd, path=path, what=f"CLIP {arch}")


def clip_weights(model: torch.nn.Module) -> ResolvedWeights:
    """The weights :func:`build_clip` loaded into ``model``."""
    found = getattr(model, _WEIGHTS_ATTR, None)
    if found is None:
        raise GestureBenchError("this CLIP model was not built by gesturebench_clip.build_clip")
    return found


def clip_weights_sha256(model: torch.nn.Module) -> str:
    """sha256 of the weights :func:`build_clip` loaded (taken when it loaded them)."""
    found = getattr(model, _SHA_ATTR, None)
    return found if found is not None else clip_weights(model).sha256()


def is_vit(model: torch.nn.Module) -> bool:
    return hasattr(model.visual, "transformer")


def image_features(model: torch.nn.Module, x: torch.Tensor, feature: Feature = "pre_proj"
                   ) -> torch.Tensor:
    """Image features of a normalised ``(N, 3, H, W)`` batch.

    ViT: ``pre_proj`` is the CLS token after ``ln_post`` and before ``proj``; ``proj`` is the
    joint-space embedding (``pre_proj @ visual.proj``). Neither is L2-normalised. RN50: the
    attention-pool output for both.
    """
    if feature not in FEATURES:
        raise GestureBenchError(f"unknown feature {feature!r}; use {' or '.join(FEATURES)}")
    visual = model.visual
    if not is_vit(model):
        return visual(x)
    tokens = visual.transformer(visual._embeds(x))
    pooled, _ = visual._pool(tokens)
    if feature == "proj" and visual.proj is not None:
        pooled = pooled @ visual.proj
    return pooled


def feature_dim(model: torch.nn.Module, arch: Arch, feature: Feature = "pre_proj") -> int:
    """Width of :func:`image_features` for this model and feature."""
    visual = model.visual
    if arch == "RN50" or not is_vit(model):
        return int(visual.output_dim)
    if feature == "pre_proj":
        return int(visual.transformer.width)
    return int(visual.output_dim) if visual.proj is not None else int(visual.transformer.width)


def clip_preprocess_spec(model: torch.nn.Module
                         ) -> tuple[int, tuple[float, float, float], tuple[float, float, float]]:
    """``(input_size, mean, std)``: shorter side to ``input_size``, centre crop, normalise."""
    import open_clip

    cfg = open_clip.get_model_preprocess_cfg(model)
    size = cfg.get("size", model.visual.image_size)
    if isinstance(size, (tuple, list)):
        size = size[0]
    mean = tuple(float(v) for v in cfg["mean"])
    std = tuple(float(v) for v in cfg["std"])
    return int(size), mean, std  # type: ignore[return-value]
