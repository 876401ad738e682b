"""``report --significance``: the sign-flip p-values against a direct enumeration, the bootstrap
interval's coverage on generated data, and the marks in every format."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gesturebench.errors import GestureBenchError
from gesturebench.report import csv as report_csv
from gesturebench.report import render, significance
from gesturebench.report.significance import apply_significance, bootstrap_ci, sign_flip_p
from gesturebench.report.table import Cell, Column, Row, Table


def enumerated_p(d: list[float]) -> float:
    """The textbook definition: the share of all 2**n sign patterns whose |mean| is at least
    the observed one."""
    observed = abs(sum(d) / len(d))
    hits = 0
    patterns = list(itertools.product((1, -1), repeat=len(d)))
    for signs in patterns:
        hits += abs(sum(s * x for s, x in zip(signs, d, strict=True)) / len(d)) >= \
            observed - 1e-12
    return hits / len(patterns)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_p_matches_direct_enumeration(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        d = list(rng.normal(0.5, 1.0, n))
        p, exact = sign_flip_p(d)
        assert exact
        assert p == pytest.approx(enumerated_p(d), abs=1e-12)


def test_p_with_ties_and_zeros_matches_enumeration():
    for d in ([1.0, 1.0, -1.0, 2.0, 0.0], [0.0, 0.0, 0.0], [3.0, -3.0, 3.0, -3.0],
              [0.5, 0.25, 0.25, 0.5, 1.0, -0.5]):
        assert sign_flip_p(d)[0] == pytest.approx(enumerated_p(d), abs=1e-12)


def test_p_of_known_cases():
    assert sign_flip_p([1.0] * 8)[0] == pytest.approx(2 / 256)  # all folds one way
    assert sign_flip_p([2.0, -2.0])[0] == 1.0
    assert sign_flip_p([])[0] == 1.0


def test_many_folds_use_random_patterns_close_to_the_exact_p(monkeypatch):
    d = [1.0, 0.5, -0.25, 2.0, 1.5, -0.5, 0.75, 1.25]
    exact = enumerated_p(d)
    monkeypatch.setattr(significance, "EXACT_MAX_FOLDS", 4)
    p, is_exact = sign_flip_p(d)
    assert not is_exact
    assert p == pytest.approx(exact, abs=0.01)


@pytest.mark.parametrize("n, low, high", [(8, 0.80, 0.96), (30, 0.89, 0.99)])
def test_bootstrap_interval_coverage_on_generated_data(n, low, high):
    """Percentile bootstrap: near 95 % with many folds, below with 8 (85 to 90 %, as known)."""
    rng = np.random.default_rng(7)
    true_mean, trials = 1.5, 300
    hits = 0
    for i in range(trials):
        d = rng.normal(true_mean, 2.0, n)
        lo, hi = bootstrap_ci(d, resamples=2000, seed=i)
        assert lo <= d.mean() <= hi
        hits += lo <= true_mean <= hi
    assert low <= hits / trials <= high


def _table() -> Table:
    cols = (Column("T", "acc"), Column("T", "edit"))
    folds = tuple(f"F{i}" for i in range(1, 9))

    def cell(values):
        return Cell(values=tuple(values), folds=folds, n_seeds=(2,) * 8)

    base = Row("CLIP", "clip", {"T/acc": cell([50.0] * 8), "T/edit": cell([40.0 + i for i in
                                                                             range(8)])})
    better = Row("BP", "bp", {"T/acc": cell([52.0 + 0.1 * i for i in range(8)]),
                              "T/edit": cell([40.0 + i + (-1) ** i for i in range(8)])})
    return Table(id="t", title="Test", columns=cols, rows=(base, better))


def test_significance_marks_cells_and_explains_the_mark():
    (table,) = apply_significance([_table()], "CLIP")
    bp = table.rows[1]
    acc, edit = bp.cells["T/acc"].test, bp.cells["T/edit"].test
    assert acc.n == 8 and acc.p == pytest.approx(2 / 256) and acc.significant
    assert acc.ci_low <= acc.mean_difference <= acc.ci_high and acc.ci_low > 0
    assert edit.p == pytest.approx(1.0) and not edit.significant
    assert table.rows[0].cells["T/acc"].test is None  # the baseline is not tested
    md = render([table], "markdown")
    line = next(x for x in md.splitlines() if x.startswith("| BP"))
    assert line.count("\\*") == 1 and "**52.35** ± 0.24\\*" in line
    assert "differs from the baseline row CLIP" in md and "exact sign-flip" in md
    tex = render([table], "latex")
    assert "$\\mathbf{52.35}\\pm0.24^{*}$" in tex
    assert "seeds averaged within each fold first" in tex
    rows = report_csv.rows(table)
    tested = [r for r in rows if r["row"] == "BP" and r["metric"] == "acc"]
    assert {r["baseline"] for r in tested} == {"CLIP"}
    assert float(tested[0]["p"]) == pytest.approx(2 / 256)


def test_default_baseline_is_the_first_row_and_unknown_label_is_an_error():
    (table,) = apply_significance([_table()], None)
    assert table.baseline == "CLIP"
    with pytest.raises(GestureBenchError, match="no table has a row"):
        apply_significance([_table()], "nope")


def test_only_common_folds_are_paired():
    t = _table()
    short = Cell(values=(60.0, 61.0), folds=("F1", "F2"), n_seeds=(1, 1))
    rows = (t.rows[0], Row("X", "x", {"T/acc": short}))
    (table,) = apply_significance([Table(id="t", title="T", columns=t.columns, rows=rows)],
                                  "CLIP")
    test = table.rows[1].cells["T/acc"].test
    assert test.n == 2 and test.mean_difference == pytest.approx(10.5)
    assert test.p == pytest.approx(0.5) and not test.significant


def test_a_run_with_no_two_rows_to_compare_says_nothing_was_tested():
    from dataclasses import replace

    from gesturebench.errors import GestureBenchWarning

    lone = replace(_table(), rows=_table().rows[:1])
    with pytest.warns(GestureBenchWarning, match="no table has two rows of this run to "
                                                 "compare; nothing was tested"):
        apply_significance([lone], None)
