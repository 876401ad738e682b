"""A test kit for gesturebench plugin authors, also loaded by pytest as a plugin (``pytest11``).

Contract checks (plain functions that raise :class:`AssertionError`, so they work inside pytest
and outside it):

- :func:`check_encoder_contract` — spec, output shape/dtype, batch invariance, determinism;
- :func:`check_plugin_is_lazy` — listing the plugin imports nothing heavy;
- :func:`check_head_contract`, :func:`check_dataset_contract` and
  :func:`check_protocol_contract`.

Fixtures (available in any pytest session once gesturebench is installed):

- ``tiny_jigsaws_root`` — a tiny synthetic dataset in the JIGSAWS layout, made once a session;
- ``tiny_suite`` — a function writing a tiny suite YAML around the encoders you name.

:func:`write_fixture` writes the real-layout fixture tree that a dataset plugin ships (a
dataset registered with the capability ``fixture``), without the kit importing the plugin.

pytest imports this module for every session, so it imports nothing heavy at module level.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gesturebench import capabilities

if TYPE_CHECKING:  # pragma: no cover - typing only
    import torch

    from gesturebench.interfaces import Dataset, Encoder, Head, Protocol

__all__ = ["HEAVY_MODULES", "TINY_DATASET", "check_dataset_contract",
           "check_encoder_contract", "check_head_contract", "check_plugin_is_lazy",
           "check_protocol_contract",
           "make_tiny_jigsaws", "random_frames", "write_fixture", "write_tiny_suite"]

#: Modules a plugin must not import when its hooks run (only when an object is created).
HEAVY_MODULES: tuple[str, ...] = ("torch", "open_clip", "pytorchvideo", "timm", "torchvision")


def _fail(what: str, message: str) -> None:
    raise AssertionError(f"{what}: {message}")


# --------------------------------------------------------------------------------------------
# Encoders
# --------------------------------------------------------------------------------------------


def check_encoder_contract(encoder: Encoder | Callable[..., Encoder], *, n_frames: int = 4,
                           seed: int = 0, rtol: float = 1e-3, atol: float = 1e-4,
                           weights_files: Sequence[str | os.PathLike[str]] = ()) -> Encoder:
    """Check that an encoder keeps the promises the core relies on.

    ``encoder`` is an :class:`~gesturebench.interfaces.Encoder` or a factory returning one
    (``functools.partial(create_encoder, "x", weights="random")``, the class itself, ...). A
    factory is also checked to build the same encoder twice under the same seed: it gets
    ``seed=seed`` if it declares a ``seed`` parameter, and torch's global generator is seeded
    before each build either way.

    Checked: the spec's fields; ``encode`` on ``n_frames`` random frames (or clips) of the
    declared shape gives finite ``(n_frames, feature_dim)`` floats without touching its input;
    one batch equals frame-by-frame encoding (``rtol``/``atol``, fp32-level defaults); two
    calls agree; ``config()`` is JSON and stable; ``module`` is a ``torch.nn.Module``;
    ``weights_sha256()`` is a hex digest and, where ``spec.weights`` names a file, not the
    hash of the path string. With ``weights_files`` (two different weights files that the
    factory accepts as ``weights=``), a file replaced at the same path must change
    ``weights_sha256()``: otherwise a replaced file serves stale features.
    Returns the encoder that was checked.
    """
    import torch

    from gesturebench.interfaces import Encoder

    factory = None if isinstance(encoder, Encoder) else encoder
    if factory is not None:
        if not callable(factory):
            _fail("encoder", f"expected an Encoder or a factory, got {type(factory).__name__}")
        encoder = _build_seeded(factory, seed)
        if not isinstance(encoder, Encoder):
            _fail("encoder factory", f"returned {type(encoder).__name__}, not a "
                  "gesturebench.interfaces.Encoder subclass")
    assert isinstance(encoder, Encoder)
    name = f"encoder {getattr(getattr(encoder, 'spec', None), 'name', type(encoder).__name__)!r}"

    _check_spec(encoder, name)
    spec = encoder.spec
    module = _module_of(encoder, name)
    module.eval()  # the core runs encoders in eval mode
    config = _check_config(encoder.config, name)
    digest = encoder.weights_sha256()
    if not (isinstance(digest, str) and len(digest) == 64
            and all(c in "0123456789abcdef" for c in digest)):
        _fail(name, f"weights_sha256() must return a sha256 hex digest, got {digest!r}")
    _check_weights_by_content(encoder, digest, name)
    if weights_files:
        _check_replaced_weights(factory, weights_files, seed, name)

    batch = random_frames(spec, n_frames, seed=seed)
    pristine = batch.clone()
    whole = _encode(encoder, batch, name)
    if not torch.equal(batch, pristine):
        _fail(name, "encode() modified its input batch in place")
    _expect_shape(whole, (n_frames, spec.feature_dim), name, "encode(batch)")

    again = _encode(encoder, batch, name)
    _expect_close(again, whole, rtol, atol, name,
                  "two encode() calls on the same batch differ: it is not deterministic "
                  "(dropout or batch-norm in train mode, random augmentation?)")
    singles = torch.cat([_encode(encoder, batch[i:i + 1], name) for i in range(n_frames)])
    _expect_close(singles, whole, rtol, atol, name,
                  "encoding frames one by one differs from encoding them in one batch: "
                  "features must not depend on the batch")

    if _canonical(encoder.config(), name) != config:
        _fail(name, "config() changed after encode(): it must describe the encoder, not its use")

    if factory is not None:
        twin = _build_seeded(factory, seed)
        _module_of(twin, name).eval()
        if _canonical(twin.config(), name) != config:
            _fail(name, "two encoders built with the same options have different config()")
        _expect_close(_encode(twin, batch, name), whole, rtol, atol, name,
                      f"two encoders built with seed {seed} give different features: "
                      "seed every random initialisation")
    return encoder


def _check_weights_by_content(encoder: Encoder, digest: str, name: str) -> None:
    import hashlib

    from gesturebench.weights import weights_kind

    weights = encoder.spec.weights
    if weights_kind(weights) == "path" and Path(weights).expanduser().is_file() and \
            digest == hashlib.sha256(weights.encode()).hexdigest():
        _fail(name, f"weights_sha256() hashes the path {weights!r}, not the file: a replaced "
              "file would serve stale features (hash its content with gesturebench.weights."
              "weights_file_sha256, or drop the override)")


def _check_replaced_weights(factory: Callable[..., Encoder] | None,
                            files: Sequence[str | os.PathLike[str]], seed: int,
                            name: str) -> None:
    """Build from one path twice, with a different file behind it each time."""
    import functools
    import shutil

    if factory is None:
        _fail(name, "weights_files needs a factory (it builds the encoder from each file)")
    assert factory is not None
    first, second = (Path(f) for f in files)
    if first.read_bytes() == second.read_bytes():
        _fail(name, "weights_files must be two files with different contents")
    with tempfile.TemporaryDirectory(prefix="gesturebench-kit-") as tmp:
        path = Path(tmp) / f"weights{first.suffix}"
        digests = []
        for source in (first, second):
            shutil.copyfile(source, path)
            built = _build_seeded(functools.partial(factory, weights=str(path)), seed)
            digests.append(built.weights_sha256())
    if digests[0] == digests[1]:
        _fail(name, "weights_sha256() did not change when the weights file at the same path "
              "was replaced: a replaced file would serve stale features (hash the file's "
              "content with gesturebench.weights.weights_file_sha256)")


def random_frames(spec: Any, n: int, *, seed: int = 0) -> torch.Tensor:
    """``n`` random frames (or clips) shaped as ``spec`` declares, normalised with its
    mean/std the way the core normalises decoded pixels in ``[0, 1]``
    (:func:`gesturebench.stages.checks.random_frames`, which the run's own checks use)."""
    from gesturebench.stages import checks

    return checks.random_frames(spec, n, seed=seed)


def _build_seeded(factory: Callable[..., Any], seed: int) -> Any:
    import torch

    torch.manual_seed(seed)
    if _takes_seed(factory):
        return factory(seed=seed)
    return factory()


def _takes_seed(factory: Callable[..., Any]) -> bool:
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False
    return "seed" in params and params["seed"].kind in (
        inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)


def _check_spec(encoder: Encoder, name: str) -> None:
    from gesturebench.interfaces import EncoderSpec

    spec = getattr(encoder, "spec", None)
    if not isinstance(spec, EncoderSpec):
        _fail(name, f".spec must be a gesturebench.interfaces.EncoderSpec, got "
              f"{type(spec).__name__}")
    assert spec is not None
    if not isinstance(spec.name, str) or not spec.name:
        _fail(name, "spec.name must be a non-empty string")
    for field_name in ("feature_dim", "input_size", "frames_per_clip", "clip_stride"):
        value = getattr(spec, field_name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            _fail(name, f"spec.{field_name} must be a positive int, got {value!r}")
    for field_name in ("mean", "std"):
        value = getattr(spec, field_name)
        if (not isinstance(value, tuple) or len(value) != 3
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)):
            _fail(name, f"spec.{field_name} must be a tuple of 3 finite floats, got {value!r}")
    if not all(v > 0 for v in spec.std):
        _fail(name, f"spec.std must be positive, got {spec.std!r}")
    from gesturebench.data.video import FRAME_CROPS

    if spec.frame_crop not in FRAME_CROPS:
        _fail(name, f"spec.frame_crop must be one of {', '.join(FRAME_CROPS)}, got "
              f"{spec.frame_crop!r}")
    # The tuning phase is the plugin's own word ("none" means untuned); the registry entry
    # declares it, so the kit only checks that the spec names one.
    if not isinstance(spec.tuning, str) or not spec.tuning.strip():
        _fail(name, f"spec.tuning must name the tuning phase ('none' if untuned), got "
              f"{spec.tuning!r}")
    if not isinstance(spec.weights, str) or not spec.weights:
        _fail(name, f"spec.weights must say which weights are used (random, a tag or a path), "
              f"got {spec.weights!r}")
    if not isinstance(spec.channels_last, bool):
        _fail(name, f"spec.channels_last must be a bool, got {spec.channels_last!r}")


def _module_of(encoder: Encoder, name: str) -> torch.nn.Module:
    import torch

    try:
        module = encoder.module
    except NotImplementedError:
        _fail(name, "the module property is not implemented: return the torch.nn.Module that "
              "encode() runs, so the core can move it to a device")
    if not isinstance(module, torch.nn.Module):
        _fail(name, f".module must be a torch.nn.Module, got {type(module).__name__}")
    return module


def _encode(encoder: Encoder, batch: torch.Tensor, name: str) -> torch.Tensor:
    import torch

    with torch.inference_mode():
        out = encoder.encode(batch)
    if not isinstance(out, torch.Tensor):
        _fail(name, f"encode() must return a torch.Tensor, got {type(out).__name__}")
    if not out.is_floating_point():
        _fail(name, f"encode() must return floating-point features, got {out.dtype}")
    if not bool(torch.isfinite(out).all()):
        _fail(name, f"encode() returned non-finite values for a batch of {len(batch)}")
    return out.detach().float().cpu()


def _expect_shape(out: torch.Tensor, shape: tuple[int, ...], name: str, what: str) -> None:
    if tuple(out.shape) != shape:
        _fail(name, f"{what} returned shape {tuple(out.shape)}, expected {shape} "
              "(batch, spec.feature_dim)")


def _expect_close(actual: torch.Tensor, expected: torch.Tensor, rtol: float, atol: float,
                  name: str, message: str) -> None:
    import torch

    if actual.shape != expected.shape:
        _fail(name, f"{message} (shape {tuple(actual.shape)} vs {tuple(expected.shape)})")
    if not torch.allclose(actual, expected, rtol=rtol, atol=atol):
        worst = float((actual - expected).abs().max())
        _fail(name, f"{message} (max abs difference {worst:.3g}, rtol={rtol}, atol={atol})")


def _canonical(config: Any, name: str) -> str:
    if not isinstance(config, dict):
        _fail(name, f"config() must return a dict, got {type(config).__name__}")
    try:
        return json.dumps(config, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        _fail(name, f"config() is not JSON-serialisable ({exc}); it keys the cache")
        raise  # unreachable, keeps type checkers happy


def _check_config(config: Callable[[], Any], name: str) -> str:
    first = _canonical(config(), name)
    if _canonical(config(), name) != first:
        _fail(name, "config() returns different values on two calls")
    return first


# --------------------------------------------------------------------------------------------
# Plugin laziness
# --------------------------------------------------------------------------------------------

_LAZY_PROBE = r"""
import importlib, json, sys
from gesturebench.capabilities import capability_problem
from gesturebench.plugins import options_model_problem, unmarked_hooks, unmarked_message
module = importlib.import_module(sys.argv[1])
unmarked = unmarked_hooks(module)
if unmarked:  # the runtime's words: pluggy would never call them
    raise SystemExit(unmarked_message(unmarked))
registered = {}
declared_models = []
for kind in sys.argv[3].split(","):
    hook = getattr(module, "gesturebench_register_" + kind, None)
    if hook is None:
        continue
    names = registered.setdefault(kind, [])
    def register(name, factory, summary="", _names=names, _kind=kind, **declared):
        problem = capability_problem(_kind, declared.get("capabilities") or ())
        if problem:  # the runtime's words
            raise SystemExit("%s %r: %s" % (_kind[:-1], name, problem))
        if isinstance(factory, str) and ":" not in factory:
            raise SystemExit("factory %r of %r is not a 'module:attr' string" % (factory, name))
        if not isinstance(factory, str) and not callable(factory):
            raise SystemExit("factory of %r is neither callable nor a string" % (name,))
        _names.append(name)
        if isinstance(declared.get("options"), str):
            declared_models.append(declared["options"])
    hook(register=register)
for ref in declared_models:  # validate imports options models: they must be light too
    mod, _, attr = ref.partition(":")
    obj = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    problem = options_model_problem(obj, ref)
    if problem:
        raise SystemExit(problem)
heavy = [m for m in sys.argv[2].split(",") if m in sys.modules]
print(json.dumps({"registered": registered, "heavy": heavy}))
"""


def check_plugin_is_lazy(module_name: str, *, heavy: Iterable[str] = HEAVY_MODULES,
                         timeout: float = 120.0) -> dict[str, list[str]]:
    """Import plugin module ``module_name`` in a fresh interpreter, call its
    ``gesturebench_register_*`` hooks with a recording ``register``, import the options models
    they declare (``validate`` does), and check that none of ``heavy`` got imported. Returns the names registered per kind, e.g.
    ``{"encoders": ["colour-histogram"]}``.

    The child process sees this process's ``sys.path``, so a plugin importable here is
    importable there.
    """
    from gesturebench.plugins import KINDS

    heavy = tuple(heavy)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(p).resolve()) for p in sys.path if p]
                                        + [env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, "-c", _LAZY_PROBE, module_name, ",".join(heavy), ",".join(KINDS)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout,
                          check=False)
    what = f"plugin {module_name!r}"
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        _fail(what, f"importing it and running its hooks failed: {tail}")
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    if not report["registered"]:
        _fail(what, "defines no gesturebench_register_<kind>s hook")
    if report["heavy"]:
        _fail(what, f"importing it, running its hooks and loading its options models imported "
              f"{', '.join(report['heavy'])}; import heavy modules inside the factory "
              "(register a 'module:attr' string) and keep options models torch-free")
    return report["registered"]


