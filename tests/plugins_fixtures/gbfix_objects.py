"""Small plugin objects for the plugin and kit tests, and deliberately broken variants.

Each broken variant breaks exactly one promise, so a kit check that lets it through is wrong.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gesturebench.interfaces import (
    UNLABELED,
    Dataset,
    Encoder,
    EncoderSpec,
    Executor,
    Fold,
    FoldPlan,
    Gesture,
    Head,
    Protocol,
    TuningPlan,
    Video,
    Vocabulary,
)

# --------------------------------------------------------------------------------------------
# Encoders
# --------------------------------------------------------------------------------------------


class FixtureEncoder(Encoder):
    """Average-pool each frame to 2x2, then a random linear map (seeded by torch's RNG)."""

    def __init__(self, dim: int = 6, input_size: int = 8, frames_per_clip: int = 1) -> None:
        self.dim = dim
        self.spec = EncoderSpec(name="fixture-encoder", feature_dim=dim, input_size=input_size,
                                mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25), weights="random",
                                frames_per_clip=frames_per_clip)
        pool: torch.nn.Module = (torch.nn.AdaptiveAvgPool2d(2) if frames_per_clip == 1
                                 else torch.nn.AdaptiveAvgPool3d((1, 2, 2)))
        self._module = torch.nn.Sequential(pool, torch.nn.Flatten(), torch.nn.Linear(12, dim))

    @property
    def module(self) -> torch.nn.Module:
        return self._module

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return self._module(batch)

    def config(self) -> dict[str, Any]:
        return {"dim": self.dim, "input_size": self.spec.input_size,
                "frames_per_clip": self.spec.frames_per_clip}


class FileWeightsEncoder(FixtureEncoder):
    """Loads its linear map from ``weights`` (a ``.npy`` file) and keeps the default
    ``weights_sha256()``, which hashes the file's content."""

    def __init__(self, weights: str = "random") -> None:
        super().__init__()
        self.spec = replace(self.spec, weights=weights)
        if weights != "random":
            w = torch.tensor(np.load(weights), dtype=torch.float32).reshape(6, 12)
            with torch.no_grad():
                self._module[2].weight.copy_(w)


class PathDigestEncoder(FileWeightsEncoder):
    """Hashes the path string: a replaced file behind the same path keeps its key."""

    def weights_sha256(self) -> str:
        import hashlib

        return hashlib.sha256(self.spec.weights.encode()).hexdigest()


class BuildOnceDigestEncoder(FileWeightsEncoder):
    """Hashes something fixed, whatever the file: stale for any replaced file."""

    def weights_sha256(self) -> str:
        return "0" * 64


class WrongDimEncoder(FixtureEncoder):
    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return super().encode(batch)[:, :-1]


class BatchDependentEncoder(FixtureEncoder):
    """Centres features on the batch mean: the features of a frame depend on its neighbours."""

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        out = super().encode(batch)
        return out - out.mean(0, keepdim=True)


class NoisyEncoder(FixtureEncoder):
    """Random noise at every call, like dropout left in train mode."""

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        out = super().encode(batch)
        return out + 0.1 * torch.randn(out.shape)


