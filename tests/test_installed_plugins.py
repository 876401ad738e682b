"""A plugin's key covers the code that is installed, however it was installed.

A regular install is fingerprinted from its distribution's ``RECORD`` (the sha256 pip wrote for
every file), a source tree or editable install from its files; so a reinstall of changed code
at the same version re-keys its stages, with no version bump.
"""

from __future__ import annotations

import base64
import hashlib
import importlib
import subprocess
import sys
from pathlib import Path

import pytest
from test_trust import ENCODER, HOOKS, _run, _suite

from gesturebench import plugins
from gesturebench.code_fingerprint import package_fingerprint
from gesturebench.plugins import PluginHost
from gesturebench.testing import make_tiny_jigsaws


def _record_line(site: Path, path: Path) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(path.read_bytes()).digest())
    return f"{path.relative_to(site).as_posix()},sha256={digest.rstrip(b'=').decode()}," \
           f"{path.stat().st_size}"


def _fake_install(site: Path, package: str, code: str) -> Path:
    """What ``pip install`` leaves: the package plus a dist-info whose RECORD hashes it."""
    pkg = site / package
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text(code)
    info = site / f"{package}-0.1.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {package}\nVersion: 0.1\n")
    lines = [_record_line(site, pkg / "__init__.py"), _record_line(site, info / "METADATA"),
             f"{package}-0.1.dist-info/RECORD,,"]
    (info / "RECORD").write_text("\n".join(lines) + "\n")
    return pkg


def test_a_regular_install_is_fingerprinted_from_its_record(tmp_path, monkeypatch) -> None:
    site = tmp_path / "site-packages"
    pkg = _fake_install(site, "gbrecord_a", "X = 1\n")
    monkeypatch.syspath_prepend(str(site))
    first = package_fingerprint("gbrecord_a")
    assert first is not None
    (pkg / "__init__.py").write_text("X = 2\n")  # edited behind pip's back: RECORD says X = 1
    assert package_fingerprint("gbrecord_a") == first
    _fake_install(site, "gbrecord_a", "X = 3\n")  # a reinstall, same version
    assert package_fingerprint("gbrecord_a") not in (None, first)


def test_a_source_tree_is_fingerprinted_from_its_files(tmp_path, monkeypatch) -> None:
    pkg = tmp_path / "src" / "gbsource_a"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    first = package_fingerprint("gbsource_a")
    (pkg / "__init__.py").write_text("X = 22\n")
    second = package_fingerprint("gbsource_a")
    assert second not in (None, first)
    # a C source (or data file) the package reads is code too; its bytecode cache is not
    (pkg / "kernel.c").write_text("int f(void) { return 1; }\n")
    third = package_fingerprint("gbsource_a")
    assert third != second
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "__init__.cpython-311.pyc").write_bytes(b"\0" * 8)
    assert package_fingerprint("gbsource_a") == third


PYPROJECT = """
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "gbinstalled-enc"
version = "0.1.0"

[project.entry-points.gesturebench]
gbinstalled = "gbinstalled"

[tool.setuptools]
packages = ["gbinstalled"]
"""


def _pip_install(src: Path, target: Path) -> None:
    """``pip install .`` (not editable) into ``target``, offline and quick."""
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--no-index", "--upgrade", "--target", str(target),
                    str(src)], check=True, capture_output=True, timeout=300)


def _host_of_installed(target: Path) -> None:
    """A fresh process's view: the plugin found by its entry point in ``target``, imported
    anew."""
    for mod in [m for m in sys.modules if m.startswith("gbinstalled")]:
        del sys.modules[mod]
    importlib.invalidate_caches()
    host = PluginHost()
    assert host.versions()["gbinstalled"] == "0.1.0"
    plugins.reset(host)


@pytest.mark.slow
def test_a_reinstalled_plugin_at_the_same_version_reruns_its_stages(tmp_path, monkeypatch):
    src = tmp_path / "src"
    pkg = src / "gbinstalled"
    pkg.mkdir(parents=True)
    (src / "pyproject.toml").write_text(PYPROJECT)
    (pkg / "__init__.py").write_text(HOOKS.replace("NAME", "enc-installed")
                                     .replace("PKG", "gbinstalled"))
    (pkg / "enc.py").write_text(ENCODER.replace("NAME", "enc-installed"))
    target = tmp_path / "site-packages"
    _pip_install(src, target)
    assert (target / "gbinstalled" / "enc.py").is_file()
    monkeypatch.syspath_prepend(str(target))
    monkeypatch.setenv("GESTUREBENCH_WEIGHTS", str(tmp_path / "weights"))
    data_root = make_tiny_jigsaws(tmp_path / "JIGSAWS")
    try:
        _host_of_installed(target)
        suite = _suite(tmp_path, data_root, "enc-installed")
        assert _run(suite, tmp_path, "r1") == ["extract", "fit", "score"]
        _host_of_installed(target)
        assert _run(suite, tmp_path, "r2") == []  # nothing changed: all cached
        enc = pkg / "enc.py"
        enc.write_text(enc.read_text().replace("* self.scale", "* self.scale * 2"))
        _pip_install(src, target)  # the same version 0.1.0, not editable
        _host_of_installed(target)
        assert _run(suite, tmp_path, "r3") == ["extract", "fit", "score"]
    finally:
        plugins.reset()
        for mod in [m for m in sys.modules if m.startswith("gbinstalled")]:
            del sys.modules[mod]
