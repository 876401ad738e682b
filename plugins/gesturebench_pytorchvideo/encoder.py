"""The ``i3d-r50`` and ``resnet3d`` encoders: Kinetics-400 3D ResNets as per-frame encoders.

``resnet3d`` is pytorchvideo's **Slow-R50** (8x8, Kinetics-400): a 3D ResNet-50 whose
2048-D pooled embedding matches the paper's 3D-ResNet-50 (Hara et al.) width, and which loads
through the same pytorchvideo code path as I3D. (torchvision's ``r3d_18`` would be faster
but 512-D and ResNet-18; it is not offered.)

How a feature for frame ``t`` is made (``temporal``):

- ``window`` (default): a clip of ``frames_per_clip`` frames ``clip_stride`` apart, centred on
  ``t`` (indices clamped at the video ends) — the models' native use.
- ``single``: frame ``t`` fed alone (``T = 1``), as the paper's I3D extraction did.
- ``repeat``: frame ``t`` repeated ``frames_per_clip`` times, as the paper's 3D-ResNet did.

The feature is the penultimate pooled embedding (2048-D for both R50s; 256-D for the tiny
preset, which also defaults to 4-frame clips 2 apart). ``tuning="supervised"`` fine-tunes the backbone as a clip classifier on the fold's
tuning data (see :mod:`gesturebench_pytorchvideo.tuning`).
"""

from __future__ import annotations

import hashlib
import inspect
import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Encoder, EncoderSpec, TuningData
from gesturebench.weights import weights_file_sha256
from gesturebench_pytorchvideo.models import (
    KINETICS_MEAN,
    KINETICS_STD,
    TINY_INPUT_SIZE,
    ZOO,
    VideoArch,
    build_video_model,
    embedding_dim,
    load_video_state,
    video_features,
)
from gesturebench_pytorchvideo.tuning import TuneConfig, TuneInput, supervised_tune

if TYPE_CHECKING:  # pragma: no cover
    import torch

TEMPORAL_MODES = ("window", "single", "repeat")
TUNING_MODES = ("none", "supervised")


