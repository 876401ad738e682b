"""Weights are keyed by content by default: an encoder that keeps ``Encoder.weights_sha256``
and is given a plain path re-extracts when the file behind that path is replaced."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
from test_trust import ENCODER, HOOKS, _run, _suite

from gesturebench import plugins
from gesturebench.plugins import PluginHost
from gesturebench.testing import make_tiny_jigsaws

#: the trust tests' encoder without its own weights_sha256: the default decides
DEFAULT_DIGEST_ENCODER = ENCODER[:ENCODER.index("    def weights_sha256")]


@pytest.fixture
def plain_encoder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    pkg = tmp_path / "src" / "gbweights_a"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(HOOKS.replace("NAME", "enc-plain")
                                     .replace("PKG", "gbweights_a"))
    (pkg / "enc.py").write_text(DEFAULT_DIGEST_ENCODER.replace("NAME", "enc-plain"))
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    host = PluginHost()
    host.register(importlib.import_module("gbweights_a"), name="gbweights_a", version="0.1")
    plugins.reset(host)
    yield
    plugins.reset()
    for mod in [m for m in sys.modules if m.startswith("gbweights_a")]:
        del sys.modules[mod]


def test_a_replaced_weights_file_behind_a_plain_path_re_extracts(plain_encoder, tmp_path):
    assert "weights_sha256" not in DEFAULT_DIGEST_ENCODER
    weights = tmp_path / "my-weights.npy"
    np.save(weights, np.ones((3, 4)))
    data_root = make_tiny_jigsaws(tmp_path / "JIGSAWS")
    suite = _suite(tmp_path, data_root, {"name": "enc-plain", "weights": str(weights)})
    assert _run(suite, tmp_path, "r1") == ["extract", "fit", "score"]
    assert _run(suite, tmp_path, "r2") == []  # the same file: all cached
    np.save(weights, np.full((3, 4), 2.0))  # the same path, new content
    assert _run(suite, tmp_path, "r3") == ["extract", "fit", "score"]