# --------------------------------------------------------------------------------------------
# Heads
# --------------------------------------------------------------------------------------------


def check_head_contract(head_factory: Callable[..., Head], in_dim: int = 8,
                        num_classes: int = 4, *, seed: int = 0,
                        lengths: Sequence[int] = (37, 64, 9)) -> Head:
    """Check a head built as ``head_factory(in_dim=..., num_classes=...)``.

    Pass the head's own options through the factory (``functools.partial(create_head,
    "mstcn++", epochs=2)``) and keep training short: the head is fitted three times on random
    features of the given ``lengths``. Checked: ``fit`` returns a dict; ``predict`` returns one
    1-D integer array per video, exactly as long, with values in ``0..num_classes-1``; two
    fits with the same seed predict the same; ``save``/``load`` into a fresh head gives the same
    predictions. Returns the fitted head.
    """
    import numpy as np

    what = f"head {getattr(head_factory, '__name__', type(head_factory).__name__)}"
    rng = np.random.default_rng(seed)
    features = [rng.standard_normal((t, in_dim)).astype(np.float32) for t in lengths]
    labels = [_piecewise_labels(rng, t, num_classes) for t in lengths]

    head = head_factory(in_dim=in_dim, num_classes=num_classes)
    stats = head.fit(features, labels, seed=seed)
    if not isinstance(stats, dict):
        _fail(what, f"fit() must return a dict of training statistics, got {type(stats).__name__}")
    first = _predict(head, features, num_classes, what)
    again = _predict(head, features, num_classes, what)
    if not all(np.array_equal(a, b) for a, b in zip(first, again, strict=True)):
        _fail(what, "two predict() calls on the same features differ")
    _canonical(head.config(), what)

    twin = head_factory(in_dim=in_dim, num_classes=num_classes)
    twin.fit(features, labels, seed=seed)
    if not all(np.array_equal(a, b) for a, b in zip(first, _predict(twin, features, num_classes,
                                                                     what), strict=True)):
        _fail(what, f"two fits with seed {seed} predict differently: seed all training "
              "randomness (init, shuffling, dropout) from the seed argument")

    with tempfile.TemporaryDirectory(prefix="gesturebench-head-") as tmp:
        path = Path(tmp) / "head.state"
        head.save(path)
        if not path.exists():
            _fail(what, f"save({path}) wrote nothing at that path")
        fresh = head_factory(in_dim=in_dim, num_classes=num_classes)
        fresh.load(path)
        loaded = _predict(fresh, features, num_classes, what)
    if not all(np.array_equal(a, b) for a, b in zip(first, loaded, strict=True)):
        _fail(what, "a fresh head after load() predicts differently from the head that saved")
    return head


