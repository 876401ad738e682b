"""Label texts → CLIP joint-space embeddings, for heads that match frames to texts.

Each label text is written into every prompt template; the template embeddings are
L2-normalised, averaged and normalised again (CLIP's prompt ensembling). The templates are
Bridge-Prompt's wording of a clip whose first action is the gesture ("Firstly, the person is
pulling suture with both hands."), the prompts the tuned encoders were trained with, so that
untuned CLIP and Bridge-Prompt rows read the same texts and differ only by tuning (a test
keeps this list equal to the Bridge-Prompt plugin's).

The embeddings live in the joint space of the image tower's projected features: the ViT's
``feature: proj`` (512-D), the RN50's attention-pool output.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Gesture, LabelText

if TYPE_CHECKING:  # pragma: no cover
    import torch

#: Bridge-Prompt's one-action prompt templates: the semantic ones, then the integrated ones.
#: Bridge-Prompt's tuning draws from these; text matching averages over them.
SEMANTIC_TEMPLATES = (
    "the person is {}.",
    "the person is performing the action of {}.",
    "the character is {}.",
    "he or she is {}.",
    "the action {} is being played.",
    "it is the action of {}.",
    "the human is {}.",
    "the person is working on {}.",
    "the scene is {}.",
    "the person is focusing on {}.",
    "the person is completing the action of {}.",
    "the step is {}",  # no full stop, as in the code
    "the action is {}.",
    "the action step is {}.",
)
INTEGRATED_TEMPLATES = (
    "the person is {}.",
    "the character is {}.",
    "he or she is {}.",
    "the human is {}.",
    "the scene is {}.",
    "{} is being done.",
    "the step is {}",  # no full stop, as in the code
    "the action is {}.",
    "the action step is {}.",
)
#: Each template once, after a first action's "Firstly, ".
TEMPLATES: tuple[str, ...] = tuple(
    "Firstly, " + t for t in dict.fromkeys(SEMANTIC_TEMPLATES + INTEGRATED_TEMPLATES))


def gesture_text(gesture: Gesture, label_text: LabelText, index_phrase: str = "gesture") -> str:
    """The words a prompt names a gesture by: its description, its index text ("Gesture 3")
    or (``index_phrase="bare"``) the number alone, as Bridge-Prompt's prompts do."""
    if label_text == "description":
        return gesture.description
    if label_text != "index":
        raise GestureBenchError(f"label_text must be description|index, got {label_text!r}")
    if index_phrase == "bare":
        digits = re.search(r"\d+", gesture.index_text) or re.search(r"\d+", gesture.id)
        return digits.group(0) if digits else gesture.index_text
    return gesture.index_text


def check_joint_space(name: str, feature: str, vit: bool) -> None:
    """Texts embed into the projected space: a ViT with ``feature: pre_proj`` is not in it."""
    if vit and feature != "proj":
        raise GestureBenchError(f"{name}: label texts live in the joint (projected) space, and "
                                f"this encoder gives feature: {feature}; set feature: proj")


def embed_prompts(model: Any, tokenizer: Callable[..., torch.Tensor], texts: Sequence[str],
                  templates: Sequence[str] = TEMPLATES, *, batch_size: int = 256) -> np.ndarray:
    """``(len(texts), D)`` float32 unit rows: each text's template ensemble (module doc)."""
    import torch

    prompts = [t.format(text) for text in texts for t in templates]
    device = model.token_embedding.weight.device
    was_training = model.training
    model.eval()
    rows = []
    with torch.inference_mode():
        for i in range(0, len(prompts), batch_size):
            tokens = tokenizer(prompts[i:i + batch_size]).to(device)
            emb = model.encode_text(tokens).float()
            rows.append(torch.nn.functional.normalize(emb, dim=-1))
    model.train(was_training)
    if not rows:
        return np.zeros((0, int(model.text_projection.shape[-1])), dtype=np.float32)
    emb = torch.cat(rows).reshape(len(texts), len(templates), -1).mean(dim=1)
    return torch.nn.functional.normalize(emb, dim=-1).cpu().numpy().astype(np.float32)
