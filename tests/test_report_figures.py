"""``report --plots`` timelines and confusion matrices, and ``report --format html``: on a
small run folder written here (result files and predictions files, as the runner writes them),
and the page in a real headless Chromium where one is installed."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from gesturebench.cli import main
from gesturebench.report import build_tables, load_report_results
from gesturebench.report.confusion import confusion_counts, row_normalised
from gesturebench.report.palette import gesture_colours
from gesturebench.report.timelines import VideoChoice, runs, write_timelines
from gesturebench.run.segmentations import VideoSegmentation, predictions_file, read_segmentations

CLASSES = ["G1", "G2", "G3"]
TEXTS = ["reaching for needle", "positioning needle", "pushing needle through tissue"]
FOLDS = {"B": ["T_B001", "T_B002", "T_B003"], "C": ["T_C001", "T_C002", "T_C003"]}


def _truth(n: int = 60) -> np.ndarray:
    return np.repeat(np.arange(3), n // 3).astype(np.int16)


def write_run(root: Path) -> Path:
    """Two conditions × two folds × two seeds of one task: condition ``good`` predicts the
    truth, ``bad`` always G2; their accuracies differ on every fold."""
    rng = np.random.default_rng(0)
    for cond, acc in (("good", 90.0), ("bad", 33.0)):
        for fold, videos in FOLDS.items():
            for seed in (0, 1):
                key = f"{cond}{fold}{seed}".encode().hex().ljust(64, "0")
                arrays = {"classes": np.array(CLASSES), "texts": np.array(TEXTS),
                          "videos": np.array(videos), "fps": np.full(len(videos), 30.0)}
                for i, _ in enumerate(videos):
                    truth = _truth()
                    arrays[f"frames_{i}"] = (np.arange(len(truth)) * 2 + 30).astype(np.int32)
                    arrays[f"truth_{i}"] = truth
                    arrays[f"prediction_{i}"] = truth if cond == "good" else np.ones_like(truth)
                path = root / predictions_file(key)
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savez(path, **arrays)
                value = acc + rng.normal(0, 1) + (fold == "C")
                cell = {"experiment": "enc", "table": None, "protocol": "within-task",
                        "encoder": cond, "encoder_label": cond, "head": "mstcn++",
                        "dataset": "synthetic", "task": "T", "fold": fold, "seed": seed,
                        "axes": {}, "condition": f"within-task/{cond}"}
                doc = {"schema_version": 2, "suite": "figs", "cell": cell,
                       "cell_key": key, "upstream": {"score": key, "fit": "f" * 64},
                       "weights_sha256": "ab" * 32, "versions": {"gesturebench": "0.1.0"},
                       "metrics": {"pooled": {"acc": value, "edit": value - 5}},
                       "synthetic": True, "predictions": predictions_file(key)}
                out = root / "results" / "enc" / cond / "T" / f"fold={fold}" / f"seed={seed}"
                out.mkdir(parents=True, exist_ok=True)
                (out / "result.json").write_text(json.dumps(doc))
    return root


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("figs") / "run")


def test_runs_follow_labels_and_gaps():
    frames = np.array([0, 2, 4, 6, 20, 22])
    labels = np.array([1, 1, 2, 2, 2, 0])
    video = VideoSegmentation("v", frames, labels, labels, fps=2.0)
    assert runs(video, labels) == [(0.0, 2.0, 1), (2.0, 2.0, 2), (10.0, 1.0, 2), (11.0, 1.0, 0)]


def test_confusion_is_row_normalised_over_frames():
    counts = confusion_counts([(np.array([0, 0, 0, 1]), np.array([0, 1, 1, 1]))], 3)
    assert counts.tolist() == [[1, 2, 0], [0, 1, 0], [0, 0, 0]]
    m = row_normalised(counts)
    assert m[0].tolist() == pytest.approx([1 / 3, 2 / 3, 0]) and m[2].tolist() == [0, 0, 0]


def test_experiments_of_one_table_share_their_timelines():
    from gesturebench.report.load import parse_result
    from gesturebench.report.timelines import figure_group

    def result(table, experiment):
        cell = {"experiment": experiment, "table": table, "protocol": "p", "encoder": "x",
                "head": "h", "dataset": "d", "task": "T", "fold": "B", "seed": 0,
                "condition": "p/x"}
        return parse_result({"schema_version": 2, "cell": cell, "metrics": {"pooled": {}}},
                            Path("r.json"))

    assert figure_group(result("3", "a")) == figure_group(result("3", "b")) == "table3"
    assert figure_group(result(None, "a")) == "a"
    assert figure_group(result("open-vocabulary", "a")) == "open-vocabulary"


def test_video_choice():
    vids = ["v10", "v2", "v1"]
    assert VideoChoice.parse(None).pick(vids) == ["v1", "v2"]
    assert VideoChoice.parse("all").pick(vids) == ["v1", "v2", "v10"]
    assert VideoChoice.parse("v10,nope").pick(vids) == ["v10"]


def test_colours_are_consistent_and_distinct():
    a = gesture_colours(["G2", "G10", "G1", "unlabeled"])
    b = gesture_colours(["G1", "G2", "G10"])
    assert a["G1"] == b["G1"] and len({a["G1"], a["G2"], a["G10"], a["unlabeled"]}) == 4


def _has_colour(png: Path, hex_colour: str) -> bool:
    image = imread(png)[..., :3]
    rgb = np.array([int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    return bool((np.abs(image - rgb).max(axis=-1) < 0.02).sum() > 50)


def test_plots_write_timelines_and_confusion_matrices(run_dir, tmp_path, capsys):
    out = tmp_path / "plots"
    assert main(["report", str(run_dir), "--plots", str(out), "--format", "csv"]) == 0
    timelines = sorted(p.relative_to(out).as_posix() for p in (out / "timelines").rglob("*.png"))
    assert timelines == [f"timelines/enc/T/fold={f}/T_{f}00{i}.png" for f in "BC"
                         for i in (1, 2)]  # the default: the first 2 videos per fold
    confusion = sorted(p.name for p in (out / "confusion").rglob("*.png"))
    assert confusion == ["bad.png", "good.png"]
    colours = gesture_colours(CLASSES)
    for gesture in CLASSES:  # every gesture of the ground truth is drawn in its colour
        assert _has_colour(out / timelines[0], colours[gesture])
    one = write_timelines(load_report_results(run_dir), tmp_path / "one", VideoChoice.parse("T_C003"))
    assert [p.name for p in one] == ["T_C003.png"]


def test_predictions_file_round_trip(run_dir):
    result = next(r for r in load_report_results(run_dir) if r.encoder == "bad")
    seg = read_segmentations(result.predictions)
    assert seg.classes == tuple(CLASSES) and seg.texts[0] == TEXTS[0]
    assert set(seg.videos[0].prediction.tolist()) == {1}


def test_predictions_path_cannot_leave_the_run_folder(tmp_path, capsys):
    run = write_run(tmp_path / "run")
    victim = next((run / "results").rglob("result.json"))
    doc = json.loads(victim.read_text())
    doc["predictions"] = "../../etc/passwd"
    victim.write_text(json.dumps(doc))
    assert main(["report", str(run)]) == 2
    assert "predictions" in capsys.readouterr().err


@pytest.mark.parametrize("damage", [b"", b"not a zip", b"PK\x03\x04truncated"])
@pytest.mark.parametrize("outputs", [("--plots", "figs"), ("--format", "html", "--out", "page"),
                                     ("--format", "csv", "--out", "tables/", "--plots", "figs")])
def test_a_damaged_predictions_file_is_one_line_and_nothing_is_written(tmp_path, capsys,
                                                                       damage, outputs):
    run = write_run(tmp_path / "run")
    victim = sorted((run / "predictions").iterdir())[3]
    victim.write_bytes(damage)
    code = main(["report", str(run), *[str(tmp_path / o) if o in ("figs", "page", "tables/")
                                       else o for o in outputs]])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {victim}: not a "
                                                             "predictions file"), err
    for name in ("figs", "page", "tables"):
        assert not (tmp_path / name).exists() or not any((tmp_path / name).rglob("*"))


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tables, self.images, self.links, self.details = 0, [], [], 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tables += tag == "table"
        self.details += tag == "details"
        if tag == "img":
            self.images.append(a.get("src", ""))
        for name in ("href", "src"):
            if name in a and tag != "img":
                self.links.append(a[name])


def html_report(run: Path, out: Path, *extra: str) -> Path:
    assert main(["report", str(run), "--format", "html", "--out", f"{out}/", *extra]) == 0
    return out / "index.html"


@pytest.fixture(scope="module")
def page(run_dir, tmp_path_factory):
    return html_report(run_dir, tmp_path_factory.mktemp("html"), "--significance", "bad")


def test_html_page_is_self_contained(run_dir, page):
    text = page.read_text()
    parsed = _Page()
    parsed.feed(text)
    tables = build_tables(load_report_results(run_dir))
    assert parsed.tables == len(tables) == 1
    # box plots + 4 timelines + 2 confusion matrices, all embedded
    assert len(parsed.images) == 7 and all(s.startswith("data:image/png;base64,")
                                           for s in parsed.images)
    assert all(link.startswith(("#", "data:")) for link in parsed.links), parsed.links
    assert not re.search(r"(?i)(https?:)?//[a-z0-9.-]+\.[a-z]{2,}/", text.replace(
        "data:", ""))  # nothing fetched from anywhere
    # provenance on demand: each computed number opens on its result files and stage keys
    assert parsed.details >= 4 and "fold=B/seed=1/result.json" in text
    assert "weights sha256" in text and "p = " in text and "bootstrap 95% CI" in text
    # significance: good differs from bad on every fold (2 folds: p = 0.5, so no mark), and
    # the caption explains the marker all the same
    assert "differs from the baseline row bad" in text


def test_html_marks_significant_cells(tmp_path):
    from gesturebench.report.html import render_table
    from gesturebench.report.significance import apply_significance

    run = write_run(tmp_path / "run")
    for path in (run / "results").rglob("result.json"):  # 8 folds' worth: copy B and C
        doc = json.loads(path.read_text())
        for k in range(3):
            new = json.loads(json.dumps(doc))
            new["cell"]["fold"] = f"{doc['cell']['fold']}{k}"
            target = path.parents[1] / f"fold={new['cell']['fold']}" / path.parent.name
            target.mkdir(parents=True, exist_ok=True)
            (target / "result.json").write_text(json.dumps(new))
    (table,) = apply_significance(build_tables(load_report_results(run)), "bad")
    text = render_table(table)
    assert text.count('class="sig"') == 2  # good's Acc. and Edit: p = 2/256
    assert "differs from the baseline row bad" in text


def test_html_puts_published_values_beside_and_options_are_checked(tmp_path, capsys):
    fixture = Path(__file__).parent / "fixtures" / "results" / "run_a"
    assert main(["report", str(fixture), "--format", "html", "--reference", "paper"]) == 0
    text = capsys.readouterr().out  # on stdout: the tables only
    assert "<td class=\"row\">3DResNet [paper]</td>" in text and "3DResNet Δ" in text
    assert main(["report", str(fixture), "--videos", "2"]) == 2
    assert "--videos applies to --plots" in capsys.readouterr().err
    assert main(["report", str(fixture), "--plots", str(tmp_path), "--videos", "0"]) == 2


def test_a_misspelt_video_is_refused_before_anything_is_drawn(run_dir, tmp_path, capsys):
    out = tmp_path / "png"
    assert main(["report", str(run_dir), "--plots", str(out), "--videos", "T_B001,T_C02"]) == 2
    err = capsys.readouterr().err
    assert "--videos: 'T_C02' is not a test video of this run (did you mean 'T_C002'?)" in err
    assert "T_B001, T_B002, T_B003, T_C001, T_C002, T_C003" in err and not out.exists()
    assert main(["report", str(run_dir), "--plots", str(out), "--videos", "T_B001,T_C002"]) == 0
    assert sorted(p.name for p in out.rglob("T_*.png")) == ["T_B001.png", "T_C002.png"]


CHROMIUM_SKIP = "no chromium (Debian: apt-get install chromium; .ci/run installs it)"


@pytest.fixture(scope="module")
def browser():
    from headless_browser import Browser, find_chromium

    executable = find_chromium()
    if executable is None:
        pytest.skip(CHROMIUM_SKIP)
    with Browser(executable) as b:
        yield b


#: In the page: every table and image, and whether each is drawn.
CHECK = """JSON.stringify({
  tables: Array.from(document.querySelectorAll("table.results")).map(t => ({
    id: t.dataset.table, rows: t.tBodies[0].rows.length,
    w: t.getBoundingClientRect().width, h: t.getBoundingClientRect().height})),
  images: Array.from(document.images).map(i => ({
    ok: i.complete && i.naturalWidth > 0, w: i.getBoundingClientRect().width,
    alt: i.alt}))
})"""


def test_html_renders_in_a_headless_browser(browser, run_dir, page, tmp_path):
    """Every table and image of the page is drawn, nothing is broken, the console is clean.
    ``GESTUREBENCH_HTML_RUN``: report that run folder instead (CI: a real run);
    ``GESTUREBENCH_ARTIFACTS``: keep the screenshot there."""
    run = run_dir
    if os.environ.get("GESTUREBENCH_HTML_RUN"):
        run = Path(os.environ["GESTUREBENCH_HTML_RUN"])
        page = html_report(run, tmp_path / "html", "--significance")
    tables = build_tables(load_report_results(run))
    artifacts = Path(os.environ.get("GESTUREBENCH_ARTIFACTS") or tmp_path)
    artifacts.mkdir(parents=True, exist_ok=True)
    if artifacts != tmp_path:  # CI keeps the page beside its screenshot
        shutil.copyfile(page, artifacts / "index.html")
    shot = artifacts / "html-report.png"
    report = browser.open(page.resolve().as_uri(), CHECK, shot)
    found = json.loads(report.value)
    assert report.errors == []
    assert [t["id"] for t in found["tables"]] == [t.id for t in tables]
    assert all(t["rows"] > 0 and t["w"] > 0 and t["h"] > 0 for t in found["tables"])
    assert found["images"] and all(i["ok"] and i["w"] > 0 for i in found["images"]), \
        [i["alt"] for i in found["images"] if not i["ok"]]
    assert imread(io.BytesIO(shot.read_bytes())).shape[:2] == (1000, 1400)
    print(f"screenshot: {shot}")


def test_browser_check_sees_a_broken_image(browser, tmp_path):
    """The check can fail: a page with a missing image and a script error is caught."""
    page = tmp_path / "broken.html"
    page.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
                    '<table class="results" data-table="x"><tbody><tr><td>1</td></tr></tbody>'
                    '</table><img src="missing.png" alt="gone">'
                    '<script>console.error("boom")</script></body></html>')
    report = browser.open(page.as_uri(), CHECK)
    found = json.loads(report.value)
    assert [i["ok"] for i in found["images"]] == [False]
    assert any("boom" in e for e in report.errors)
    assert any("missing.png" in e or "ERR_FILE_NOT_FOUND" in e for e in report.errors)