def _piecewise_labels(rng: Any, length: int, num_classes: int) -> Any:
    import numpy as np

    cuts = np.sort(rng.choice(np.arange(1, length), size=min(3, length - 1), replace=False))
    labels = np.empty(length, dtype=np.int64)
    for i, (a, b) in enumerate(zip(np.r_[0, cuts], np.r_[cuts, length], strict=True)):
        labels[a:b] = (i + int(rng.integers(num_classes))) % num_classes
    return labels


def _predict(head: Head, features: Sequence[Any], num_classes: int, what: str) -> list[Any]:
    import numpy as np

    out = head.predict(features)
    if not isinstance(out, (list, tuple)) or len(out) != len(features):
        _fail(what, f"predict() must return one array per input ({len(features)}), got "
              f"{type(out).__name__} of length {len(out) if hasattr(out, '__len__') else '?'}")
    for i, (pred, feats) in enumerate(zip(out, features, strict=True)):
        if not isinstance(pred, np.ndarray) or pred.ndim != 1:
            _fail(what, f"prediction {i} must be a 1-D numpy array, got "
                  f"{type(pred).__name__} {getattr(pred, 'shape', '')}")
        if not np.issubdtype(pred.dtype, np.integer):
            _fail(what, f"prediction {i} has dtype {pred.dtype}, expected an integer dtype")
        if len(pred) != len(feats):
            _fail(what, f"prediction {i} has {len(pred)} frames, its features {len(feats)}")
        if len(pred) and (pred.min() < 0 or pred.max() >= num_classes):
            _fail(what, f"prediction {i} has values outside 0..{num_classes - 1}")
    return [np.asarray(p) for p in out]