class UnseededEncoder(FixtureEncoder):
    """Initialises its weights from an unseeded generator: two builds never agree."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        generator = torch.Generator()
        generator.seed()
        with torch.no_grad():
            for p in self._module.parameters():
                p.copy_(torch.randn(p.shape, generator=generator))


class NonFiniteEncoder(FixtureEncoder):
    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        out = super().encode(batch)
        out[0, 0] = float("nan")
        return out


class InPlaceEncoder(FixtureEncoder):
    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return super().encode(batch.mul_(2))


class IntegerEncoder(FixtureEncoder):
    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        return super().encode(batch).round().long()


class PathConfigEncoder(FixtureEncoder):
    def config(self) -> dict[str, Any]:
        return {**super().config(), "weights": Path("/weights.pt")}


class CountingConfigEncoder(FixtureEncoder):
    """config() records how often encode() ran: it describes the use, not the encoder."""

    calls = 0

    def encode(self, batch: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        return super().encode(batch)

    def config(self) -> dict[str, Any]:
        return {**super().config(), "calls": self.calls}


class NameDigestEncoder(FixtureEncoder):
    def weights_sha256(self) -> str:
        return "random"


class NoModuleEncoder(FixtureEncoder):
    @property
    def module(self) -> torch.nn.Module:
        raise NotImplementedError


def with_spec(cls: type[FixtureEncoder], **changes: Any) -> Callable[..., FixtureEncoder]:
    """A factory for ``cls`` whose spec has ``changes`` (e.g. a bad ``tuning``)."""

    def build() -> FixtureEncoder:
        encoder = cls()
        encoder.spec = replace(encoder.spec, **changes)
        return encoder

    return build


# --------------------------------------------------------------------------------------------
# Heads
# --------------------------------------------------------------------------------------------


class CentroidHead(Head):
    """Nearest class mean of the features (seeded jitter on the means, to exercise seeds)."""

    def __init__(self, in_dim: int, num_classes: int, jitter: float = 0.05) -> None:
        self.in_dim, self.num_classes = in_dim, num_classes
        self._config = {"in_dim": in_dim, "num_classes": num_classes, "jitter": jitter}
        self.means = np.zeros((num_classes, in_dim), dtype=np.float32)

    def _rng(self, seed: int) -> np.random.Generator:
        return np.random.default_rng(seed)

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        x = np.concatenate(features)
        y = np.concatenate(labels)
        for c in range(self.num_classes):
            if (y == c).any():
                self.means[c] = x[y == c].mean(0)
        self.means += self._config["jitter"] * self._rng(seed).standard_normal(
            self.means.shape).astype(np.float32)
        return {"frames": int(len(y))}

    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        return [((f[:, None, :] - self.means[None]) ** 2).sum(-1).argmin(1).astype(np.int64)
                for f in features]

    def save(self, path: Path) -> None:
        buffer = io.BytesIO()
        np.save(buffer, self.means)
        Path(path).write_bytes(buffer.getvalue())

    def load(self, path: Path) -> None:
        self.means = np.load(io.BytesIO(Path(path).read_bytes()))


class ShortPredictionHead(CentroidHead):
    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        return [p[:-1] for p in super().predict(features)]


class FloatPredictionHead(CentroidHead):
    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        return [p.astype(np.float32) for p in super().predict(features)]


class UnseededHead(CentroidHead):
    def _rng(self, seed: int) -> np.random.Generator:
        return np.random.default_rng()  # ignores the seed


class ForgetfulHead(CentroidHead):
    """Saves a file but load() does not restore the state."""

    def load(self, path: Path) -> None:
        Path(path).read_bytes()


# --------------------------------------------------------------------------------------------
# Datasets
# --------------------------------------------------------------------------------------------

_VOCABULARY = Vocabulary(tuple(Gesture(f"G{i}", f"gesture number {i}", f"Gesture {i}")
                               for i in (1, 2, 3)))


class FixtureDataset(Dataset):
    """Two tasks, users B-D, one 20-frame trial each, LOUO folds; nothing on disk."""

    name = "fixture-dataset"
    synthetic = True

    def __init__(self, root: str | None = None, tasks: Sequence[str] | None = None) -> None:
        self._tasks = tuple(tasks or ("Knot_Tying", "Suturing"))
        self.root = root

    @property
    def tasks(self) -> tuple[str, ...]:
        return self._tasks

    def videos(self) -> list[Video]:
        return sorted((Video(f"{t}_{u}001", t, u, "001", Path(f"/nowhere/{t}_{u}001.avi"),
                             30.0, 20) for t in self._tasks for u in "BCD"),
                      key=lambda v: v.id)

    def labels(self, video: Video) -> np.ndarray:
        labels = np.full(video.n_frames, UNLABELED, dtype=np.int64)
        labels[2:9], labels[9:15], labels[15:18] = 0, 2, 1
        return labels

    def vocabulary(self, task: str) -> Vocabulary:
        return _VOCABULARY

    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        ids = [v.id for v in self.videos() if v.task == task]
        return [Fold(u, task, tuple(i for i in ids if i[-4] != u),
                     tuple(i for i in ids if i[-4] == u)) for u in "BCD"]

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "tasks": list(self._tasks)}


class UnsortedDataset(FixtureDataset):
    def videos(self) -> list[Video]:
        return super().videos()[::-1]


class ShortLabelsDataset(FixtureDataset):
    def labels(self, video: Video) -> np.ndarray:
        return super().labels(video)[:-1]


class OutOfRangeLabelsDataset(FixtureDataset):
    def labels(self, video: Video) -> np.ndarray:
        labels = super().labels(video)
        labels[5] = len(_VOCABULARY)
        return labels


class LeakyFoldsDataset(FixtureDataset):
    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        return [replace(f, train=f.train + f.test[:1]) for f in super().folds(task, scheme)]


class EmptyTestFoldDataset(FixtureDataset):
    def folds(self, task: str, scheme: str | None = None) -> list[Fold]:
        return [replace(f, test=()) if f.name == "C" else f for f in super().folds(task, scheme)]


class EmptyVocabularyDataset(FixtureDataset):
    def vocabulary(self, task: str) -> Vocabulary:
        return Vocabulary(())


# --------------------------------------------------------------------------------------------
# Protocol and executor
# --------------------------------------------------------------------------------------------


class FixtureProtocol(Protocol):
    """Every fold of every task, no tuning."""

    name = "fixture-protocol"

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        return [FoldPlan(f"{task}/{fold.name}", task, fold, None, axes=dict(options))
                for task in tasks for fold in dataset.folds(task)
                if folds is None or fold.name in folds]


class LeakyProtocol(FixtureProtocol):
    """Tunes on every video of the task, the fold's test videos too."""

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        return [replace(fp, tuning=TuningPlan(fp.task, fp.fold.train + fp.fold.test, None,
                                              held_out=fp.fold.test) if tunes else None)
                for fp in super().plan(dataset, tasks=tasks, folds=folds, tunes=tunes,
                                       options=options)]


