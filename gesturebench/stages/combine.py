"""Combined encoders: ``{combine: [a, b], how: concat}`` joins its parts' features per frame.

Each part is planned exactly as when it is used alone: the same tune and extract stages, with
the same keys, so a part already extracted (by a single-encoder cell of this suite or of an
earlier run) is read from the cache, never extracted again. One more stage of kind
``extract`` joins them: it reads each part's features of a video and writes their per-frame
concatenation, keyed by the parts' (tuned) encoder keys and ``how``. Heads then see one
feature array per video, as for any encoder. A learned fusion would be another ``how``,
trained in a stage of its own between the parts and the head.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gesturebench.cache import Cache, content_key
from gesturebench.errors import GestureBenchError
from gesturebench.stages.plan import EncoderInfo, Plan, Stage
from gesturebench.suite import EncoderConfig, combine_parts

Features = tuple[str | None, str, dict[str, str], str]  #: tune id, encoder key, keys, extract id


@dataclasses.dataclass
class CombinedInfo(EncoderInfo):
    """A combined entry: its parts' infos, and an identity made of theirs."""

    parts: list[tuple[EncoderConfig, EncoderInfo]] = dataclasses.field(default_factory=list)


def combined_info(entry: EncoderConfig,
                  info_of: Callable[[EncoderConfig], EncoderInfo]) -> CombinedInfo:
    """Key each part as the planner keys any encoder (``info_of``), then the combination."""
    parts = [(part, info_of(part)) for part in combine_parts(entry)]
    identity: dict[str, Any] = {"combine": [i.identity for _, i in parts], "how": entry.how}
    if any(i.identity.get("by_name") for _, i in parts):
        identity["by_name"] = True
    modes = [i.mode for _, i in parts if i.mode != "none"]
    label = entry.label or "+".join(i.label or str(p.name) for p, i in parts)
    error = next((i.error for _, i in parts if i.error), None)
    return CombinedInfo(identity, content_key(identity), "+".join(modes) or "none", label,
                        error, parts=parts)


def _parts_files(part_keys: list[str]) -> str:
    """A joined video's features follow its parts' features, which carry any file a part
    reads (kinematics): an edited file re-keys the joined features too."""
    return content_key({"parts": part_keys})


def add_combined_features(plan: Plan, c: Any, add_features: Callable[[Plan, Any], Features]
                          ) -> Features:
    """The parts' stages (through the planner's own ``add_features``) and the joining stage.
    A part that does not tune ignores the fold's tuning plan, as it would alone."""
    from gesturebench.keys import features_key, stage_key

    info: CombinedInfo = c.encoder
    outs = []
    for part, part_info in info.parts:
        fold_plan = (c.fold_plan if part_info.mode != "none"
                     else dataclasses.replace(c.fold_plan, tuning=None))
        outs.append(add_features(plan, dataclasses.replace(
            c, entry=part, display=part_info.label or str(part.name), encoder=part_info,
            fold_plan=fold_plan)))
    how = c.entry.how
    key = content_key({"combine": [o[1] for o in outs], "how": how})
    videos = sorted(outs[0][2])
    ex = c.extract
    features = {v: features_key(key, c.videos(v)["video"], ex.stride,
                                n_frames=c.videos(v)["n_frames"], precision=c.precision,
                                files=_parts_files([o[2][v] for o in outs]))
                for v in videos}
    inputs = {"features": features, "how": how, "parts": [o[3] for o in outs]}
    extract_id = stage_key("extract", inputs)
    plan.add(Stage(extract_id, "extract", tuple(o[3] for o in outs),
                   f"combine {c.display} on {c.fold_plan.task} ({len(videos)} videos, {how})",
                   {"encoder": c.entry.model_dump(), "encoder_key": key, "tune": None,
                    "dataset": c.dcfg.model_dump(), "videos": videos, "features": features,
                    "combine": {"how": how, "parts": [o[2] for o in outs]},
                    "extract": {**ex.model_dump(), "precision": c.precision}},
                   gpu=False, inputs={**inputs, "encoder": info.identity}, error=info.error))
    # No tune stage of its own: the parts' tune stages are upstream of the joining stage
    # (they fail it if they fail), and they are not the combination's grid point.
    return None, key, features, extract_id


def join_features(stage: Stage, cache: Cache) -> None:
    """Run a joining stage: each video's parts' features, concatenated along features."""
    p = stage.payload
    t0 = time.perf_counter()
    parts = p["combine"]["parts"]
    computed = 0
    for vid in p["videos"]:
        key = p["features"][vid]
        if cache.get("features", key) is not None:
            continue
        arrays = []
        for part in parts:
            array = cache.get_array("features", part[vid])
            if array is None:
                raise GestureBenchError(f"{stage.label}: features of {vid} "
                                        f"({part[vid][:12]}) are missing or damaged")
            arrays.append(np.asarray(array, dtype=np.float16))
        lengths = sorted({len(a) for a in arrays})
        if len(lengths) != 1:
            raise GestureBenchError(f"{stage.label}: the parts give {vid} different numbers "
                                    f"of frames ({', '.join(map(str, lengths))})")
        joined = np.concatenate(arrays, axis=1)
        cache.put_array("features", key, joined,
                        {"video": vid, "encoder_key": p["encoder_key"],
                         "stride": p["extract"]["stride"], "shape": list(joined.shape),
                         "combine": p["combine"]["how"]})
        computed += 1
    with cache.writer("extracted", stage.id, {"videos": p["features"], "computed": computed,
                                               "combined": len(parts), "workers": 0,
                                               "frames_decoded": 0,
                                               "seconds": time.perf_counter() - t0},
                      refs=[("features", k) for k in p["features"].values()]):
        pass