# --------------------------------------------------------------------------------------------
# Datasets
# --------------------------------------------------------------------------------------------


def check_dataset_contract(dataset: Dataset) -> Dataset:
    """Check a dataset: sorted unique videos; per-frame labels as long as each video with
    values in its task's vocabulary or ``UNLABELED``; non-empty vocabularies; non-empty folds
    with disjoint train/test sides made of that task's videos; stable split hashes; JSON
    ``config()``. Reads every label file, so point it at a small root."""
    import numpy as np

    from gesturebench.interfaces import UNLABELED, Fold, Video, split_hash

    what = f"dataset {getattr(dataset, 'name', '') or type(dataset).__name__!r}"
    tasks = tuple(dataset.tasks)
    if not tasks:
        _fail(what, "tasks is empty")
    videos = dataset.videos()
    if not videos:
        _fail(what, "videos() is empty")
    if not all(isinstance(v, Video) for v in videos):
        _fail(what, "videos() must return gesturebench.interfaces.Video records")
    ids = [v.id for v in videos]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        _fail(what, f"video ids are not unique: {', '.join(dup)}")
    if ids != sorted(ids):
        _fail(what, "videos() must be sorted by id")
    if [v.id for v in dataset.videos()] != ids:
        _fail(what, "two videos() calls list different videos")
    by_task: dict[str, set[str]] = {}
    for v in videos:
        if v.task not in tasks:
            _fail(what, f"video {v.id} has task {v.task!r}, not one of {', '.join(tasks)}")
        if v.n_frames < 1 or not v.fps > 0:
            _fail(what, f"video {v.id} has n_frames={v.n_frames}, fps={v.fps}")
        by_task.setdefault(v.task, set()).add(v.id)

    for task in tasks:
        vocabulary = dataset.vocabulary(task)
        if len(vocabulary) == 0:
            _fail(what, f"vocabulary({task!r}) is empty")
        if len(set(vocabulary.ids)) != len(vocabulary):
            _fail(what, f"vocabulary({task!r}) repeats gesture ids")
    for v in videos:
        labels = dataset.labels(v)
        if not isinstance(labels, np.ndarray) or labels.ndim != 1:
            _fail(what, f"labels({v.id}) must be a 1-D numpy array")
        if not np.issubdtype(labels.dtype, np.integer):
            _fail(what, f"labels({v.id}) has dtype {labels.dtype}, expected an integer dtype")
        if len(labels) != v.n_frames:
            _fail(what, f"labels({v.id}) has {len(labels)} values for {v.n_frames} frames")
        n_classes = len(dataset.vocabulary(v.task))
        bad = labels[(labels != UNLABELED) & ((labels < 0) | (labels >= n_classes))]
        if bad.size:
            _fail(what, f"labels({v.id}) has values {sorted(set(bad.tolist()))[:5]} outside "
                  f"0..{n_classes - 1} and UNLABELED ({UNLABELED})")

    for task in tasks:
        folds = dataset.folds(task)
        if not folds:
            _fail(what, f"folds({task!r}) is empty")
        names = [f.name for f in folds]
        if len(set(names)) != len(names):
            _fail(what, f"folds({task!r}) repeats fold names")
        for fold in folds:
            where = f"fold {fold.name!r} of {task!r}"
            if not isinstance(fold, Fold):
                _fail(what, f"{where} is not a gesturebench.interfaces.Fold")
            if not fold.train or not fold.test:
                _fail(what, f"{where} has an empty train or test side")
            overlap = set(fold.train) & set(fold.test)
            if overlap:
                _fail(what, f"{where} tests on training videos: {', '.join(sorted(overlap))}")
            strangers = (set(fold.train) | set(fold.test)) - by_task.get(task, set())
            if strangers:
                _fail(what, f"{where} names videos that are not {task!r} videos of this "
                      f"dataset: {', '.join(sorted(strangers)[:5])}")
            if fold.split_hash != split_hash(task, list(reversed(fold.train)),
                                             list(reversed(fold.test))):
                _fail(what, f"{where}: split_hash depends on the order of the ids")
        again = {f.name: f.split_hash for f in dataset.folds(task)}
        if again != {f.name: f.split_hash for f in folds}:
            _fail(what, f"folds({task!r}) gives different splits on a second call")

    _canonical(dataset.config(), what)
    warnings = dataset.warnings
    if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
        _fail(what, "warnings must be a list of strings")
    return dataset


