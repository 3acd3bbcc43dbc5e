"""Aggregation over seeds: mean, IQM and 95 % stratified bootstrap confidence intervals.

Uses rliable (Agarwal et al. 2021): ``get_interval_estimates`` resamples runs within each
task (stratified bootstrap); with one task per cell, as in our tables, that is the plain
percentile bootstrap over seeds. Seeds whose value is NaN (e.g. mean steps of a seed with
no success) are left out of that metric.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Bootstrap resamples (rliable's default is 50,000; 2,000 keeps a table under a second).
REPS = 2000


def finite_mean(values) -> float:
    """Mean over the finite values (NaN if none): ``aggregate(values)["mean"]`` without the
    bootstrap."""
    x = np.asarray(values, np.float64).ravel()
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def interquartile_mean(scores) -> float:
    """Interquartile mean, as ``rliable.metrics.aggregate_iqm`` (``scipy.stats.trim_mean``
    with 25 % cut from each end, over all entries) without scipy's per-call argument
    handling, which made the bootstrap of a study's tables take about a minute."""
    s = np.sort(np.asarray(scores, np.float64).ravel())
    k = int(0.25 * s.size)
    return float(s[k : s.size - k].mean())


def aggregate(values, reps: int = REPS, seed: int = 0) -> dict[str, float]:
    """``mean``, ``iqm``, ``ci_low``, ``ci_high`` (95 % CI of the mean) and ``n``."""
    x = np.asarray(values, np.float64).ravel()
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return {
            "mean": float("nan"),
            "iqm": float("nan"),
            "ci_low": float("nan"),
            "ci_high": float("nan"),
            "n": 0,
        }
    from rliable import library as rly
    from rliable import metrics

    if n == 1 or np.all(x == x[0]):
        m = float(x.mean())
        return {"mean": m, "iqm": m, "ci_low": m, "ci_high": m, "n": n}

    def agg(scores):
        return np.array([metrics.aggregate_mean(scores), interquartile_mean(scores)])

    np.random.seed(seed)  # rliable draws from numpy's global generator
    points, cis = rly.get_interval_estimates({"x": x[:, None]}, agg, reps=reps)
    mean, iqm = (float(v) for v in points["x"])
    lo, hi = (float(v) for v in cis["x"][:, 0])
    return {"mean": mean, "iqm": iqm, "ci_low": lo, "ci_high": hi, "n": n}


def difference(a, b, reps: int = REPS, seed: int = 0) -> dict[str, float]:
    """``mean(a) - mean(b)`` over each side's finite values and its 95 % percentile-bootstrap
    CI, each side's values resampled on their own (unpaired: two agents' seeds are
    different runs; a side of one value, a deterministic controller's, is held fixed).
    NaN where either side has no finite value."""
    x, y = (np.asarray(v, np.float64).ravel() for v in (a, b))
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        nan = float("nan")
        return {"value": nan, "ci_low": nan, "ci_high": nan}
    rng = np.random.default_rng(seed)

    def means(v):
        return v[rng.integers(0, v.size, (reps, v.size))].mean(axis=1)

    lo, hi = np.percentile(means(x) - means(y), [2.5, 97.5])
    return {"value": float(x.mean() - y.mean()), "ci_low": float(lo), "ci_high": float(hi)}


def claim(
    a, b, strict: bool, higher_is_better: bool = True, reps: int = REPS, seed: int = 0
) -> dict[str, Any]:
    """The claim that ``a`` is better than ``b`` on the mean (``strict``) or at least as
    good, checked with ``difference(a, b)``: its ``value``, ``ci_low`` and ``ci_high`` (of
    ``mean(a) - mean(b)``); ``holds`` on the means; ``fails``, both sides measured and it
    does not hold; ``beyond``, the whole CI on the claimed side of 0 (0 itself allowed
    unless ``strict``); ``within``, it fails with 0 inside the CI (by less than the seeds'
    spread)."""
    d = difference(a, b, reps, seed)
    s = 1.0 if higher_is_better else -1.0
    v = s * d["value"]
    edge = min(s * d["ci_low"], s * d["ci_high"])  # the CI's end nearest the other side
    holds = bool(v > 0.0 if strict else v >= 0.0)
    fails = bool(np.isfinite(v)) and not holds
    return {
        **d,
        "holds": holds,
        "fails": fails,
        "beyond": bool(edge > 0.0 if strict else edge >= 0.0),
        "within": fails and d["ci_low"] <= 0.0 <= d["ci_high"],
    }
