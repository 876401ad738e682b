"""A bidirectional GRU head: per-frame gesture logits from a video's feature sequence.

One GRU reads the whole video in both directions, so every frame's prediction sees its past
and its future; a linear layer turns each step into class logits. It trains with
cross-entropy for a fixed number of epochs, one video per step, and keeps the last epoch's
weights: a head never selects a model on test videos.
"""

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gesturebench.cache import atomic_write_bytes
from gesturebench.errors import GestureBenchError
from gesturebench.interfaces import Head


class GRUTagger(nn.Module):
    """``(1, T, in_dim)`` features -> ``(1, T, num_classes)`` logits."""

    def __init__(self, in_dim: int, num_classes: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.gru = nn.GRU(in_dim, hidden, num_layers=layers, batch_first=True,
                          bidirectional=True)
        self.out = nn.Linear(2 * hidden, num_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.gru(x)[0])


class GRUHead(Head):
    """The core calls ``GRUHead(in_dim=..., num_classes=..., **suite_options)``."""

    def __init__(self, in_dim: int, num_classes: int, hidden: int = 64, layers: int = 1,
                 epochs: int = 20, lr: float = 1e-3) -> None:
        if min(in_dim, num_classes, hidden, layers, epochs) < 1 or lr <= 0:
            raise GestureBenchError(f"gru: sizes and epochs must be >= 1 and lr > 0; got "
                                    f"hidden={hidden}, layers={layers}, epochs={epochs}, "
                                    f"lr={lr}")
        self._config = {"in_dim": in_dim, "num_classes": num_classes, "hidden": hidden,
                        "layers": layers, "epochs": epochs, "lr": lr}
        # Cheap to build: the planner builds a head once to read its config().
        self.net = self._fresh_net(seed=0)

    def _fresh_net(self, seed: int) -> GRUTagger:
        c = self._config
        with torch.random.fork_rng(devices=[]):  # seeded, and the caller's RNG is untouched
            torch.manual_seed(seed)
            return GRUTagger(c["in_dim"], c["num_classes"], c["hidden"], c["layers"])

    def config(self) -> dict[str, Any]:
        # Every hyper-parameter, defaults included: it keys the fit stage, so a changed
        # default re-fits.
        return dict(self._config)

    def fit(self, features: Sequence[np.ndarray], labels: Sequence[np.ndarray], *,
            seed: int = 0, device: str = "cpu", progress: Any = None) -> dict[str, Any]:
        # features[i]: (T_i, in_dim) float32; labels[i]: (T_i,) int64 in 0..num_classes-1.
        # device: a torch device string ("cpu", "cuda"); progress: a rich Progress or None.
        epochs = self._config["epochs"]
        self.net = self._fresh_net(seed).to(device).train()
        optimiser = torch.optim.Adam(self.net.parameters(), lr=self._config["lr"])
        videos = [(torch.as_tensor(f, dtype=torch.float32, device=device)[None],
                   torch.as_tensor(y, dtype=torch.long, device=device))
                  for f, y in zip(features, labels, strict=True)]
        order = torch.Generator().manual_seed(seed)  # the video order follows the seed too
        task = progress.add_task("fit gru", total=epochs) if progress is not None else None
        loss = torch.zeros(())
        for _ in range(epochs):
            for i in torch.randperm(len(videos), generator=order).tolist():
                x, y = videos[i]
                loss = nn.functional.cross_entropy(self.net(x)[0], y)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
            if task is not None:
                progress.advance(task)
        if task is not None:
            progress.remove_task(task)
        self.net.eval()
        return {"epochs": epochs, "videos": len(videos), "last_loss": float(loss.detach())}

    @torch.inference_mode()
    def predict(self, features: Sequence[np.ndarray], *, device: str = "cpu") -> list[np.ndarray]:
        net = self.net.to(device).eval()
        return [net(torch.as_tensor(f, dtype=torch.float32, device=device)[None])[0]
                .argmax(-1).cpu().numpy().astype(np.int64) for f in features]

    def save(self, path: Path) -> None:
        # path is a file (head.pt inside the fit stage's cache entry); write it atomically.
        buffer = io.BytesIO()
        state = {k: v.cpu() for k, v in self.net.state_dict().items()}
        torch.save({"config": self._config, "state": state}, buffer)
        atomic_write_bytes(Path(path), buffer.getvalue())

    def load(self, path: Path) -> None:
        saved = torch.load(path, map_location="cpu", weights_only=True)
        if saved["config"] != self._config:
            raise GestureBenchError(f"{path}: saved by a gru head with other options "
                                    f"({saved['config']}, not {self._config})")
        self.net.load_state_dict(saved["state"])
