"""Summaries of evaluator records: means with 95 % confidence intervals, omega-tracking quality."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from math import comb

import numpy as np

# two-sided 95 % Student t quantiles by degrees of freedom (1..30); normal beyond
_T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (t distribution; 0 for one value)."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1:
        return float(v[0]), 0.0
    t = _T95[len(v) - 2] if len(v) - 1 <= len(_T95) else 1.96
    return float(v.mean()), float(t * v.std(ddof=1) / np.sqrt(len(v)))


def permutation_pvalue(a: Sequence[float], b: Sequence[float], max_splits: int = 200_000, seed: int = 0) -> float:
    """Two-sided permutation test of equal means: the share of relabelings of a + b into groups of len(a) and
    len(b) whose |mean difference| is at least the observed one (exact when there are at most ``max_splits``
    relabelings, else that many random ones)."""
    x = np.concatenate([np.asarray(a, dtype=float), np.asarray(b, dtype=float)])
    n, k = len(x), len(a)
    obs = abs(np.mean(x[:k]) - np.mean(x[k:]))
    total = x.sum()

    def diff(idx) -> float:
        s = x[list(idx)].sum()
        return abs(s / k - (total - s) / (n - k))

    if comb(n, k) <= max_splits:
        d = np.array([diff(c) for c in itertools.combinations(range(n), k)])
    else:
        rng = np.random.default_rng(seed)
        d = np.array([diff(rng.permutation(n)[:k]) for _ in range(max_splits)])
    return float(np.mean(d >= obs - 1e-12))


def by_omega(records: Sequence[dict], key: str) -> dict[float, tuple[float, float]]:
    return {w: mean_ci([r[key] for r in records if r["omega"] == w]) for w in sorted({r["omega"] for r in records})}


def tracking(records: Sequence[dict], trained: Sequence[float] = ()) -> dict:
    """Omega-tracking quality: slope of observed vs cycle_omega (1 = perfect modulation, 0 = one fixed gait),
    and mean relative errors of observed omega vs cycle_omega and vs commanded omega, at trained and at
    untrained omegas."""
    ws = sorted({r["omega"] for r in records})
    obs = np.array([np.mean([r["observed_omega"] for r in records if r["omega"] == w]) for w in ws])
    cyc = np.array([np.mean([r["cycle_omega"] for r in records if r["omega"] == w]) for w in ws])
    ok = np.isfinite(cyc)
    slope = float(np.polyfit(cyc[ok], obs[ok], 1)[0]) if ok.sum() > 1 and np.ptp(cyc[ok]) > 0 else float("nan")
    out = {"slope_vs_cycle": slope, "monotonic": bool(np.all(np.diff(obs) > 0)) if len(ws) > 1 else None}
    tr = set(float(t) for t in trained)
    for name, sel in (("trained", [w in tr for w in ws]), ("untrained", [w not in tr for w in ws])):
        m = np.array(sel, dtype=bool) & ok
        if m.any():
            out[f"rel_err_cycle_{name}"] = float(np.mean(np.abs(obs[m] - cyc[m]) / cyc[m]))
            out[f"rel_err_omega_{name}"] = float(np.mean(np.abs(obs[m] - np.array(ws)[m]) / np.array(ws)[m]))
    return out
