"""The ``bridge-prompt-vit-b16`` and ``bridge-prompt-rn50`` encoders.

A CLIP model that :meth:`BridgePromptEncoder.tune` prompt-tunes on a fold's tuning clips (both
towers and a fusion module train); afterwards both towers are kept (the fusion module is
dropped): the image tower encodes frames one at a time exactly like the CLIP encoders
(``feature: pre_proj|proj``), and the text tower embeds label texts
(:meth:`BridgePromptEncoder.embed_texts`) with the prompt templates tuning used. Before tuning
(or without it) it encodes with the base CLIP weights. The image tower is the clip plugin's
(:class:`gesturebench_clip.encoder.ClipEncoder`: the model, its frozen parameters, the feature
rule, ``module`` and ``encode``), so the two encode frames by the same code.

``config()`` lists every option (see :mod:`.options`); it describes the encoder, not its
tuning run, so it is the same before and after :meth:`tune`. What changes is
:meth:`weights_sha256`: after tuning (or :meth:`load_tuned`) it is the sha256 of the tuned
towers' tensors.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Gesture, LabelText, TuningData
from gesturebench_clip.encoder import ClipEncoder
from gesturebench_clip.models import (
    Arch,
    clip_preprocess_spec,
    clip_weights,
    clip_weights_sha256,
    is_vit,
)

from .options import BridgePromptOptions

TUNED_FORMAT = "gesturebench-bridge-prompt-towers/2"
#: the image tower alone, as written before the text tower was kept (it still loads)
IMAGE_TOWER_FORMAT = "gesturebench-bridge-prompt-image-tower/1"


def tuned_states(model: torch.nn.Module) -> tuple[dict[str, torch.Tensor],
                                                  dict[str, torch.Tensor]]:
    """The image tower's state and the rest of CLIP's (text tower, logit scale)."""
    visual = {k: v.detach().cpu() for k, v in model.visual.state_dict().items()}
    text = {k: v.detach().cpu() for k, v in model.state_dict().items()
            if not k.startswith("visual.")}
    return visual, text


def towers_sha256(model: torch.nn.Module) -> str:
    visual, text = tuned_states(model)
    return state_sha256({**{f"visual.{k}": v for k, v in visual.items()}, **text})


def state_sha256(state: dict[str, torch.Tensor]) -> str:
    """sha256 over a state dict's names, dtypes, shapes and bytes (order-independent)."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


