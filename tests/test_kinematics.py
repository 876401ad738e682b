"""The ``jigsaws-kinematics`` encoder: column groups, alignment to the dataset's frames,
standardisation on the fold's training users only (recomputed here), signal, and its suite."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gesturebench import create_dataset
from gesturebench.cache import Cache
from gesturebench.cli import main
from gesturebench.data.clips import make_tuning_data
from gesturebench.errors import DataError, GestureBenchError, GestureBenchWarning
from gesturebench.interfaces import TuningPlan, Video
from gesturebench.results import load_results
from gesturebench.run.runner import plan_suite, run_plan
from gesturebench.testing import check_plugin_is_lazy
from gesturebench_kinematics.columns import GROUPS
from gesturebench_kinematics.encoder import KinematicsEncoder, kinematics_path, read_kinematics

ROOT = Path(__file__).resolve().parents[1]
HEAD = "{name: mstcn++, epochs: 1, num_f_maps: 8, num_layers_pg: 3, num_layers_r: 2, num_r: 1}"


def test_column_groups():
    assert GROUPS["all"] == list(range(76))
    assert GROUPS["psm_position"] == [38, 39, 40, 57, 58, 59]  # both instruments' tips
    assert GROUPS["mtm_gripper"] == [18, 37]
    assert len(GROUPS["psm_rotation"]) == 18 and len(GROUPS["mtm_velocity"]) == 12
    assert sorted(GROUPS["psm"] + GROUPS["mtm"]) == GROUPS["all"]
    assert KinematicsEncoder(groups=["psm_position", "psm_gripper"],
                             standardise="none").spec.feature_dim == 8


def _kinematics_tree(tmp_path: Path, rows: int) -> tuple[Path, Path]:
    path = kinematics_path("Suturing_B001", root=tmp_path)
    path.parent.mkdir(parents=True)
    values = np.zeros((rows, 76))
    values[:, 0] = np.arange(rows)
    np.savetxt(path, values, fmt="%.3f")
    return path, tmp_path / "Suturing" / "video" / "Suturing_B001_capture1.avi"


def _video(path: Path, n_frames: int) -> Video:
    return Video("Suturing_B001", "Suturing", "B", "001", path, 30.0, n_frames)


def test_alignment_trims_clamps_and_warns(tmp_path):
    kin, video = _kinematics_tree(tmp_path, rows=10)
    enc = KinematicsEncoder(standardise="none", tolerance=2)  # next to the video
    with pytest.warns(GestureBenchWarning, match="10 kinematics rows for the video's 8 "
                                                 "frames; trimmed"):
        assert enc.encode_video(_video(video, 8))[:, 0].tolist() == list(range(8))
    with pytest.warns(GestureBenchWarning, match="the last row repeated"):
        assert enc.encode_video(_video(video, 12))[:, 0].tolist() == [*range(10), 9, 9]
    with pytest.raises(DataError, match=f"{kin}: 10 kinematics rows for the video's 13 "
                                        r"decodable frames \(3 short; tolerance 2\)"):
        enc.encode_video(_video(video, 13))
    assert enc.encode_video(_video(video, 10), stride=3)[:, 0].tolist() == [0, 3, 6, 9]
    kin.write_text(kin.read_text() + "1 2 3\n")
    with pytest.raises(DataError, match=f"{kin}:11: 3 values, expected 76"):
        read_kinematics(kin)
    with pytest.raises(GestureBenchError, match="needs the fold's tune stage"):
        KinematicsEncoder().encode_video(_video(video, 10))


def test_generated_kinematics_have_one_row_per_frame(tiny_jigsaws_root, tmp_path):
    ds = create_dataset("jigsaws", root=str(tiny_jigsaws_root), cache_root=str(tmp_path))
    for v in ds.videos():
        rows = read_kinematics(kinematics_path(v.id, video_path=v.path))
        assert rows.shape == (v.n_frames, 76)
        assert np.isfinite(rows).all()


def _suite(tmp_path: Path, root: Path, encoders: str, name: str = "kin") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"""\
name: {name}
dataset: {{name: jigsaws, root: "{root}", tasks: [Suturing]}}
folds: [B]
head: {HEAD}
extract: {{stride: 2}}
experiments:
  - name: within
    protocol: within-task
    encoders: {encoders}