# --------------------------------------------------------------------------------------------
# Tiny data and suites
# --------------------------------------------------------------------------------------------

#: The tiny dataset's shape: users B-D x 2 tasks x 1 trial of 6-9 s at 10 fps, 64x48 pixels.
TINY_DATASET: dict[str, Any] = {"users": 3, "tasks": ["Suturing", "Knot_Tying"], "trials": 1,
                                "min_seconds": 6.0, "max_seconds": 9.0, "fps": 10.0,
                                "width": 64, "height": 48}


# --------------------------------------------------------------------------------------------
# Protocols
# --------------------------------------------------------------------------------------------


def check_protocol_contract(protocol: Protocol | Callable[[], Protocol], dataset: Dataset, *,
                            options: Sequence[dict[str, Any]] = ({},),
                            options_model: Any = None) -> Protocol:
    """Check a protocol against ``dataset`` (a small one: :func:`make_tiny_jigsaws` read by
    the ``jigsaws`` loader will do), for each cell's ``options`` (axis values; read through
    ``options_model``, the model the protocol registers, as the planner does).

    Checked, with and without tuning: ``plan`` returns :class:`FoldPlan` records with unique
    names, on the tasks asked for, each fold's sides non-empty, disjoint and made of that
    task's videos, and its fold name one of :meth:`fold_names`; with ``tunes=False`` no
    tuning plan, with ``tunes=True`` tuning plans that never tune on a held-out (test) video
    and record the fold's test videos as ``held_out``; JSON ``axes``; selecting one fold by
    name plans that fold only; two calls plan the same; ``config()`` is JSON and
    ``axis_text`` returns strings. Returns the protocol that was checked."""
    from gesturebench.interfaces import Fold, FoldPlan, Protocol, ProtocolOptions, TuningPlan

    if not isinstance(protocol, Protocol):
        built = protocol() if callable(protocol) else protocol
        if not isinstance(built, Protocol):
            _fail("protocol", f"got {type(built).__name__}, not a "
                  "gesturebench.interfaces.Protocol subclass")
        protocol = built
    assert isinstance(protocol, Protocol)
    what = f"protocol {protocol.name or type(protocol).__name__!r}"
    _check_config(protocol.config, what)
    tasks = list(dataset.tasks)
    task_videos = {t: {v.id for v in dataset.videos() if v.task == t} for t in tasks}
    all_videos = {v.id for v in dataset.pool_videos()}
    names = {t: protocol.fold_names(dataset, t) for t in tasks}
    for t, declared in names.items():
        if not declared or not all(isinstance(n, str) and n for n in declared):
            _fail(what, f"fold_names(dataset, {t!r}) must be a non-empty list of names, got "
                  f"{declared!r}")

    def plan(cell: dict[str, Any], tunes: bool, folds: list[str] | None) -> list[FoldPlan]:
        model = options_model.model_validate(cell) if options_model is not None else None
        return protocol.plan(dataset, tasks=tasks, folds=folds, tunes=tunes,
                             options=ProtocolOptions(cell, model))

    for cell in options:
        for tunes in (False, True):
            plans = plan(cell, tunes, None)
            if not isinstance(plans, list) or not plans:
                _fail(what, f"plan(options={cell}, tunes={tunes}) must return a non-empty list "
                      f"of FoldPlan, got {plans!r:.80}")
            seen: set[str] = set()
            for fp in plans:
                if not isinstance(fp, FoldPlan) or not isinstance(fp.fold, Fold):
                    _fail(what, f"plan() returned {type(fp).__name__}, not a FoldPlan with "
                          "a Fold")
                if fp.name in seen:
                    _fail(what, f"two fold plans are named {fp.name!r}")
                seen.add(fp.name)
                if fp.task not in tasks:
                    _fail(what, f"{fp.name}: task {fp.task!r} was not asked for ({tasks})")
                if fp.fold.name not in names[fp.task]:
                    _fail(what, f"{fp.name}: fold {fp.fold.name!r} is not one of "
                          f"fold_names() ({', '.join(names[fp.task])}): a suite could not "
                          "select it")
                train, test = set(fp.fold.train), set(fp.fold.test)
                if not train or not test or train & test:
                    _fail(what, f"{fp.name}: train and test must be non-empty and disjoint")
                if not (train | test) <= task_videos[fp.task]:
                    _fail(what, f"{fp.name}: its fold holds videos of another task")
                _canonical(dict(fp.axes), f"{what}: {fp.name}: axes")
                if not tunes and fp.tuning is not None:
                    _fail(what, f"{fp.name}: a tuning plan for an encoder that does not tune")
                if tunes:
                    _check_tuning_plan(fp, what, all_videos, TuningPlan)
            if plan(cell, tunes, None) != plans:
                _fail(what, f"two plan() calls with options {cell} differ")
        first = plans[0]
        only = plan(cell, True, [first.fold.name])
        if not only or any(fp.fold.name != first.fold.name for fp in only):
            _fail(what, f"plan(folds=[{first.fold.name!r}]) must plan that fold only, got "
                  f"{sorted({fp.fold.name for fp in only})}")
        for axis, value in first.axes.items():
            if not isinstance(protocol.axis_text(axis, value), str):
                _fail(what, f"axis_text({axis!r}, ...) must return a string")
    return protocol


