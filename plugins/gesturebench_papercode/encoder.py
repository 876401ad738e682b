"""The ``i3d-inception`` and ``r3d-50`` encoders: the baselines the paper's code really ran.

gesturebench's ``i3d-r50`` and ``resnet3d`` are pytorchvideo's Kinetics R50s with a short
cross-entropy recipe: the modern choice. These two are what the paper's rows measured:

- ``i3d-inception``: Inception-v1 I3D (:mod:`.i3d`) from ``rgb-imagenet``, fine-tuned with
  the code's BCE recipe; features are the 1024-D pooled ``Mixed_5c`` output of each frame fed
  alone (``temporal: single``), pixels scaled to [-1, 1] as the code did.
- ``r3d-50``: the code's 3D-ResNet-50 (:mod:`.resnet3d`), trained from scratch with 16
  classes (15 gestures and background) by cross-entropy; features are the 2048-D embedding of
  each frame repeated 16 times (``temporal: repeat``), with CLIP normalisation as the code did.

Both are tuned per fold by the protocol's tuning plan (the fold's training users; the code's
leak only with ``tuning_users: paper``) with the recipe of :mod:`.tuning`, and follow the clip
encoder input contract of ``gesturebench_pytorchvideo``'s encoders: ``temporal: window`` feeds
``(N, 3, T, H, W)`` clips centred on each frame, ``single`` and ``repeat`` feed ``(N, 3, H, W)``
frames. ``preset: tiny`` is the same architecture at 1/8 width (one block per ResNet stage) on
64 px, 4-frame clips, for tests and the demo.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import torch
from pydantic import ValidationError
from torch import nn

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, EncoderSpec, TuningData
from gesturebench.weights import read_state_dict, weights_file_sha256
from gesturebench_papercode import weights as W
from gesturebench_papercode.i3d import InceptionI3d
from gesturebench_papercode.options import (
    InceptionI3dOptions,
    PaperCodeOptions,
    Resnet3dOptions,
)
from gesturebench_papercode.resnet3d import ResNet3d
from gesturebench_papercode.tuning import StepRecipe, class_count, step_tune
from gesturebench_pytorchvideo.encoder import state_sha256
from gesturebench_pytorchvideo.tuning import TuneInput

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
MINUS_ONE_TO_ONE = ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5))  #: (x - 0.5) / 0.5 = 2x - 1
TINY_WIDTH, TINY_SIZE, TINY_FRAMES, TINY_STRIDE = 1 / 8, 64, 4, 2
FULL_SIZE, FULL_FRAMES, FULL_STRIDE = 224, 16, 4


def validated(model: type[PaperCodeOptions], name: str, options: Mapping[str, Any]
              ) -> PaperCodeOptions:
    """``options`` checked against ``model``; the first problem as a one-line error."""
    try:
        return model.model_validate(dict(options))
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(options)"
        known = ", ".join(model.model_fields)
        hint = f"; known: {known}" if err["type"] == "extra_forbidden" else ""
        msg = err["msg"].removeprefix("Value error, ")
        raise GestureBenchError(f"{name}: option {where}: {msg}{hint}") from None


class PaperCodeEncoder(Encoder):
    """Shared by both baselines; subclasses say which network, weights and recipe."""

    NAME: ClassVar[str]
    OPTIONS: ClassVar[type[PaperCodeOptions]]
    MEAN_STD: ClassVar[tuple[tuple[float, float, float], tuple[float, float, float]]]
    AUGMENT: ClassVar[str]
    CROP_SCALE: ClassVar[float]  #: read this much larger than input_size before cropping

    def __init__(self, **options: Any) -> None:
        opts = validated(self.OPTIONS, self.NAME, options)
        self.opts = opts
        tiny = opts.preset == "tiny"
        self.seed = int(opts.seed)
        self.frames_per_clip = int(opts.frames_per_clip or (TINY_FRAMES if tiny else FULL_FRAMES))
        self.clip_stride = int(opts.clip_stride or (TINY_STRIDE if tiny else FULL_STRIDE))
        self.resolved = W.resolve(self.NAME, opts.weights, self.OPTIONS.WEIGHT_TAGS,
                                  cache_dir=opts.cache_dir, seed=self.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = self.build(tiny)
        if self.resolved.path is not None:
            self._load(self.resolved.path)
        #: what was loaded, fixed now: a file replaced later must not change the identity
        self._base_sha = self.resolved.sha256()
        self.net.eval()
        self._tuned_sha: str | None = None
        self.batch_size = int(opts.batch_size or (4 if opts.temporal == "window" else 32))
        window = opts.temporal == "window"
        mean, std = self.MEAN_STD
        self.spec = EncoderSpec(
            name=self.NAME, feature_dim=int(self.net.feature_dim),
            input_size=TINY_SIZE if tiny else FULL_SIZE, mean=mean, std=std,
            weights=str(opts.weights),
            frames_per_clip=self.frames_per_clip if window else 1,
            clip_stride=self.clip_stride if window else 1,
            tuning=opts.tuning, channels_last=bool(opts.channels_last),
            frame_crop=self.frame_crop())

    # ---- what subclasses provide ---------------------------------------------------------

    def frame_crop(self) -> str:
        """How the core crops frames for :meth:`encode` (``EncoderSpec.frame_crop``)."""
        return "resize"

    def build(self, tiny: bool) -> nn.Module:
        raise NotImplementedError

    def resize_classifier(self, num_classes: int) -> None:
        raise NotImplementedError

    def classifier_size(self, state: Mapping[str, Any]) -> int | None:
        """The class count of the classifier in a state dict (``None``: none there)."""
        raise NotImplementedError

    def frame_logits(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, C, T')`` logits per output time step (``T' = 1`` for clip classifiers)."""
        raise NotImplementedError

    def clip_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.frame_logits(x).mean(dim=2)

    # ---- weights -------------------------------------------------------------------------

    def _load(self, path: Path) -> None:
        state = read_state_dict(path, W.WRAPPERS)
        n = self.classifier_size(state)
        if n is not None and n != self.net.num_classes:
            self.resize_classifier(n)  # a fine-tuned file (15 gestures, ...) has its own head
        W.load_strict(self.net, state, path, self.NAME)

    # ---- encoding ------------------------------------------------------------------------

    @property
    def module(self) -> nn.Module:
        return self.net

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        """``(N, 3, T, H, W)`` clips (``window``) or ``(N, 3, H, W)`` frames (``single``,
        ``repeat``) -> ``(N, feature_dim)``."""
        temporal = self.opts.temporal
        if temporal != "window":
            batch = batch.unsqueeze(2)
            if temporal == "repeat":
                batch = batch.expand(-1, -1, self.frames_per_clip, -1, -1)
        if self.spec.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last_3d)
        return self.net.features(batch)

    def config(self) -> dict[str, Any]:
        opts = self.opts
        cfg: dict[str, Any] = {
            "arch": type(self.net).__name__,
            "weights": self.resolved.value if self.resolved.kind != "path" else "file",
            "preset": opts.preset, "temporal": opts.temporal,
            "frames_per_clip": self.frames_per_clip if opts.temporal != "single" else 1,
            "tuning": opts.tuning,
        }
        if opts.temporal == "window":
            cfg["clip_stride"] = self.clip_stride
        if self.resolved.kind == "random":
            cfg["seed"] = self.seed
        if opts.tuning == "supervised":
            recipe = self.recipe()
            cfg["tune"] = {**recipe.resume_key(), "steps": recipe.steps,
                           "frames_per_clip": self.frames_per_clip, "seed": self.seed,
                           "tuning_users": opts.tuning_users}
        return cfg

    def weights_sha256(self) -> str:
        """sha256 of the weights :meth:`encode` uses: the tuned ones once tuned or loaded."""
        return self._tuned_sha or self._base_sha

    # ---- tuning --------------------------------------------------------------------------

    def recipe(self) -> StepRecipe:
        o = self.opts
        return StepRecipe(steps=o.steps, clip_batch=o.clip_batch, accumulation=o.accumulation,
                          accumulate=o.accumulate, lr=o.lr, momentum=o.momentum,
                          weight_decay=o.weight_decay,
                          lr_milestones=tuple(int(m) for m in o.lr_milestones), loss=o.loss,
                          background_class=o.background_class, augment=self.AUGMENT,
                          crop=self.frame_crop(), checkpoint_every=o.checkpoint_every,
                          precision=o.tune_precision)

    def tune(self, data: TuningData, workdir: Path, *, device: str = "cpu",
             progress: Any = None) -> dict[str, Any]:
        if self.opts.tuning != "supervised":
            raise GestureBenchError(f"{self.NAME}: tuning is {self.opts.tuning!r}; set "
                                    "tuning=supervised to fine-tune")
        recipe = self.recipe()
        seed = self.seed + int(data.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.resize_classifier(class_count(data, recipe))
        spec = TuneInput(frames_per_clip=self.frames_per_clip, input_size=self.spec.input_size,
                         mean=self.spec.mean, std=self.spec.std,
                         channels_last=self.spec.channels_last, crop_scale=self.CROP_SCALE)
        logits = self.frame_logits if recipe.loss == "bce" else self.clip_logits
        stats = step_tune(self.net, logits, data, Path(workdir), recipe=recipe, spec=spec,
                          device=device, seed=seed, progress=progress)
        self._tuned_sha = state_sha256(self.net)
        stats["tuning_users"] = self.opts.tuning_users
        stats["weights_sha256"] = self._tuned_sha
        return stats

    def save_tuned(self, path: Path) -> None:
        """The tuned network (classifier included) as ``{"model_state": ...}``: loadable as
        ``weights: <path>`` too. Atomic."""
        state = {"model_state": {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
                 "gesturebench": {"encoder": self.NAME, "config": self.config()}}
        buf = io.BytesIO()
        torch.save(state, buf)
        atomic_write_bytes(Path(path), buf.getvalue())

    def load_tuned(self, path: Path) -> None:
        self._load(Path(path))
        self.net.eval()
        self._tuned_sha = weights_file_sha256(path)


class InceptionI3dEncoder(PaperCodeEncoder):
    NAME = "i3d-inception"
    OPTIONS = InceptionI3dOptions
    MEAN_STD = MINUS_ONE_TO_ONE
    AUGMENT = "crop-flip"
    #: ``crop: resize`` only: the centre square, shorter side resized to 226, then a random 224
    #: crop. The code never resizes a 640x480 frame: it crops 224 at native resolution and
    #: scales up only a frame whose shorter side is under 226 (``crop: native``, the default).
    CROP_SCALE = 226 / 224

    def frame_crop(self) -> str:
        return str(self.opts.crop)

    def build(self, tiny: bool) -> nn.Module:
        return InceptionI3d(width=TINY_WIDTH if tiny else 1.0)

    def resize_classifier(self, num_classes: int) -> None:
        if num_classes != self.net.num_classes:
            self.net.replace_logits(num_classes)

    def classifier_size(self, state: Mapping[str, Any]) -> int | None:
        w = state.get("logits.conv3d.weight")
        return None if w is None else int(w.shape[0])

    def frame_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.net.frame_logits(x)


class Resnet3dEncoder(PaperCodeEncoder):
    NAME = "r3d-50"
    OPTIONS = Resnet3dOptions
    MEAN_STD = (CLIP_MEAN, CLIP_STD)
    AUGMENT = "bridge-prompt"
    CROP_SCALE = 8 / 7  #: room for the multi-scale crop, as the Bridge-Prompt tuning reads

    def build(self, tiny: bool) -> nn.Module:
        if tiny:
            return ResNet3d(width=TINY_WIDTH, layers=(1, 1, 1, 1))
        return ResNet3d()

    def resize_classifier(self, num_classes: int) -> None:
        if num_classes != self.net.num_classes:
            self.net.replace_fc(num_classes)

    def classifier_size(self, state: Mapping[str, Any]) -> int | None:
        w = state.get("fc.weight")
        return None if w is None else int(w.shape[0])

    def frame_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)[:, :, None]


def i3d_inception(**options: Any) -> InceptionI3dEncoder:
    """Factory for ``i3d-inception``."""
    return InceptionI3dEncoder(**options)


def r3d_50(**options: Any) -> Resnet3dEncoder:
    """Factory for ``r3d-50``."""
    return Resnet3dEncoder(**options)