""")
    return path


def test_standardisation_uses_the_training_users_only(tiny_jigsaws_root, tmp_path,
                                                      monkeypatch):
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    suite = _suite(tmp_path, tiny_jigsaws_root, "[{name: jigsaws-kinematics, groups: [psm]}]")
    _, plan = plan_suite(suite, device="cpu")
    run_dir = tmp_path / "run"
    assert run_plan(plan, run_dir=run_dir, cache=Cache(), device="cpu", progress=False) == 0
    (doc,) = load_results(run_dir)
    assert doc["tuning"]["users"] == ["C", "D"] and doc["cell"]["fold"] == "B"
    cache = Cache()
    stats = json.loads((cache.get("tuned", doc["upstream"]["tune"]) / "weights.pt").read_text())
    ds = create_dataset("jigsaws", root=str(tiny_jigsaws_root), tasks=["Suturing"],
                        cache_root=str(tmp_path / "cache"))
    cols = GROUPS["psm"]

    def rows(users: str) -> np.ndarray:
        return np.concatenate([read_kinematics(kinematics_path(v.id, video_path=v.path))[:, cols]
                               for v in ds.videos() if v.user in users])

    train = rows("CD")
    std = train.std(axis=0)
    assert np.allclose(stats["mean"], train.mean(axis=0))
    assert np.allclose(stats["std"], np.where(std < 1e-8, 1.0, std))
    assert not np.allclose(stats["mean"], rows("BCD").mean(axis=0))  # the test user matters
    test = ds.video("Suturing_B001")
    features = cache.get_array("features", doc["features"][test.id])
    expected = (rows("B")[::2] - train.mean(axis=0)) / np.where(std < 1e-8, 1.0, std)
    np.testing.assert_allclose(features, expected.astype(np.float16), rtol=1e-3, atol=1e-3)


def test_kinematics_carry_the_gestures(tiny_jigsaws_root, tmp_path):
    """Nearest class means of the standardised kinematics, learned on users C and D,
    label user B's frames far above chance: the generator's kinematics follow its gestures."""
    ds = create_dataset("jigsaws", root=str(tiny_jigsaws_root), tasks=["Suturing"],
                        cache_root=str(tmp_path))
    fold = next(f for f in ds.folds("Suturing") if f.name == "B")
    enc = KinematicsEncoder()
    data = make_tuning_data(ds, TuningPlan("Suturing", fold.train, None, held_out=fold.test),
                            size=enc.spec.input_size)
    enc.tune(data, tmp_path / "work")

    def frames(ids: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        xs = [enc.encode_video(ds.video(v)).astype(np.float32) for v in ids]
        ys = [ds.labels(ds.video(v)) for v in ids]
        x, y = np.concatenate(xs), np.concatenate(ys)
        return x[y >= 0], y[y >= 0]

    x, y = frames(fold.train)
    classes = np.unique(y)
    means = np.stack([x[y == c].mean(axis=0) for c in classes])
    xt, yt = frames(fold.test)
    predicted = classes[np.argmin(((xt[:, None] - means[None]) ** 2).sum(-1), axis=1)]
    assert (predicted == yt).mean() > 5 / len(classes)  # chance is 1 / len(classes)


def test_options_are_checked_at_their_line_and_the_plugin_is_lazy(tmp_path, capsys):
    assert check_plugin_is_lazy("gesturebench_kinematics") == {"encoders": ["jigsaws-kinematics"]}
    suite = _suite(tmp_path, tmp_path, "\n      - {name: jigsaws-kinematics, groups: [psm_pos]}")
    assert main(["validate", str(suite)]) == 2
    err = capsys.readouterr().err
    assert f"{suite}:10:" in err and "unknown column group 'psm_pos'" in err


def test_kinematics_suite_plans_without_data(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("JIGSAWS_ROOT", raising=False)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    path = ROOT / "suites" / "kinematics.yaml"
    _, plan = plan_suite(path, dry_run=True, device="cpu")
    assert not plan.data_available
    by_encoder: dict[str, int] = {}
    for cell in plan.cells:
        by_encoder[cell.doc["encoder_label"]] = by_encoder.get(cell.doc["encoder_label"], 0) + 1
    assert by_encoder == {label: 16 for label in ("CLIP-ViT", "BP-ViT", "Kinematics",
                                                  "CLIP-ViT+Kinematics", "BP-ViT+Kinematics")}
    assert main(["run", str(path), "--dry-run", "--out", str(tmp_path / "run")]) == 0
    assert "planned from the dataset catalogue" in capsys.readouterr().out


def _executed(run_dir: Path, plan) -> dict[str, list[str]]:
    done = json.loads((run_dir / "manifest.json").read_text())["executed_stages"]
    out: dict[str, list[str]] = {}
    for sid in done:
        out.setdefault(plan.stages[sid].kind, []).append(sid)
    return out


@pytest.mark.parametrize("root", [False, True], ids=["next-to-the-video", "root"])
def test_editing_a_kinematics_file_reruns_exactly_the_stages_that_read_it(
        tiny_jigsaws_root, tmp_path, monkeypatch, root):
    """With or without ``root``: the edited file's video re-keys its kinematics features
    (and the tune stages that standardise on it); the other videos' features, and every
    stage of an encoder that does not read the file, stay cached."""
    import shutil

    data = tmp_path / "JIGSAWS"
    shutil.copytree(tiny_jigsaws_root, data)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    at = f", root: {data}" if root else ""
    suite = _suite(tmp_path, data, f"[{{name: jigsaws-kinematics, standardise: none, "
                                   f"groups: [psm]{at}, label: raw}}, "
                                   f"{{name: jigsaws-kinematics, groups: [psm]{at}, label: z}}, "
                                   f"{{name: jigsaws-kinematics, groups: [mtm], standardise: "
                                   f"none{at}, label: other}}]")
    _, plan = plan_suite(suite, device="cpu")
    cache = Cache()
    assert run_plan(plan, run_dir=tmp_path / "run1", cache=cache, device="cpu",
                    progress=False) == 0
    edited = kinematics_path("Suturing_C001", root=data)
    rows = read_kinematics(edited)
    rows[:, GROUPS["psm"]] = 0.0  # zero the columns two of the encoders read
    np.savetxt(edited, rows, fmt="%.4f")
    _, again = plan_suite(suite, device="cpu")
    assert run_plan(again, run_dir=tmp_path / "run2", cache=cache, device="cpu",
                    progress=False) == 0
    executed = _executed(tmp_path / "run2", again)
    by_label = {c.doc["encoder_label"]: c.upstream for c in again.cells}
    # an encoder that reads the file reruns; "other" reads it too (other columns), so its
    # features of C re-key, as a file's content keys whatever reads it
    assert sorted(executed) == ["extract", "fit", "score", "tune"]
    assert executed["tune"] == [by_label["z"].tune]
    assert sorted(executed["extract"]) == sorted(u.extract for u in by_label.values())
    raw = again.stages[by_label["raw"].extract]
    assert cache.meta("extracted", raw.id)["computed"] == 1  # C's features only
    old = {c.doc["encoder_label"]: c.upstream for c in plan.cells}
    assert {v for v, k in by_label["raw"].features.items()
            if k != old["raw"].features[v]} == {"Suturing_C001"}
    assert all(k != old["z"].features[v] for v, k in by_label["z"].features.items())


def test_non_finite_kinematics_are_refused_at_their_line(tmp_path):
    kin, _ = _kinematics_tree(tmp_path, rows=4)
    lines = kin.read_text().splitlines()
    fields = lines[2].split()
    fields[5] = "nan"
    lines[2] = " ".join(fields)
    kin.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=f"{kin}:3: non-finite value 'nan' in column 6"):
        read_kinematics(kin)


def test_the_demo_has_a_kinematics_experiment():
    from gesturebench.suite.model import load_suite

    suite = load_suite(ROOT / "suites" / "demo.yaml").config
    (exp,) = [e for e in suite.experiments if e.name == "video-kinematics"]
    assert [e.name for e in exp.encoders] == ["jigsaws-kinematics",
                                              "clip-vit-b16+jigsaws-kinematics"]
    assert exp.encoders[1].combine is not None


@pytest.mark.slow
def test_the_demo_has_kinematics_and_combined_cells(tmp_path, monkeypatch):
    """The demo plans a kinematics row (its own per-fold standardisation) and a combined one
    whose CLIP-ViT part is table 1's extraction, shared rather than redone."""
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    _, plan = plan_suite(ROOT / "suites" / "demo.yaml", dry_run=True, device="cpu")
    cells = [c for c in plan.cells if c.doc["experiment"] == "video-kinematics"]
    labels = {c.doc["encoder_label"] for c in cells}
    assert labels == {"Kinematics", "CLIP-ViT+Kinematics"}
    assert {c.doc["fold"] for c in cells} == {"B", "C"}
    kin = [c for c in cells if c.doc["encoder_label"] == "Kinematics"]
    assert all(plan.stages[c.upstream.tune].spec.mode == "standardise" for c in kin)
    table1 = {(c.doc["fold"], c.doc["task"]): c.upstream.extract for c in plan.cells
              if c.doc["experiment"] == "table1-jigsaws-encoders"
              and c.doc["encoder_label"] == "CLIP-ViT"}
    for c in cells:
        if c.doc["encoder_label"] == "CLIP-ViT+Kinematics":
            join = plan.stages[c.upstream.extract]
            assert table1[(c.doc["fold"], "Suturing")] in join.deps