def _check_tuning_plan(fp: Any, what: str, videos: set[str], tuning_plan: type) -> None:
    tuning = fp.tuning
    if tuning is None:  # a protocol may leave a fold untuned (zero-shot: gestures none)
        return
    if not isinstance(tuning, tuning_plan):
        _fail(what, f"{fp.name}: tuning must be a TuningPlan or None")
    leaked = sorted(set(tuning.video_ids) & set(fp.fold.test))
    if leaked:
        _fail(what, f"{fp.name}: tunes on held-out test videos {', '.join(leaked[:3])}")
    if not tuning.video_ids or not set(tuning.video_ids) <= videos:
        _fail(what, f"{fp.name}: tuning videos must be non-empty videos of the dataset")
    if set(tuning.held_out) != set(fp.fold.test):
        _fail(what, f"{fp.name}: tuning.held_out must be the fold's test videos (it proves "
              "that none was tuned on)")


def make_tiny_jigsaws(out: Path, *, seed: int = 0) -> Path:
    """Write the tiny synthetic JIGSAWS-layout dataset (:data:`TINY_DATASET`) to ``out``, as
    ``gesturebench data synth`` would, and return ``out``."""
    from gesturebench.commands.data import generate_dataset

    generate_dataset(Path(out), {"seed": seed, **TINY_DATASET})
    return Path(out)