class DeafProtocol(FixtureProtocol):
    """Plans every fold whatever ``folds`` selects."""

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        return super().plan(dataset, tasks=tasks, folds=None, tunes=tunes, options=options)


class OwnFoldsProtocol(FixtureProtocol):
    """One fold of its own per task, ``all-but-B``, declared through ``fold_names``."""

    def fold_names(self, dataset: Dataset, task: str) -> list[str]:
        return ["all-but-B"]

    def plan(self, dataset: Dataset, *, tasks: Sequence[str], folds: Sequence[str] | None,
             tunes: bool, options: Mapping[str, Any]) -> list[FoldPlan]:
        out = []
        for task in tasks:
            b = next(f for f in dataset.folds(task) if f.name == "B")
            fold = Fold("all-but-B", task, b.train, b.test, scheme="own")
            if folds is None or fold.name in folds:
                out.append(FoldPlan(f"{task}/{fold.name}", task, fold, None))
        return out


class UndeclaredFoldsProtocol(OwnFoldsProtocol):
    """Makes its own folds but leaves ``fold_names`` at the dataset's: no suite selects them."""

    def fold_names(self, dataset: Dataset, task: str) -> list[str]:
        return Protocol.fold_names(self, dataset, task)


class SerialExecutor(Executor):
    """Runs stages in order in this process; a stage whose dependency failed is not run."""

    def __init__(self, **options: Any) -> None:
        self.options = options

    def run(self, stages: Sequence[Any], work: Callable[[Any], Any],
            on_done: Callable[[Any, str | None], None] | None = None) -> dict[str, str]:
        failed: dict[str, str] = {}
        for stage in stages:
            broken = [d for d in stage.deps if d in failed]
            if broken:
                failed[stage.id] = f"dependency {broken[0]} failed"
            else:
                try:
                    work(stage)
                except Exception as exc:
                    failed[stage.id] = f"{type(exc).__name__}: {exc}"
            if on_done is not None:
                on_done(stage, failed.get(stage.id))
        return failed