def test_a_non_finite_training_value_fails_its_cells_naming_its_file_and_line(
        tiny_jigsaws_root, tmp_path, monkeypatch):
    import shutil

    data = tmp_path / "JIGSAWS"
    shutil.copytree(tiny_jigsaws_root, data)
    monkeypatch.setenv("GESTUREBENCH_CACHE", str(tmp_path / "cache"))
    bad = kinematics_path("Suturing_C001", root=data)
    lines = bad.read_text().splitlines()
    fields = lines[6].split()
    fields[40] = "inf"
    lines[6] = " ".join(fields)
    bad.write_text("\n".join(lines) + "\n")
    suite = _suite(tmp_path, data, "[{name: jigsaws-kinematics, groups: [psm]}]")
    _, plan = plan_suite(suite, device="cpu")
    assert run_plan(plan, run_dir=tmp_path / "run", cache=Cache(), device="cpu",
                    progress=False) == 1
    (doc,) = load_results(tmp_path / "run", include_failed=True)
    assert doc["status"] == "failed"
    assert f"{bad}:7: non-finite value 'inf' in column 41" in doc["error"]


def test_extract_reads_kinematics_and_keys_them_by_content(tiny_jigsaws_root, tmp_path, capsys):
    """``gesturebench extract`` gives a no-pixels encoder's own signal (nothing decoded), and
    an edited kinematics file is extracted again, not served from the cache."""
    root = tmp_path / "JIGSAWS"
    shutil.copytree(tiny_jigsaws_root, root)
    args = ["extract", "--encoder", "jigsaws-kinematics", "--option", "standardise=none",
            "--option", "groups=[psm_position]", "--dataset", "jigsaws", "--root", str(root),
            "--task", "Suturing", "--cache", str(tmp_path / "cache"), "--quiet", "--export",
            str(tmp_path / "out")]
    assert main(args) == 0, capsys.readouterr().err
    assert " 0 from the cache" in capsys.readouterr().err
    ds = create_dataset("jigsaws", root=str(root), tasks=["Suturing"],
                        cache_root=str(tmp_path / "c"))
    video = ds.videos()[0]
    kin = kinematics_path(video.id, video_path=video.path)
    exported = np.load(tmp_path / "out" / f"{video.id}.npy")
    cols = GROUPS["psm_position"]
    assert np.array_equal(exported, read_kinematics(kin)[:video.n_frames, cols].astype(np.float16))
    rows = kin.read_text().splitlines()
    kin.write_text("\n".join(" ".join("1.0" for _ in r.split()) for r in rows) + "\n")
    assert main(args) == 0
    assert "1 extracted" in capsys.readouterr().err
    assert np.load(tmp_path / "out" / f"{video.id}.npy")[0].tolist() == [1.0] * len(cols)


def test_kinematics_text_faults_name_the_file_and_line(tmp_path):
    kin, _ = _kinematics_tree(tmp_path, rows=3)
    lines = kin.read_bytes().splitlines(keepends=True)
    kin.write_bytes(b"\xef\xbb\xbf" + b"".join(lines))  # a byte-order mark is fine
    assert read_kinematics(kin).shape == (3, 76)
    kin.write_bytes(lines[0] + lines[1] + b"0.5 \xe9" + lines[2][4:])
    with pytest.raises(DataError, match=rf"^{kin}:3: not UTF-8 text \(byte 0xe9\); expected a "
                                        "kinematics file$"):
        read_kinematics(kin)
