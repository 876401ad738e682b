"""Is a row's difference from a baseline row real? A paired test over folds, and a bootstrap CI.

With 8 LOUO folds a one-point gap between two encoders is often noise. Each row is compared
with one baseline row of its table, column by column, on the folds both have. The unit is the
fold: the two rows' seed means within a fold are subtracted (seeds share the fold's test
videos, so they are not independent replicates; they enter by averaging, as in the table).

- the p-value is that of an exact two-sided sign-flip test of the mean difference (under the
  null hypothesis each fold's difference is as likely to have either sign): every one of the
  2**n sign patterns is enumerated up to :data:`EXACT_MAX_FOLDS` folds, a fixed-seed random
  sample of them beyond;
- the interval is a percentile bootstrap 95 % confidence interval of the mean difference
  (folds resampled with replacement, fixed seed). With 8 folds it covers the true mean less
  often than 95 % (85 to 90 % on normal data): it is a guide to the size of a difference, the
  p-value is the test.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from gesturebench.errors import GestureBenchError, GestureBenchWarning
from gesturebench.report.table import Cell, Row, Significance, Table

ALPHA = 0.05
#: up to this many folds every sign pattern is enumerated (2**16 = 65536 patterns)
EXACT_MAX_FOLDS = 16
RANDOM_FLIPS = 1 << 16
BOOTSTRAP_RESAMPLES = 10_000
CONFIDENCE = 0.95
_SEED = 20240101  # fixed: a report is reproducible


def sign_flip_p(differences: Sequence[float]) -> tuple[float, bool]:
    """Two-sided p-value of a paired sign-flip test of ``mean(differences) == 0``, and whether
    it is exact (all 2**n patterns) or estimated from random patterns (``(k + 1) / (m + 1)``)."""
    d = np.asarray(differences, dtype=np.float64)
    n = len(d)
    if n == 0:
        return 1.0, True
    observed = abs(d.mean())
    tolerance = 1e-9 * max(1.0, observed)  # ties within rounding count as "as extreme"
    if n <= EXACT_MAX_FOLDS:
        patterns = np.arange(1 << n, dtype=np.int64)[:, None] >> np.arange(n) & 1
        means = np.abs(((1 - 2 * patterns) * d).mean(axis=1))
        return float(np.mean(means >= observed - tolerance)), True
    rng = np.random.default_rng(_SEED)
    signs = rng.choice((-1.0, 1.0), size=(RANDOM_FLIPS, n))
    hits = int(np.sum(np.abs((signs * d).mean(axis=1)) >= observed - tolerance))
    return (hits + 1) / (RANDOM_FLIPS + 1), False


def bootstrap_ci(differences: Sequence[float], confidence: float = CONFIDENCE,
                 resamples: int = BOOTSTRAP_RESAMPLES, seed: int = _SEED) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``differences`` (resampled with
    replacement)."""
    d = np.asarray(differences, dtype=np.float64)
    if len(d) == 0:
        raise ValueError("no differences to resample")
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(resamples, len(d)))].mean(axis=1)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def compare_cells(cell: Cell, baseline: Cell, baseline_label: str) -> Significance | None:
    """The test of ``cell`` against ``baseline`` on the folds both have (``None``: none)."""
    base = dict(zip(baseline.folds, baseline.values, strict=True))
    diffs = [v - base[f] for f, v in zip(cell.folds, cell.values, strict=True) if f in base]
    if not diffs:
        return None
    p, exact = sign_flip_p(diffs)
    low, high = bootstrap_ci(diffs)
    return Significance(baseline=baseline_label, n=len(diffs), mean_difference=float(
        np.mean(diffs)), p=p, ci_low=low, ci_high=high, exact=exact, alpha=ALPHA)


def _baseline_row(table: Table, wanted: str | None) -> Row | None:
    rows = [r for r in table.rows if r.computed and any(c.folds for c in r.cells.values())]
    if wanted is None:
        return rows[0] if rows else None
    return next((r for r in rows if r.label == wanted), None)


def with_significance(table: Table, baseline: str | None) -> Table:
    """``table`` with every computed row's cells tested against the ``baseline`` row (its
    label; ``None``: the table's first row with values). A table without that row is
    returned unchanged."""
    base = _baseline_row(table, baseline)
    if base is None:
        return table
    rows = []
    for row in table.rows:
        if not row.computed or row is base:
            rows.append(row)
            continue
        cells = {}
        for key, cell in row.cells.items():
            other = base.cells.get(key)
            test = None
            if other is not None and cell.folds and other.folds and not (cell.seen or
                                                                         other.seen):
                test = compare_cells(cell, other, base.label)
            cells[key] = replace(cell, test=test) if test is not None else cell
        rows.append(replace(row, cells=cells))
    return replace(table, rows=tuple(rows), baseline=base.label)


def apply_significance(tables: Sequence[Table], baseline: str | None) -> list[Table]:
    """Every table tested against its ``baseline`` row; a named baseline that no table has is
    a user error (one line, with the row labels there are)."""
    out = [with_significance(t, baseline) for t in tables]
    if baseline is not None and not any(t.baseline for t in out):
        from gesturebench.plugins import did_you_mean

        labels = sorted({r.label for t in tables for r in t.rows if r.computed})
        raise GestureBenchError(f"--significance {baseline!r}: no table has a row with this "
                                f"label{did_you_mean(baseline, labels)} (rows: "
                                f"{', '.join(labels) or 'none'})")
    if not any(sum(r.computed for r in t.rows) > 1 for t in out):
        warnings.warn("--significance: no table has two rows of this run to compare; nothing "
                      "was tested", GestureBenchWarning, stacklevel=2)
    return out


__all__ = ["ALPHA", "apply_significance", "bootstrap_ci", "compare_cells", "sign_flip_p",
           "with_significance"]
