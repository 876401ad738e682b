"""Combined encoders: ``{combine: [a, b], how: concat}`` joins its parts' features per frame.

The planner (:meth:`gesturebench.stages.plan.Planner.add_combined_features`) plans each part
exactly as when it is used alone: the same tune and extract stages, with the same keys, so a
part already extracted (by a single-encoder cell of this suite or of an earlier run) is read
from the cache, never extracted again. One more stage of kind ``extract``
(:class:`~gesturebench.stages.specs.CombineSpec`) joins them: it reads each part's features of
a video and writes their per-frame concatenation, keyed by the parts' (tuned) encoder keys and
``how``. Heads then see one feature array per video, as for any encoder. A learned fusion
would be another ``how``, trained in a stage of its own between the parts and the head.
"""

from __future__ import annotations

import time

import numpy as np

from gesturebench.cache import Cache
from gesturebench.errors import GestureBenchError
from gesturebench.stages.specs import CombineSpec, Stage


def join_features(stage: Stage, spec: CombineSpec, cache: Cache) -> None:
    """Run a joining stage: each video's parts' features, concatenated along features."""
    t0 = time.perf_counter()
    parts = spec.part_features
    computed = 0
    for vid in spec.videos:
        key = spec.features[vid]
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
                        {"video": vid, "encoder_key": spec.encoder_key,
                         "stride": spec.extract.stride, "shape": list(joined.shape),
                         "combine": spec.how})
        computed += 1
    with cache.writer("extracted", stage.id, {"videos": spec.features, "computed": computed,
                                               "combined": len(parts), "workers": 0,
                                               "frames_decoded": 0,
                                               "seconds": time.perf_counter() - t0},
                      refs=[("features", k) for k in spec.features.values()]):
        pass
