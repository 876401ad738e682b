"""The one content-key policy: what every stage's cache key is computed from.

A key is the sha256 of the canonical JSON of its *inputs*, and the inputs are content, never
names: an encoder's resolved ``config()`` and the sha256 of the weights it really loaded (a tag
too, once resolved), the plugin's version plus a fingerprint of its installed code (``RECORD``
sha256s of a regular install, the source files of an editable one: so changed plugin code
re-runs its stages, and only those, even at the same version), ``Head.config()``,
each video's fingerprint and its labels, and each stage's own version. ``run`` and ``extract``
both key through here, so features written by one are found by the other. The inputs of every
key are kept beside it (cache entry metadata, the run manifest), so ``gesturebench cache
explain`` can say why a stage is or is not cached. Label-text embeddings (for heads that match
frames to texts) are keyed by the tuned encoder's key and the texts; a fit restricted to some
gestures' labels (open vocabulary) has the restriction in its key.

Without its weights (a dry run on a machine that has none) an encoder is keyed by its name and
resolved options instead; such keys say ``"by_name": true`` and the real run re-keys.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from gesturebench.cache import content_key
from gesturebench.stages.checks import json_config
from gesturebench.weights import weights_kind

#: Bump a stage's version when a code change changes what it produces.
#: tune 2 / fit 3 / score 2: keys from content (this module); extract 3: the same, and
#: resize_crop crops before it shrinks (2). tune 3 / extract 4: the paper code's details
#: (G14's JIGSAWS text, Bridge-Prompt positives by label id, "the step is {}" without a full
#: stop, jitter switched per clip, I3D's native-resolution crop). fit 4: text-matching heads
#: get only the frames they may see (no unseen gesture's position); score 3: per-class
#: recall, per-video scores. fit 5: MS-TCN layers sum their taps in another order
#: (stacked-tap GEMMs), and the fit records its numerics. Tune keys also come from the
#: tuning set alone (:func:`tune_inputs`).
STAGE_VERSIONS = {"tune": 3, "extract": 4, "fit": 5, "score": 3}
#: Bump when a change in the extract stage's code changes the features an encoder produces.
EXTRACTOR_VERSION = 3


def plugin_identity(kind: str, name: str) -> dict[str, Any]:
    """The registering plugin, its version and the fingerprint of its installed code."""
    from gesturebench.plugins import host

    reg = host().registry(kind)
    if name not in reg:
        return {"plugin": None}
    entry = reg.get(name)
    return {"plugin": entry.plugin, "version": host().versions().get(entry.plugin),
            "source": entry.source_fingerprint()}


def encoder_identity(encoder: Any, name: str | None = None) -> dict[str, Any]:
    """The key inputs of a built encoder: what determines its features."""
    name = name or encoder.spec.name
    spec = encoder.spec.to_json()
    if weights_kind(spec["weights"]) == "path":
        spec["weights"] = "file"  # a moved file keeps its features: its sha256 is below
    config = json_config(encoder.config(), "encoders", name)
    return {"name": name, "config": config, "weights_sha256": encoder.weights_sha256(),
            "spec": spec, "plugin": plugin_identity("encoders", name),
            "extractor": EXTRACTOR_VERSION}


def encoder_identity_by_name(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """Key inputs of an encoder that could not be built (no weights here): name-based."""
    from gesturebench.options import resolved_options
    from gesturebench.plugins import host

    model = host().registry("encoders").get(name).options_model()
    return {"name": name, "options": resolved_options(model, options), "by_name": True,
            "plugin": plugin_identity("encoders", name), "extractor": EXTRACTOR_VERSION}


def encoder_key(encoder: Any, name: str | None = None) -> str:
    """Content key of everything about an encoder that determines its features."""
    return content_key(encoder_identity(encoder, name))


def tuned_encoder_key(base: str, tune: str) -> str:
    """An encoder's key after a tune stage: its untuned key plus the tune stage's key."""
    return content_key({"encoder": base, "tuned": tune})


def features_inputs(encoder: str, video: str, stride: int, n_frames: int | None,
                    precision: str | None, files: str | None = None) -> dict[str, Any]:
    inputs = {"encoder": encoder, "video": video, "stride": int(stride), "n_frames": n_frames,
              "precision": precision, "extractor": EXTRACTOR_VERSION}
    if files is not None:  # only then: the keys of encoders that read no file stay as they were
        inputs["files"] = files
    return inputs


def features_key(encoder: str, video: str, stride: int, *, n_frames: int | None = None,
                 precision: str | None = None, files: str | None = None) -> str:
    """Content key of one video's features under one encoder key (``files``: the
    :func:`files_fingerprint` of the other files the encoder reads for it)."""
    return content_key(features_inputs(encoder, video, stride, n_frames, precision, files))


_FILE_DIGESTS: dict[tuple[str, int, int], str] = {}


def files_fingerprint(paths: Any) -> str:
    """sha256 over the bytes of every file an encoder or dataset reads besides a video's
    frames (:meth:`Encoder.files_read`), in order: the key of what reads them follows their
    content, whatever folder they are in. Each file is hashed once per process while its
    size and modification time stay; a missing file is keyed as missing (its stage fails
    with the reader's own error)."""
    h = hashlib.sha256(b"gesturebench-files-v1")
    for path in paths:
        try:
            stat = path.stat()
        except OSError:
            h.update(b"\0missing")
            continue
        memo = (str(path), stat.st_size, stat.st_mtime_ns)
        if memo not in _FILE_DIGESTS:
            _FILE_DIGESTS[memo] = hashlib.sha256(path.read_bytes()).hexdigest()
        h.update(b"\0" + _FILE_DIGESTS[memo].encode())
    return h.hexdigest()


#: Bump when the way label texts are handed to ``embed_texts`` changes (2: the templates lost
#: "the step is {}." with a full stop, which the code never had).
TEXTS_VERSION = 2


def texts_inputs(encoder: str, gestures: list[list[str]], label_text: str) -> dict[str, Any]:
    """What a label-text embedding artifact is made from: the (tuned) encoder key and every
    class's id, description and index text, with the label-text mode."""
    return {"encoder": encoder, "gestures": [list(g) for g in gestures],
            "label_text": label_text, "texts": TEXTS_VERSION}


def texts_key(encoder: str, gestures: list[list[str]], label_text: str) -> str:
    """Content key of the label-text embeddings of one class list under one encoder key."""
    return content_key(texts_inputs(encoder, gestures, label_text))


def labels_fingerprint(labels: np.ndarray) -> str:
    """sha256 of a per-frame label array: a changed transcription re-keys what it trains."""
    array = np.ascontiguousarray(np.asarray(labels, dtype=np.int64))
    return hashlib.sha256(array.tobytes()).hexdigest()


def head_identity(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """The key inputs of a head: its resolved ``config()`` (sizes aside) and its plugin.

    A probe head is built with placeholder sizes to read the config, so a changed default in
    the head's code re-keys its fits; the real sizes enter through the features and labels.
    """
    from gesturebench import create_head

    probe = create_head(name, in_dim=1, num_classes=2, **options)
    config = {k: v for k, v in json_config(probe.config(), "heads", name).items()
              if k not in ("in_dim", "num_classes")}
    return {"name": name, "config": config, "plugin": plugin_identity("heads", name)}


def tuning_set_inputs(*, videos: dict[str, dict[str, Any]], vocabularies: dict[str, list[str]],
                      gestures: list[str] | None, texts: list[list[str]], lead_in: str | None,
                      tail: str | None, strides: list[int], window: int,
                      dataset: str | None = None) -> dict[str, Any]:
    """What a tune stage learns from, and nothing else: each tuning video (sorted by id) with
    its fingerprint, labels digest, frame count and own task, the vocabulary its labels index,
    the gestures kept (``None``: all), the texts the kept labels are written with, and the
    clip windows (length and strides). ``dataset`` only where videos are keyed by name."""
    out: dict[str, Any] = {"videos": {v: videos[v] for v in sorted(videos)},
                           "vocabularies": {t: list(ids) for t, ids in sorted(vocabularies.items())},
                           "gestures": gestures, "texts": [list(t) for t in texts],
                           "lead_in": lead_in, "tail": tail,
                           "strides": [int(d) for d in strides], "window": int(window)}
    if dataset is not None:
        out["dataset"] = dataset
    return out


def tune_inputs(encoder: str, mode: str, seed: int, tuning_set: dict[str, Any]) -> dict[str, Any]:
    """The key inputs of a tune stage: the untuned encoder's key (its resolved config, weights
    and plugin), its tuning mode, the seed and the tuning set (:func:`tuning_set_inputs`).
    Never the task or fold of a cell that asks for it: cells that tune on the same data share
    one stage."""
    return {"encoder": encoder, "mode": mode, "seed": int(seed), "tuning_set": tuning_set}


#: the tune version whose entries :func:`legacy_tune_key` finds: once the tuning computes
#: something else (a version bump), such entries are tuned again, never re-keyed
LEGACY_TUNE_VERSION = 2


def legacy_tune_key(encoder: str, mode: str, seed: int, dataset: dict[str, Any],
                    tuning: dict[str, Any], videos: dict[str, dict[str, Any]]) -> str:
    """A tune stage's key as it was computed before tune keys came from the tuning set alone
    (it had the target task, the fold's tuning plan and the dataset's config): used only to
    find cache entries written then and re-key them (:mod:`gesturebench.stages.rekey`)."""
    plan = {k: (list(v) if isinstance(v, tuple) else v) for k, v in tuning.items()
            if k != "held_out"}
    return content_key({"kind": "tune", "v": LEGACY_TUNE_VERSION, "encoder": encoder, "dataset": dataset,
                        "tuning": plan, "videos": videos, "seed": seed, "mode": mode})


def stage_key(kind: str, inputs: dict[str, Any]) -> str:
    """The key of a stage of ``kind`` from its inputs, with the stage's version."""
    return content_key({"kind": kind, "v": STAGE_VERSIONS[kind], **inputs})


def extract_inputs(features: dict[str, str], texts: str | None = None) -> dict[str, Any]:
    """The key inputs of an extract stage: each video's features key and, for a
    text-matching head, the label-text embeddings' key (only then: other keys stay)."""
    inputs: dict[str, Any] = {"features": features}
    if texts is not None:
        inputs["texts"] = texts
    return inputs


def combine_inputs(features: dict[str, str], how: str, parts: list[str]) -> dict[str, Any]:
    """The key inputs of a stage that joins a combined encoder's parts' features: the
    joined features' keys, how they are joined and the parts' extract stages."""
    return {"features": features, "how": how, "parts": parts}


def fit_inputs(*, head: dict[str, Any], dataset: dict[str, Any], task: str,
               train: dict[str, list[str]], unlabeled: str, stride: int, seed: int,
               head_gestures: list[str] | None = None, texts: str | None = None,
               classes: str | None = None) -> dict[str, Any]:
    """The key inputs of a fit stage: the head's identity (:func:`head_identity`), the
    dataset's ``config()``, the task, each training video's ``[features key, labels
    fingerprint]``, the unlabeled policy, stride and seed; the gestures whose labels the head
    may see, the label texts' key and the class count only where set (other keys stay)."""
    inputs: dict[str, Any] = {"head": head, "dataset": dataset, "task": task, "train": train,
                              "unlabeled": unlabeled, "stride": stride, "seed": seed}
    if head_gestures is not None:
        inputs["head_gestures"] = head_gestures
    if texts is not None:
        inputs["texts"] = texts
    if classes is not None:
        inputs["classes"] = classes
    return inputs


def score_inputs(fit: str, test: dict[str, list[str]],
                 scoring: dict[str, Any]) -> dict[str, Any]:
    """The key inputs of a score stage: the fit stage, each test video's ``[features key,
    labels fingerprint]`` and the scoring settings that differ from the defaults (only
    then: the keys of other cells stay)."""
    inputs: dict[str, Any] = {"fit": fit, "test": test}
    if scoring:
        inputs["scoring"] = scoring
    return inputs


#: Bump when a change in the joining stage's code (:mod:`gesturebench.stages.combine`) changes
#: the features it writes. 1: the parts' features in fp16, concatenated per frame.
COMBINE_VERSION = 1


def combined_encoder_key(parts: list[str], how: str) -> str:
    """The key of a combined encoder: its parts' (tuned) encoder keys, how their features
    are joined, and the joining code's version (:data:`COMBINE_VERSION`)."""
    return content_key({"combine": parts, "how": how, "v": COMBINE_VERSION})


def parts_fingerprint(part_features: list[str]) -> str:
    """The ``files`` of a joined video's features key: its parts' features keys, which carry
    any file a part reads (kinematics), so an edited file re-keys the joined features too."""
    return content_key({"parts": part_features})
