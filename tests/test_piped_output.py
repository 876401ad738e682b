"""Off a terminal, tables and plans are printed unwrapped, so ``grep`` finds whole lines."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import yaml


def _gesturebench(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gesturebench.cli", *args], env=env,
                          capture_output=True, text=True, timeout=300)


def test_a_piped_plan_keeps_every_cell_on_one_line(tiny_suite, tmp_path) -> None:
    path = tiny_suite("clip-rn50")
    suite = yaml.safe_load(path.read_text())
    long_name = "a-very-long-experiment-name-that-would-wrap-at-eighty-columns-" + "x" * 60
    suite["experiments"][0]["name"] = long_name
    path.write_text(yaml.safe_dump(suite))
    env = {**os.environ, "GESTUREBENCH_CACHE": str(tmp_path / "cache"), "COLUMNS": "80"}
    plain = _gesturebench("run", str(path), "--dry-run", env=env)
    assert plain.returncode == 0, plain.stderr
    cells = json.loads(_gesturebench("run", str(path), "--dry-run", "--json",
                                     env=env).stdout)["cells"]
    lines = plain.stdout.splitlines()
    assert cells and all(any(c["cell"] in line for line in lines) for c in cells)
    assert max(len(line) for line in lines) > 120  # not cut at the 80 columns rich assumes


def test_a_piped_table_is_not_wrapped(tmp_path) -> None:
    env = {**os.environ, "COLUMNS": "80"}
    out = _gesturebench("plugins", env=env)
    assert out.returncode == 0, out.stderr
    summaries = [line for line in out.stdout.splitlines() if "│" in line or "|" in line]
    # a wrapped table shows a row's overflow on lines whose first column is empty
    assert summaries and not any(line.lstrip("│| ").startswith("│") for line in summaries)
