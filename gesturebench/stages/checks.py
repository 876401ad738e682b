"""The kit's output checks, applied by ``run`` to every stage: a plugin that breaks a promise
fails its cells in one line that names the plugin, instead of a silently wrong number.

Checked: an encoder's output on a small random sample (a float tensor of the declared shape,
finite, the same batched as frame by frame) before it extracts; ``config()`` is JSON before
it keys a cache; a head's ``fit`` returns a dict of statistics; a dataset's labels are as
long as its video. The kit (:mod:`gesturebench.testing`) checks the same, more thoroughly.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np

from gesturebench.errors import GestureBenchError

if TYPE_CHECKING:
    import torch

#: encoder inputs the sample check encodes, batched and one by one
SAMPLE = 2


def broken(kind: str, name: str, text: str) -> GestureBenchError:
    """The error for a promise that ``name`` broke, marked with its plugin, so that a stage
    of another plugin (the head that fits a dataset's labels) is not blamed for it."""
    from gesturebench import faults
    from gesturebench.plugins import registry

    exc = GestureBenchError(f"{who(kind, name)}: {text}")
    reg = registry(kind)
    if name in reg.entries:
        faults.mark(exc, plugin=reg.entries[name].plugin)
    return exc


def who(kind: str, name: str) -> str:
    """``plugin 'mstcn': head 'mstcn++'``: whom a broken promise is blamed on."""
    from gesturebench.plugins import registry

    reg = registry(kind)
    what = f"{kind[:-1]} {name!r}"
    return f"plugin {reg.entries[name].plugin!r}: {what}" if name in reg.entries else what


def json_config(config: Any, kind: str, name: str) -> Any:
    """``config`` itself when it is JSON (numbers, strings, lists, dicts); a one-line error
    otherwise: a cache key of an object's ``repr`` would not be content."""
    if not isinstance(config, dict):
        raise broken(kind, name, f"config() must return a dict, got {type(config).__name__}")
    try:
        json.dumps(config, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise broken(kind, name, f"config() is not JSON ({exc}): return plain numbers, "
                     "strings, lists and dicts") from None
    return config


def fit_result(stats: Any, name: str) -> dict[str, Any]:
    """A head's ``fit`` result: a JSON dict of training statistics."""
    if not isinstance(stats, dict):
        raise broken("heads", name, f"fit() returned {type(stats).__name__}, not a dict of "
                     "training statistics (return {} if there are none)")
    try:
        json.dumps(stats, default=_json_number)
    except (TypeError, ValueError) as exc:
        raise broken("heads", name, f"fit() statistics are not JSON ({exc})") from None
    return stats


def _json_number(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON")


def labels_fit(labels: np.ndarray, video: Any, dataset: str) -> np.ndarray:
    """A dataset's per-frame labels: integers, exactly one per frame of the video."""
    labels = np.asarray(labels)
    if labels.ndim != 1 or len(labels) != video.n_frames:
        raise broken("datasets", dataset, f"labels({video.id}) has {labels.shape} values for "
                     f"{video.n_frames} frames: a dataset gives one label per frame "
                     "(UNLABELED where none)")
    if not np.issubdtype(labels.dtype, np.integer):
        raise broken("datasets", dataset, f"labels({video.id}) are {labels.dtype}, not "
                     "integers")
    return labels


def random_frames(spec: Any, n: int, *, seed: int = 0) -> torch.Tensor:
    """``n`` random frames (or clips) shaped as ``spec`` declares, normalised with its
    mean/std the way the core normalises decoded pixels in ``[0, 1]``."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    side = spec.input_size
    if spec.frames_per_clip == 1:
        shape: tuple[int, ...] = (n, 3, side, side)
        view: tuple[int, ...] = (1, 3, 1, 1)
    else:
        shape = (n, 3, spec.frames_per_clip, side, side)
        view = (1, 3, 1, 1, 1)
    pixels = torch.rand(shape, generator=generator)
    mean = torch.tensor(spec.mean, dtype=torch.float32).view(view)
    std = torch.tensor(spec.std, dtype=torch.float32).view(view)
    return (pixels - mean) / std


def encoder_sample(encoder: Any, name: str, *, rtol: float = 1e-3, atol: float = 1e-4) -> None:
    """Encode :data:`SAMPLE` random inputs of the declared shape (in fp32, in eval mode, on
    the module's device), batched and one by one: the output must be a finite float tensor
    of ``(n, feature_dim)``, the same either way. A few forward passes, before thousands."""
    import torch

    spec = encoder.spec
    try:
        module = encoder.module
    except NotImplementedError:
        raise broken("encoders", name, "the module property is not implemented: return the "
                     "torch.nn.Module that encode() runs") from None
    param = next(iter(module.parameters()), None)
    batch = random_frames(spec, SAMPLE, seed=0).to(param.device if param is not None else "cpu")
    was_training = bool(module.training)
    module.eval()
    try:
        with torch.inference_mode():
            whole = _output(encoder.encode(batch.clone()), name, spec.feature_dim, SAMPLE)
            singles = torch.cat([_output(encoder.encode(batch[i:i + 1].clone()), name,
                                         spec.feature_dim, 1) for i in range(SAMPLE)])
    finally:
        module.train(was_training)
    if not torch.allclose(whole, singles, rtol=rtol, atol=atol):
        worst = float((whole - singles).abs().max())
        raise broken("encoders", name, "encoding frames one by one differs from encoding "
                     f"them in one batch (max difference {worst:.3g}): features must not "
                     "depend on the batch (batch statistics, padding?)")


def _output(out: Any, name: str, dim: int, n: int) -> Any:
    import torch

    if not isinstance(out, torch.Tensor):
        raise broken("encoders", name, f"encode() returned {type(out).__name__}, not a "
                     "torch.Tensor")
    if not out.is_floating_point():
        raise broken("encoders", name, f"encode() returned {out.dtype} features: return "
                     "floating-point features")
    if tuple(out.shape) != (n, dim):
        raise broken("encoders", name, f"encode() returned shape {tuple(out.shape)} for {n} "
                     f"inputs, expected {(n, dim)} (spec.feature_dim)")
    if not bool(torch.isfinite(out).all()):
        raise broken("encoders", name, "encode() returned non-finite values on random frames "
                     "in fp32")
    return out.detach().float().cpu()