class VideoResNetEncoder(Encoder):
    """A pytorchvideo 3D ResNet turned into a frame encoder."""

    def __init__(self, arch: VideoArch, name: str, *, weights: str = "kinetics400",
                 preset: str | None = None, cache_dir: str | None = None,
                 temporal: str = "window", frames_per_clip: int | None = None,
                 clip_stride: int | None = None, batch_size: int | None = None,
                 channels_last: bool = True, seed: int = 0, tuning: str = "none",
                 epochs: int = 5, lr: float = 0.1, momentum: float = 0.9,
                 weight_decay: float = 1e-7, tune_batch_size: int = 8,
                 lr_milestones: tuple[int, ...] | list[int] = (300, 1000),
                 tune_precision: str = "auto") -> None:
        if temporal not in TEMPORAL_MODES:
            raise GestureBenchError(f"{name}: unknown temporal mode {temporal!r}; use "
                                    f"{', '.join(TEMPORAL_MODES)}")
        if tuning not in TUNING_MODES:
            raise GestureBenchError(f"{name}: unknown tuning {tuning!r}; use "
                                    f"{', '.join(TUNING_MODES)}")
        zoo = ZOO[arch]
        self.arch, self.preset, self.seed = arch, preset, int(seed)
        self.temporal = temporal
        tiny = preset == "tiny"
        self.frames_per_clip = int(frames_per_clip or (4 if tiny else zoo.frames_per_clip))
        self.clip_stride = int(clip_stride or (2 if tiny else zoo.clip_stride))
        if self.frames_per_clip < 1 or self.clip_stride < 1:
            raise GestureBenchError(f"{name}: frames_per_clip and clip_stride must be >= 1")
        self.tuning = tuning
        self.tune_config = TuneConfig(epochs=int(epochs), lr=float(lr),
                                      momentum=float(momentum),
                                      weight_decay=float(weight_decay),
                                      batch_size=int(tune_batch_size),
                                      lr_milestones=tuple(int(m) for m in lr_milestones),
                                      precision=str(tune_precision))
        self.net, self.resolved = build_video_model(arch, str(weights), preset=preset,
                                                    cache_dir=cache_dir, seed=self.seed)
        self.classifier: Any = None
        self._tuned_sha: str | None = None
        self.batch_size = int(batch_size or (4 if temporal == "window" else 32))
        window = temporal == "window"
        self.spec = EncoderSpec(
            name=name, feature_dim=embedding_dim(self.net),
            input_size=TINY_INPUT_SIZE if preset == "tiny" else zoo.input_size,
            mean=KINETICS_MEAN, std=KINETICS_STD, weights=str(weights),
            frames_per_clip=self.frames_per_clip if window else 1,
            clip_stride=self.clip_stride if window else 1,
            tuning=tuning, channels_last=bool(channels_last),
        )

    # ---- encoding ------------------------------------------------------------------------

    @property
    def module(self) -> torch.nn.Module:
        return self.net

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        """``(N, 3, T, H, W)`` clips (``window``) or ``(N, 3, H, W)`` frames (``single``,
        ``repeat``) → ``(N, feature_dim)``."""
        import torch

        if self.temporal == "single":
            batch = batch.unsqueeze(2)
        elif self.temporal == "repeat":
            batch = batch.unsqueeze(2).expand(-1, -1, self.frames_per_clip, -1, -1)
        if self.spec.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last_3d)
        if self.temporal == "single" and torch.is_autocast_enabled(batch.device.type):
            # bf16 autocast gives non-finite features on the T=1 path (seen on CPU with the
            # full i3d_r50); one frame per clip is cheap, so this mode always runs in fp32.
            with torch.autocast(batch.device.type, enabled=False):
                return video_features(self.net, batch.float())
        return video_features(self.net, batch)

    def config(self) -> dict[str, Any]:
        cfg: dict[str, Any] = {
            "arch": self.arch,
            "weights": self.resolved.value if self.resolved.kind != "path" else "file",
            "preset": self.preset,
            "temporal": self.temporal,
            "frames_per_clip": self.frames_per_clip if self.temporal != "single" else 1,
            "tuning": self.tuning,
        }
        if self.temporal == "window":
            cfg["clip_stride"] = self.clip_stride
        if self.resolved.kind == "random":
            cfg["seed"] = self.seed
        if self.tuning == "supervised":
            cfg["tune"] = {**self.tune_config.resume_key(), "epochs": self.tune_config.epochs,
                           "frames_per_clip": self.frames_per_clip, "seed": self.seed}
        return cfg

    def weights_sha256(self) -> str:
        """sha256 of the weights :meth:`encode` uses: the tuned ones once tuned or loaded."""
        return self._tuned_sha or self.resolved.sha256()

    # ---- tuning --------------------------------------------------------------------------

    def tune(self, data: TuningData, workdir: Path, *, device: str = "cpu",
             progress: Any = None) -> dict[str, Any]:
        if self.tuning != "supervised":
            raise GestureBenchError(f"{self.spec.name}: tuning is {self.tuning!r}; set "
                                    f"tuning=supervised to fine-tune")
        spec = TuneInput(frames_per_clip=self.frames_per_clip, input_size=self.spec.input_size,
                         mean=self.spec.mean, std=self.spec.std,
                         channels_last=self.spec.channels_last)
        self.classifier, stats = supervised_tune(
            self.net, video_features, self.spec.feature_dim, data, Path(workdir),
            config=self.tune_config, spec=spec, device=device, seed=self.seed + data.seed,
            progress=progress)
        self._tuned_sha = state_sha256(self.net)
        return stats

    def save_tuned(self, path: Path) -> None:
        """Write the tuned backbone (``model_state``, loadable as ``weights=<path>``) and the
        clip classifier, atomically."""
        import torch

        state = {"model_state": self.net.state_dict(),
                 "classifier_state": (self.classifier.state_dict()
                                      if self.classifier is not None else None),
                 "gesturebench": {"encoder": self.spec.name, "config": self.config()}}
        buf = io.BytesIO()
        torch.save(state, buf)
        atomic_write_bytes(Path(path), buf.getvalue())

    def load_tuned(self, path: Path) -> None:
        load_video_state(self.net, Path(path), arch=self.arch)
        self.net.eval()
        self._tuned_sha = weights_file_sha256(path)


def state_sha256(module: torch.nn.Module) -> str:
    """sha256 of a module's state (names, dtypes, shapes and bytes), device-independent."""
    import torch

    h = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        t = tensor.detach().to("cpu").contiguous().view(-1)
        h.update(f"{name}:{t.dtype}:{tuple(tensor.shape)}".encode())
        h.update(t.view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def check_options(name: str, options: dict[str, Any]) -> None:
    """Unknown options are a one-line user error listing the known ones."""
    params = list(inspect.signature(VideoResNetEncoder.__init__).parameters)[3:]
    unknown = sorted(set(options) - set(params))
    if unknown:
        raise GestureBenchError(f"{name}: unknown option(s) {', '.join(unknown)}; "
                                f"known: {', '.join(params)}")


def i3d_r50(**options: Any) -> VideoResNetEncoder:
    """Factory for ``i3d-r50`` (pytorchvideo ``i3d_r50``, Kinetics-400 8x8)."""
    check_options("i3d-r50", options)
    return VideoResNetEncoder("i3d_r50", "i3d-r50", **options)


def resnet3d(**options: Any) -> VideoResNetEncoder:
    """Factory for ``resnet3d`` (pytorchvideo ``slow_r50``, Kinetics-400 8x8)."""
    check_options("resnet3d", options)
    return VideoResNetEncoder("slow_r50", "resnet3d", **options)
