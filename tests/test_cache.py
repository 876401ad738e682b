"""The content-addressed store: keys, atomic entries, checksums, failure leaves nothing."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from gesturebench.cache import Cache, atomic_folder, atomic_write_json, canonical_json, content_key
from gesturebench.errors import GestureBenchError


def test_keys_are_content_hashes_independent_of_order():
    assert content_key({"a": 1, "b": [1, 2]}) == content_key({"b": [1, 2], "a": 1})
    assert content_key({"a": 1}) != content_key({"a": 2})
    assert canonical_json({"p": Path("/x"), "t": (1, 2)}) == '{"p":"/x","t":[1,2]}'
    with pytest.raises(TypeError):
        content_key({"f": object()})


def test_array_round_trip_and_counters(tmp_path):
    cache = Cache(tmp_path)
    key = content_key("x")
    assert cache.get_array("features", key) is None
    cache.put_array("features", key, np.arange(6, dtype=np.float16).reshape(3, 2), {"v": 1})
    out = cache.get_array("features", key)
    assert out.dtype == np.float16 and out.shape == (3, 2)
    assert cache.meta("features", key) == {"v": 1}
    assert cache.stats["features.miss"] == 1 and cache.stats["features.hit"] == 1
    assert cache.stats["features.write"] == 1


def test_damaged_entry_is_detected_and_removed(tmp_path):
    cache = Cache(tmp_path)
    key = content_key("y")
    path = cache.put_array("features", key, np.ones((4, 4), np.float32))
    raw = bytearray(path.read_bytes())
    raw[-1] ^= 0xFF
    path.write_bytes(bytes(raw))
    assert cache.get_array("features", key) is None
    assert cache.stats["features.corrupt"] == 1
    assert not cache.exists("features", key)


def test_failed_writer_leaves_nothing(tmp_path):
    cache = Cache(tmp_path)
    key = content_key("z")
    with pytest.raises(RuntimeError), cache.writer("heads", key) as d:
        (d / "half.pt").write_bytes(b"partial")
        raise RuntimeError("killed")
    assert not cache.exists("heads", key)
    assert not cache.path("heads", key).exists()
    assert not any((tmp_path / "tmp").iterdir())


def test_atomic_write_has_normal_permissions(tmp_path):
    target = tmp_path / "sub" / "doc.json"
    atomic_write_json(target, {"a": 1})
    assert target.read_text().strip() == '{\n  "a": 1\n}'
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in target.parent.iterdir()] == ["doc.json"]


def test_a_link_is_written_through_and_a_pipe_in_place(tmp_path):
    """``--out`` may name a link, or a pipe or device (``/dev/stdout``): the file a link names
    is replaced and the link kept, and a pipe is written to, never replaced by a plain file
    (as root, a rename over ``/dev/full`` would replace the device)."""
    import stat
    import threading

    from gesturebench.cache import atomic_write_text

    target, link = tmp_path / "real.tex", tmp_path / "link.tex"
    link.symlink_to(target)  # dangling: the write creates what it names
    atomic_write_text(link, "first")
    atomic_write_text(link, "second")
    assert link.is_symlink() and target.read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.tex", "real.tex"]

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    atomic_write_text(fifo, "through the pipe")
    reader.join(timeout=30)
    assert got == [b"through the pipe"] and stat.S_ISFIFO(fifo.lstat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.tex", "pipe", "real.tex"]


def test_a_folder_is_written_whole_or_not_at_all(tmp_path):
    out = tmp_path / "tree"
    with pytest.raises(RuntimeError), atomic_folder(out) as scratch:
        (scratch / "half.txt").write_text("x")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []  # no out, no scratch left
    with atomic_folder(out) as scratch:
        (scratch / "a.txt").write_text("1")
    assert [p.name for p in out.iterdir()] == ["a.txt"]
    with pytest.raises(GestureBenchError, match="synth: .*tree already exists and is not empty"), \
            atomic_folder(out, what="synth"):
        pass
    with atomic_folder(out, overwrite=True) as scratch:
        (scratch / "b.txt").write_text("2")
    assert [p.name for p in out.iterdir()] == ["b.txt"]  # replaced, not merged
    assert [p.name for p in tmp_path.iterdir()] == ["tree"]
