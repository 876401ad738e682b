"""The options of the open-vocabulary heads and protocol, declared for validation (no torch)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from gesturebench.capabilities import LABEL_TEXTS
from gesturebench.options import PluginOptions, option_problems
from gesturebench_protocols.options import ZeroShotOptions

DECODES = ("argmax", "smooth", "viterbi")


class TextMatchOptions(PluginOptions):
    decode: Literal["argmax", "smooth", "viterbi"] = Field(
        "viterbi", description="per-frame argmax; smooth: argmax of a moving average of the "
                               "frame scores; viterbi: an HMM with a duration prior")
    window: int | None = Field(None, ge=1, description="smooth: frames averaged (None: a "
                               "quarter of the training users' mean segment length)")
    logit_scale: float = Field(100.0, gt=0, description="cosine similarity times this is a "
                               "class logit (CLIP's scale is 100)")
    states: int | None = Field(None, ge=1, le=50, description="viterbi: states per gesture, "
                               "the duration prior's shape (None: from the training users' "
                               "segment lengths, at most 20)")


class GzslOptions(PluginOptions):
    seen_head: dict[str, Any] = Field(
        default_factory=lambda: {"name": "mstcn++"},
        description="the supervised head trained on the seen gestures: a head name and its "
                    "options, as in a suite's head: mapping")
    calibration: float | None = Field(
        None, description="the calibrated-stacking constant: a frame goes to an unseen gesture "
                          "when its best unseen text score beats its best seen one by more "
                          "(None: chosen by calibrated stacking on a held-out training "
                          "user, the seen gestures split into pseudo-seen and "
                          "pseudo-unseen ones)")
    calibration_splits: int = Field(
        1, ge=1, le=20, description="held-out user and pseudo-unseen draws the constant is "
                                    "averaged over (each trains one more supervised head)")
    window: int | None = Field(None, ge=1, description="frames over which the text scores are "
                               "averaged before the decision (None: a quarter of the training "
                               "users' mean segment length)")
    logit_scale: float = Field(100.0, gt=0, description="cosine similarity times this is a "
                               "class logit")

    @field_validator("seen_head")
    @classmethod
    def _known_head(cls, value: dict[str, Any]) -> dict[str, Any]:
        from gesturebench.plugins import registry, unknown_message

        name = value.get("name")
        if not isinstance(name, str):
            raise ValueError("seen_head needs a head name, e.g. {name: mstcn++, epochs: 100}")
        heads = registry("heads")
        if name not in heads:
            raise ValueError(unknown_message("head", name, heads.names()))
        entry = heads.get(name)
        if LABEL_TEXTS in entry.capabilities:
            raise ValueError(f"seen_head {name!r} reads label texts itself; name a supervised "
                             "head (mstcn++)")
        options = {k: v for k, v in value.items() if k != "name"}
        problems = option_problems(entry.options_model(), options, f"head {name!r}")
        if problems:
            loc, message = problems[0]
            raise ValueError(f"seen_head: {message}")
        return value


class OpenVocabularyOptions(ZeroShotOptions):
    """As zero-shot's: the subset (``gestures`` or ``keep_labels``) is what the encoder is
    tuned on and what the head may see labelled."""

    shared_texts: Literal["refuse", "allow"] = Field(
        "refuse", description="two gestures of a task with one label text (one of them can "
                              "never be predicted by it): refused at plan time, or allowed "
                              "(the text heads warn)")
