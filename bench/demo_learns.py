"""What a finished demo run learned: Table 1 against the majority-class baseline, tuning's effect.

For every Table 1 cell (encoder × task × fold): the frame accuracy, the accuracy of always
predicting the fold's most frequent training gesture (on the same labelled frames, at the same
stride), and the margin; for each Bridge-Prompt encoder and task, whether any metric differs
from its untuned CLIP's. Also the run's wall time from its manifest.

    gesturebench run suites/demo.yaml --out runs/demo
    .venv/bin/python bench/demo_learns.py runs/demo          # figures/demo.md

It reads results and the (cached, generated) dataset only; it runs no model.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gesturebench import create_dataset
from gesturebench.cache import atomic_write_text
from gesturebench.results import load_results

HERE = Path(__file__).resolve().parent
PAIRS = (("BP-ViT", "CLIP-ViT"), ("BP-ResNet50", "CLIP-ResNet50"))


def majority(ds: Any, fold: Any, stride: int) -> float:
    train = np.concatenate([ds.labels(ds.video(v))[::stride] for v in fold.train])
    test = np.concatenate([ds.labels(ds.video(v))[::stride] for v in fold.test])
    train, test = train[train >= 0], test[test >= 0]
    return 100.0 * float(np.mean(test == np.bincount(train).argmax()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "figures" / "demo.md")
    args = parser.parse_args()
    manifest = json.loads((args.run_dir / "manifest.json").read_text())
    suite = yaml.safe_load(Path(manifest["suite_file"]).read_text())
    dcfg = {k: v for k, v in suite["dataset"].items() if k != "name"}
    ds = create_dataset(suite["dataset"]["name"], **dcfg)
    stride = suite["extract"]["stride"]
    rows, worst = [], np.inf
    metrics: dict[tuple[str, str], dict[str, list[float]]] = {}
    for doc in load_results(args.run_dir):
        cell = doc["cell"]
        if cell["table"] != "1":
            continue
        (fold,) = [f for f in ds.folds(cell["task"]) if f.name == cell["fold"]]
        base = majority(ds, fold, stride)
        acc = doc["metrics"]["pooled"]["acc"]
        worst = min(worst, acc - base)
        rows.append((cell["encoder_label"], cell["task"], cell["fold"], acc, base))
        for key, value in doc["metrics"]["pooled"].items():
            metrics.setdefault((cell["encoder_label"], cell["task"]), {}).setdefault(
                key, []).append(value)
    lines = [f"Demo run `{args.run_dir}`: {manifest['seconds'] / 60:.1f} min wall "
             f"({len(manifest['cells'])} cells).", "",
             "| encoder | task | fold | acc | majority | margin |", "|:--|:--|:--|--:|--:|--:|"]
    for label, task, fold, acc, base in sorted(rows):
        lines.append(f"| {label} | {task} | {fold} | {acc:.2f} | {base:.2f} | "
                     f"{acc - base:+.2f} |")
    lines += ["", f"Smallest margin over the majority baseline: {worst:+.2f} points.", ""]
    for tuned, untuned in PAIRS:
        for task in sorted({t for _, t in metrics}):
            a, b = metrics.get((tuned, task)), metrics.get((untuned, task))
            if a is None or b is None:
                continue
            differ = sorted(k for k in a if not np.allclose(a[k], b.get(k, [])))
            lines.append(f"- {tuned} vs {untuned}, {task}: "
                         + (f"differs in {', '.join(differ)}" if differ else "identical"))
    text = "\n".join(lines) + "\n"
    atomic_write_text(args.out, text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