#: The registration capability of a dataset whose class ships a real-layout fixture writer.
FIXTURE_CAPABILITY = capabilities.FIXTURE


def write_fixture(dataset: str, out: Path, **options: Any) -> Path:
    """Write the small real-layout fixture tree of the installed dataset plugin ``dataset``
    (one registered with the capability ``fixture``: its class's ``write_fixture(out,
    **options)``, resolved through the registry, so the kit never imports a plugin) to ``out``
    and return it. Fixtures reproduce the quirks of a release, for loader tests."""
    from gesturebench.errors import GestureBenchError
    from gesturebench.plugins import registry, unknown_message

    reg = registry("datasets")
    able = [e.name for e in reg if FIXTURE_CAPABILITY in e.capabilities]
    if dataset not in able:
        raise GestureBenchError(unknown_message("dataset with a fixture", dataset, able))
    return Path(reg.get(dataset).resolve().write_fixture(Path(out), **options))


def write_tiny_suite(path: Path, encoders: Sequence[str | dict[str, Any]], *,
                     dataset: dict[str, Any], protocol: str | None = None,
                     folds: Sequence[str] = ("B",), head_epochs: int = 2,
                     name: str = "tiny") -> Path:
    """Write a one-experiment suite for ``encoders`` (names or ``{"name": ..., **options}``)
    on ``dataset`` (a suite ``dataset:`` mapping) and return ``path``. ``protocol`` defaults
    to the one a plugin declares the default (within-task evaluation)."""
    import yaml

    from gesturebench.cache import atomic_write_text
    from gesturebench.plugins import registry

    if protocol is None:
        protocol = next(e.name for e in registry("protocols")
                        if capabilities.DEFAULT in e.capabilities)

    suite = {
        "name": name,
        "dataset": dict(dataset),
        "folds": list(folds),
        "seeds": [0],
        "head": {"epochs": head_epochs},  # the head a plugin declares the default
        "extract": {"stride": 1},
        "experiments": [{"name": "encoders", "protocol": protocol,
                         "encoders": [e if isinstance(e, str) else dict(e) for e in encoders]}],
    }
    atomic_write_text(Path(path), yaml.safe_dump(suite, sort_keys=False))
    return Path(path)


