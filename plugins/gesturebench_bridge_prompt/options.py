"""Every Bridge-Prompt hyper-parameter, validated, with the paper's code as the default.

The defaults are those of the JIGSAWS config of the paper's code (see the notes, section A);
``preset="tiny"`` only shrinks the fusion module (2 layers, FFN 4x width) so tests run on a CPU.
Options that are ``None`` are resolved when the model is known (:meth:`resolve`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from gesturebench.errors import GestureBenchError

from .prompts import MAX_ACT_LIMIT

_CHOICES = {
    "feature": ("pre_proj", "proj"),
    "overflow": ("drop", "split"),
    "sil_text": ("paper", "bridge-prompt"),
    "index_phrase": ("gesture", "bare"),
    "positives": ("label", "text"),
    "jitter_per": ("clip", "frame"),
    "jitter_factors": ("frame", "clip"),
    "crop_area": ("square", "frame"),
    "amp": ("auto", "bf16", "off"),
    "tuning_users": ("fold", "paper"),
    "numerics": ("mixed", "fp16-weights"),
    "preset": (None, "tiny"),
}


@dataclass(frozen=True)
class BridgePromptOptions:
    # base model and output feature
    weights: str = "openai"  #: base CLIP weights: random | a tag | a file path
    preset: str | None = None  #: None (full size) or "tiny" (tests / demo)
    feature: str = "pre_proj"  #: what encode() returns, as for the CLIP encoders
    cache_dir: str | None = None  #: where tagged weights are looked up
    quick_gelu: bool | None = None  #: None infers (OpenAI weights use QuickGELU)
    # schedule and optimiser
    epochs: int = 50
    batch_size: int = 12
    lr: float = 5e-6  #: both towers
    fusion_lr: float = 5e-5
    warmup_epochs: float = 5.0
    weight_decay: float = 0.2
    betas: tuple[float, float] = (0.9, 0.98)
    eps: float = 1e-8
    lr_update_every: int = 10  #: iterations between learning-rate updates (reference: 10)
    drop_last: bool = True
    # clips and prompts
    frames: int = 16
    max_act: int = 6
    overflow: str = "drop"
    sil_text: str = "paper"
    gap_text: str | None = None  #: unlabeled runs mid-clip; None: see prompts.py
    index_phrase: str = "gesture"
    positives: str = "label"  #: loss positives by label id (the code) or by slot text
    target_sharpness: float = 10.0
    # fusion module
    fusion_layers: int | None = None  #: 6 (tiny: 2)
    fusion_heads: int | None = None  #: text width // 64 (at least 1, dividing the width)
    fusion_ffn: int | None = None  #: 2048 (tiny: 4 x width)
    fusion_dropout: float = 0.1
    # augmentation
    read_size: int | None = None  #: decode size before the multi-scale crop (input x 8/7)
    crop_area: str = "square"  #: "square": the read_size centre square; "frame": whole frame
    scales: tuple[float, ...] = (1.0, 0.875, 0.75, 0.66)
    hflip: bool = True  #: swaps the hands the text names -- see augment.py
    jitter_p: float = 0.8
    jitter_per: str = "clip"  #: jitter switched on once per clip (the code) or per frame
    jitter_factors: str = "frame"  #: new factors every frame (the code) or one set per clip
    grayscale_p: float = 0.2
    # execution
    amp: str = "auto"  #: bf16 autocast where the hardware has it
    #: "mixed": fp32 weights (under ``amp``); "fp16-weights": the paper code's fp16 towers with
    #: an fp32 optimiser step rounded back to fp16 (fp16 autocast, ``amp`` ignored); numerics.py
    numerics: str = "mixed"
    text_bucket: int = 16  #: token-length rounding for trimmed text batches
    workers: int = 2  #: threads decoding and augmenting the next batch
    tuning_users: str = "fold"  #: "paper" = all tasks' users but the test user (leaky)
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name, allowed in _CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                shown = "|".join("none" if a is None else str(a) for a in allowed)
                raise GestureBenchError(f"bridge-prompt option {name}={value!r}: expected {shown}")
        positive = ("epochs", "batch_size", "frames", "lr_update_every", "text_bucket")
        for name in positive:
            if int(getattr(self, name)) < 1:
                raise GestureBenchError(f"bridge-prompt option {name} must be >= 1")
        if not 1 <= self.max_act <= MAX_ACT_LIMIT:
            raise GestureBenchError(f"bridge-prompt option max_act must be 1..{MAX_ACT_LIMIT}")
        if self.warmup_epochs < 0 or self.workers < 0:
            raise GestureBenchError("bridge-prompt options warmup_epochs and workers must be >= 0")
        for name in ("jitter_p", "grayscale_p", "fusion_dropout"):
            if not 0 <= getattr(self, name) <= 1:
                raise GestureBenchError(f"bridge-prompt option {name} must be in [0, 1]")
        if not self.scales or any(not 0 < s <= 1 for s in self.scales):
            raise GestureBenchError("bridge-prompt option scales must be fractions in (0, 1]")
        if self.extra:
            raise GestureBenchError("unknown bridge-prompt option(s): "
                                    + ", ".join(sorted(self.extra)))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> BridgePromptOptions:
        known = {f.name for f in fields(cls)} - {"extra"}
        extra = {k: v for k, v in kwargs.items() if k not in known}
        values = {k: v for k, v in kwargs.items() if k in known}
        for name in ("betas", "scales"):
            if name in values:
                values[name] = tuple(float(v) for v in values[name])
        return cls(**values, extra=extra)

    def resolve(self, *, embed_dim: int, text_width: int, input_size: int
                ) -> BridgePromptOptions:
        """Fill the ``None`` options from the model's sizes."""
        tiny = self.preset == "tiny"
        heads = self.fusion_heads or max(1, text_width // 64)
        while embed_dim % heads:
            heads -= 1
        return replace(
            self,
            fusion_layers=self.fusion_layers or (2 if tiny else 6),
            fusion_heads=heads,
            fusion_ffn=self.fusion_ffn or (4 * embed_dim if tiny else 2048),
            read_size=self.read_size or (input_size * 8 + 6) // 7,
        )

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("extra")
        out["betas"] = list(self.betas)
        out["scales"] = list(self.scales)
        return out
