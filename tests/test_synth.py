"""The synthetic generator: layout, grammar, determinism, atomic writes, learnability."""

from __future__ import annotations

import hashlib
import json

import cv2
import numpy as np
import pytest

from gesturebench.cli import main
from gesturebench.data.video import count_frames, iter_frames
from gesturebench.errors import GestureBenchError
from gesturebench_jigsaws import synth, synth_params
from gesturebench_jigsaws.jigsaws import JigsawsDataset
from gesturebench_jigsaws.synth import GRAMMARS, SynthParams, generate
from gesturebench_jigsaws.synthetic import SyntheticDataset

SMALL = ["--set", "trials=1", "--set", "min_seconds=14", "--set", "max_seconds=16",
         "--set", "width=80", "--set", "height=60", "--set", "tasks=[Suturing, Knot_Tying]",
         "--quiet"]
TINY = SynthParams(users=2, tasks=("Knot_Tying",), trials=1, min_seconds=4, max_seconds=5,
                   width=48, height=36)


@pytest.fixture(scope="module")
def synth_root(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "out"
    assert main(["data", "synth", str(out), "--set", "seed=3", *SMALL]) == 0
    return out


@pytest.fixture(scope="module")
def inspected(synth_root, tmp_path_factory):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["data", "inspect", "--dataset", "jigsaws", "--root", str(synth_root),
                     "--set", f"cache_root={tmp_path_factory.mktemp('cache')}", "--json"])
    assert code == 0
    return json.loads(buf.getvalue())


def test_inspect_shows_users_tasks_and_grammar(inspected):
    doc = inspected
    assert doc["tasks"] == ["Suturing", "Knot_Tying"] and doc["pool_tasks"] == []
    assert sorted({v["user"] for v in doc["videos"]}) == list("BCDEFGHI")
    assert len(doc["videos"]) == 16
    for v in doc["videos"]:
        used = {s[2] for s in v["segments"]}
        assert used == set(GRAMMARS[v["task"]]), v["id"]  # every grammar gesture, every video
        assert v["segments"][0][0] > 0 and v["segments"][-1][1] < v["n_frames"]  # lead-in, tail
        assert 14 * 10 <= v["n_frames"] <= 16 * 10 + 1 and v["fps"] == 10.0
        starts = [s[0] for s in v["segments"]]
        assert starts == sorted(starts)
    assert doc["task_vocabulary"]["Suturing"] == ["G1", "G2", "G3", "G4", "G5", "G6", "G8",
                                                  "G9", "G10", "G11"]
    assert [f["name"] for f in doc["folds"] if f["task"] == "Knot_Tying"] == list("BCDEFGHI")
    assert doc["warnings"] == []


def test_videos_decode_both_cameras(synth_root, inspected):
    v = inspected["videos"][0]
    for capture in (1, 2):
        path = synth_root / v["task"] / "video" / f"{v['id']}_capture{capture}.avi"
        assert count_frames(path) == v["n_frames"]
    (_, frame), = iter_frames(path, indices=[v["n_frames"] - 1])
    assert frame.shape == (60, 80, 3)
    assert (synth_root / "synthetic.json").is_file()


def _thumbnails(path, n):
    thumbs = np.stack([cv2.resize(f, (8, 6), interpolation=cv2.INTER_AREA)
                       for _, f in iter_frames(path)]).reshape(n, -1).astype(np.float32)
    return thumbs - thumbs.mean(0)  # per-video centring removes the user's background


@pytest.mark.parametrize("task", ["Suturing", "Knot_Tying"])
def test_learnable_on_held_out_users_but_not_trivial(synth_root, tmp_path, task):
    """A nearest-centroid classifier on 8x6-pixel thumbnails, trained on users B-G and tested
    on H and I, must beat chance by far and still be far from perfect."""
    ds = JigsawsDataset(synth_root, tasks=[task], cache_root=tmp_path)
    n_classes = len(ds.vocabulary(task))
    x_tr, y_tr, x_te, y_te = [], [], [], []
    for v in ds.videos():
        labels = ds.labels(v)
        keep = labels >= 0
        x = _thumbnails(v.path, v.n_frames)[keep]
        (x_te if v.user in "HI" else x_tr).append(x)
        (y_te if v.user in "HI" else y_tr).append(labels[keep])
    x_tr, y_tr = np.concatenate(x_tr), np.concatenate(y_tr)
    x_te, y_te = np.concatenate(x_te), np.concatenate(y_te)
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-3
    x_tr, x_te = (x_tr - mu) / sd, (x_te - mu) / sd
    centroids = np.stack([x_tr[y_tr == c].mean(0) for c in range(n_classes)])
    pred = ((x_te[:, None, :] - centroids[None]) ** 2).sum(-1).argmin(1)
    acc = float((pred == y_te).mean())
    majority = float(np.bincount(y_te).max() / y_te.size)
    print(f"{task}: nearest-centroid {acc:.3f}, chance {1 / n_classes:.3f}, majority {majority:.3f}")
    assert acc > max(3.0 / n_classes, 2 * majority), acc
    assert acc < 0.98, acc


def test_deterministic_from_seed(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    generate(a, TINY)
    generate(b, TINY)
    generate(c, SynthParams(**{**TINY.__dict__, "seed": 1}))

    def digest(root):
        return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file()}

    assert digest(a) == digest(b)
    assert digest(a) != digest(c)


def test_users_have_distinct_styles():
    params = SynthParams()
    styles = [synth.user_style(params, i) for i in range(8)]
    means = {tuple(np.round(s.background.reshape(-1, 3).mean(0))) for s in styles}
    assert len(means) == 8
    assert len({round(s.speed, 3) for s in styles}) == 8
    assert len({round(s.noise, 3) for s in styles}) == 8