try:
    import pytest
except ImportError:  # pragma: no cover - the checks above work without pytest
    pytest = None  # type: ignore[assignment]

if pytest is not None:

    @pytest.fixture(scope="session")
    def tiny_jigsaws_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
        """A tiny synthetic dataset in the JIGSAWS layout (made once per session)."""
        return make_tiny_jigsaws(tmp_path_factory.mktemp("tiny-jigsaws") / "JIGSAWS")

    @pytest.fixture
    def tiny_suite(tmp_path: Path, tiny_jigsaws_root: Path) -> Callable[..., Path]:
        """A function ``tiny_suite(*encoders, protocol="within-task", ...)`` that writes a tiny
        suite on ``tiny_jigsaws_root`` (one task, fold ``B``, a 2-epoch head) and returns its
        path. Encoders are names or ``{"name": ..., **options}`` mappings."""
        from gesturebench.commands.data import generating_dataset

        # read back by the dataset that generated it (the default generator's layout)
        dataset = {"name": generating_dataset().name, "root": str(tiny_jigsaws_root),
                   "tasks": ["Suturing"]}

        def make(*encoders: str | dict[str, Any], **options: Any) -> Path:
            if not encoders:
                raise TypeError("tiny_suite() needs at least one encoder")
            return write_tiny_suite(tmp_path / "suite.yaml", encoders,
                                    **{"dataset": dataset, **options})

        return make