class BridgePromptEncoder(ClipEncoder):
    """CLIP prompt-tuned with Bridge-Prompt, used as a frame encoder: the CLIP encoder's
    image tower, with tuning, the tuned text tower and their weights on top."""

    def __init__(self, arch: Arch, name: str, **options: Any) -> None:
        opts = BridgePromptOptions.from_kwargs(**options)
        super().__init__(arch, name, weights=str(opts.weights), feature=opts.feature,
                         preset=opts.preset, cache_dir=opts.cache_dir,
                         quick_gelu=opts.quick_gelu, seed=int(opts.seed))
        self.spec = dataclasses.replace(self.spec, tuning="bridge-prompt")
        self.options = opts.resolve(embed_dim=int(self.model.embed_dim),
                                    text_width=int(self.model.transformer.width),
                                    input_size=self.spec.input_size)
        self._tuned_sha: str | None = None
        self._text_tuned = True  #: False after loading a tuned file without its text tower
        self.last_stats: dict[str, Any] | None = None

    def _freeze(self) -> None:
        for p in self.model.parameters():
            p.requires_grad_(False)

    # ---- what keys the features (the image tower encodes: ClipEncoder.encode) ---------------

    def config(self) -> dict[str, Any]:
        resolved = clip_weights(self.model)
        cfg = self.options.to_json()
        cfg.update({
            "arch": self.arch,
            "weights": resolved.value if resolved.kind != "path" else "file",
            "base_weights_sha256": clip_weights_sha256(self.model),
            "feature": self.feature,
            "quick_gelu": bool(getattr(self.model, "gesturebench_quick_gelu", True)),
        })
        cfg.pop("cache_dir", None)  # where files are looked up changes nothing
        cfg.pop("workers", None)  # speed only
        return cfg

    def weights_sha256(self) -> str:
        """Tuned towers' tensors once tuned or loaded; else the base weights'."""
        return self._tuned_sha or clip_weights_sha256(self.model)

    def embed_texts(self, gestures: Sequence[Gesture], *,
                    label_text: LabelText = "description") -> np.ndarray:
        """Label texts through the (tuned) text tower, in the joint space: each written into
        the templates of a clip's first action as tuning drew them (``prompts.py``), named as
        tuning named them (``index_phrase``), the ensemble averaged and normalised."""
        import open_clip

        from gesturebench_clip.text import TEMPLATES, check_joint_space, embed_prompts, gesture_text

        check_joint_space(self.spec.name, self.feature, is_vit(self.model))
        if not self._text_tuned:
            raise GestureBenchError(f"{self.spec.name}: these tuned weights were saved without "
                                    "their text tower; tune again to embed label texts")
        texts = [gesture_text(g, label_text, self.options.index_phrase) for g in gestures]
        return embed_prompts(self.model, open_clip.get_tokenizer(self.arch), texts, TEMPLATES)

    # ---- tuning ----------------------------------------------------------------------------

    def tune(self, data: TuningData, workdir: Path, *, device: str = "cpu",
             progress: Any = None, stop_after_epoch: int | None = None) -> dict[str, Any]:
        """Prompt-tune on ``data``, resuming from ``workdir``'s checkpoint if there is one.

        ``stop_after_epoch`` returns after that many epochs in total (for time-limited jobs
        and tests); calling again resumes. Returns the statistics of
        :meth:`BridgePromptTrainer.stats` plus ``tuning_users``.
        """
        import open_clip

        from .train import BridgePromptTrainer

        size, mean, std = clip_preprocess_spec(self.model)
        try:
            trainer = BridgePromptTrainer(
                self.model, open_clip.get_tokenizer(self.arch), data, self.options,
                input_size=size, mean=mean, std=std, device=device)
            stats = trainer.fit(Path(workdir), progress=progress,
                                stop_after_epoch=stop_after_epoch)
        finally:
            self.model.float()  # fp16-weights tuning leaves fp16 values: exact in fp32
            self._freeze()
            self.model.eval()
        del trainer  # fusion module, optimiser state: tuning-only
        self._tuned_sha = towers_sha256(self.model)
        self._text_tuned = True
        stats["tuning_users"] = self.options.tuning_users
        stats["weights_sha256"] = self._tuned_sha
        self.last_stats = stats
        return stats

    def save_tuned(self, path: Path) -> None:
        """Write both towers (the fusion module is dropped), atomically."""
        visual, text = tuned_states(self.model)
        payload = {"format": TUNED_FORMAT, "arch": self.arch, "preset": self.options.preset,
                   "visual": visual, "text": text, "sha256": towers_sha256(self.model)}
        buf = io.BytesIO()
        torch.save(payload, buf)
        atomic_write_bytes(Path(path), buf.getbuffer())  # type: ignore[arg-type]

    def load_tuned(self, path: Path) -> None:
        path = Path(path)
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise GestureBenchError(f"{path}: cannot read tuned weights ({exc})") from None
        if not isinstance(payload, dict) or payload.get("format") not in (TUNED_FORMAT,
                                                                          IMAGE_TOWER_FORMAT):
            raise GestureBenchError(f"{path}: not a Bridge-Prompt tuned-towers file")
        if payload["arch"] != self.arch or payload["preset"] != self.options.preset:
            raise GestureBenchError(
                f"{path}: tuned weights are for {payload['arch']} preset={payload['preset']}, "
                f"this encoder is {self.arch} preset={self.options.preset}")
        has_text = payload["format"] == TUNED_FORMAT
        state = {f"visual.{k}": v for k, v in payload["visual"].items()}
        if has_text:
            state.update(payload["text"])
            result = self.model.load_state_dict(state, strict=False)
        else:
            result = self.model.visual.load_state_dict(payload["visual"], strict=False)
        if result.missing_keys or result.unexpected_keys:
            raise GestureBenchError(f"{path}: tuned weights do not fit {self.arch} "
                                    f"({len(result.missing_keys)} missing, "
                                    f"{len(result.unexpected_keys)} unexpected keys)")
        self._freeze()
        self.model.eval()
        self._text_tuned = has_text
        self._tuned_sha = towers_sha256(self.model) if has_text else \
            state_sha256(self.model.visual.state_dict())


def bridge_prompt_vit_b16(**options: Any) -> BridgePromptEncoder:
    """Factory for ``bridge-prompt-vit-b16``."""
    return BridgePromptEncoder("ViT-B-16", "bridge-prompt-vit-b16", **options)


def bridge_prompt_rn50(**options: Any) -> BridgePromptEncoder:
    """Factory for ``bridge-prompt-rn50``."""
    return BridgePromptEncoder("RN50", "bridge-prompt-rn50", **options)