def test_needle_passing_grammar(tmp_path):
    out = generate(tmp_path / "np", SynthParams(users=1, tasks=("Needle_Passing",), trials=1,
                                                min_seconds=10, max_seconds=10,
                                                width=48, height=36))
    assert len(out["videos"]) == 1
    text = (tmp_path / "np" / "Needle_Passing" / "transcriptions" /
            "Needle_Passing_B001.txt").read_text()
    assert {line.split()[2] for line in text.splitlines()} == set(GRAMMARS["Needle_Passing"])


def test_interrupted_run_leaves_nothing(tmp_path, monkeypatch):
    calls = []
    real = synth.render_trial

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(synth, "render_trial", failing)
    with pytest.raises(KeyboardInterrupt):
        generate(tmp_path / "out", TINY)
    assert list(tmp_path.iterdir()) == []


def test_refuses_non_empty_out(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("x")
    assert main(["data", "synth", str(tmp_path / "out"), "--set", "users=1", "--quiet"]) == 2
    assert "already exists and is not empty" in capsys.readouterr().err
    assert (tmp_path / "out" / "keep.txt").read_text() == "x"


@pytest.mark.parametrize(("change", "match"), [
    ({"users": 0}, "users must be"),
    ({"tasks": ("Peg_Transfer",)}, "unknown task 'Peg_Transfer'"),
    ({"min_seconds": 5, "max_seconds": 2}, "min_seconds <= max_seconds"),
    ({"max_seconds": float("inf")}, r"max_seconds <= 3600.0, got \S+, inf"),
    ({"min_seconds": float("nan")}, "min_seconds <= max_seconds"),
    ({"codec": "H264"}, "codec must be one of"),
    ({"width": 8}, "32x24 to 4096x4096"),
    ({"height": 10**6}, "32x24 to 4096x4096"),
])
def test_bad_params(change, match):
    with pytest.raises(GestureBenchError, match=match):
        SynthParams(**{**TINY.__dict__, **change})


def test_synthetic_dataset_generates_once_into_the_cache(tmp_path, monkeypatch):
    opts = {"users": 2, "tasks": ["Knot_Tying"], "trials": 1, "min_seconds": 4,
            "max_seconds": 5, "width": 48, "height": 36, "cache_root": tmp_path}
    ds = SyntheticDataset(**opts)
    assert ds.synthetic and ds.name == "synthetic"
    assert ds.root.parent.parent == tmp_path / "synthetic"
    assert [v.id for v in ds.videos()] == ["Knot_Tying_B001", "Knot_Tying_C001"]
    assert ds.config()["generator"]["generator"] == synth_params.GENERATOR_VERSION
    assert ds.default_strides == (4, 8, 16)
    monkeypatch.setattr("gesturebench_jigsaws.synthetic.write_tree",
                        lambda *a, **k: pytest.fail("generated twice"))
    again = SyntheticDataset(**opts)
    assert again.root == ds.root and again.config() == ds.config()
    assert [f.name for f in again.folds("Knot_Tying")] == ["B", "C"]
    with pytest.raises(GestureBenchError, match="unknown option 'user'"):
        SyntheticDataset(user=3, cache_root=tmp_path)


def test_synthetic_dataset_explicit_root(tmp_path):
    root = tmp_path / "root"
    opts = {"users": 1, "tasks": "Knot_Tying", "trials": 1, "min_seconds": 4, "max_seconds": 5,
            "width": 48, "height": 36, "cache_root": tmp_path / "c"}
    ds = SyntheticDataset(root=root, **opts)
    assert (root / "Knot_Tying" / "video").is_dir() and ds.warnings == []
    other = SyntheticDataset(root=root, **{**opts, "seed": 9})
    assert any("generated with other parameters" in w for w in other.warnings)


def test_synth_cli_reaches_the_generator_through_the_dataset_plugin(tmp_path, capsys):
    """``data synth`` has no generator of its own: it asks the dataset registered with the
    capability ``generate``, and that generator's option checks apply."""
    assert main(["data", "synth", str(tmp_path / "a"), "--set", "usres=2", "--quiet"]) == 2
    assert "unknown option 'usres' (did you mean 'users'?)" in capsys.readouterr().err
    assert main(["data", "synth", str(tmp_path / "b"), "--dataset", "jigsaws"]) == 2
    assert "unknown generating dataset 'jigsaws'" in capsys.readouterr().err


def test_extra_tasks_are_generated_and_pooled_but_not_served(tmp_path):
    """The demo's layout: Needle Passing is written, read for tuning pools, and has no
    folds unless a suite asks for it with ``tasks:``."""
    opts = {"users": 2, "tasks": ["Knot_Tying"], "extra_tasks": ["Needle_Passing"],
            "trials": 1, "min_seconds": 4, "max_seconds": 5, "width": 48, "height": 36,
            "cache_root": tmp_path}
    ds = SyntheticDataset(**opts)
    assert ds.tasks == ("Knot_Tying",)
    assert [v.task for v in ds.videos()] == ["Knot_Tying"] * 2
    pool = ds.pool_videos()
    assert [v.id for v in pool] == ["Knot_Tying_B001", "Knot_Tying_C001",
                                    "Needle_Passing_B001", "Needle_Passing_C001"]
    assert set(ds.vocabulary("Needle_Passing").ids) == set(GRAMMARS["Needle_Passing"])
    assert len(ds.labels(ds.video("Needle_Passing_B001"))) == pool[2].n_frames
    assert "pool" in ds.config()
    evaluated = SyntheticDataset(**{**opts, "tasks": ["Needle_Passing"]})
    assert [f.name for f in evaluated.folds("Needle_Passing")] == ["B", "C"]
