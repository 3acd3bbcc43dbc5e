"""Performance indices of a set-point response: time to target, IAE, ISE, ITAE, ITSE.

The error is the distance d(t) (m) from the robot to its target, sampled every ``dt``
seconds (the 50 ms control period), ``d[0]`` at t = 0. Integrals use the trapezoid rule:

    IAE  = int |d| dt        (m s)       ISE  = int d^2 dt      (m^2 s)
    ITAE = int t |d| dt      (m s^2)     ITSE = int t d^2 dt    (m^2 s^2)

With several targets visited in order (TP1-TP3), each target is its own set-point step:
its samples run from the moment it became the target (the distance to it from where the
previous one was reached) to the step that reached it, and its time-weighted indices
restart t at 0 there. The ``total`` indices integrate the whole run on one clock, so a
total IAE or ISE is the sum of the per-target ones, but a total ITAE or ITSE weighs late
targets by the time already spent. (The paper reports both kinds of table without saying
which clock its three-target ITAE/ITSE use; the per-target ones here are the standard
definition.)

Numpy, float64: these are post-processing of recorded episodes, not part of a jitted
training step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

INDEX_KEYS = ("time", "iae", "ise", "itae", "itse")


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    if y.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def error_indices(d: Sequence[float] | np.ndarray, dt: float = 0.05, t0: float = 0.0) -> dict:
    """Indices of one error signal ``d`` sampled at ``t0 + k dt`` (s).

    Returns ``time`` (duration, s) and ``iae``, ``ise``, ``itae``, ``itse``.
    """
    d = np.asarray(d, np.float64).reshape(-1)
    if d.size == 0:
        raise ValueError("error_indices needs at least one sample")
    if not np.all(np.isfinite(d)):
        raise ValueError("the error signal contains NaN or inf")
    t = t0 + dt * np.arange(d.size)
    a, s = np.abs(d), d * d
    return {
        "time": float(dt * (d.size - 1)),
        "iae": _trapezoid(a, t),
        "ise": _trapezoid(s, t),
        "itae": _trapezoid(t * a, t),
        "itse": _trapezoid(t * s, t),
    }


def target_indices(segments: Sequence[Sequence[float]], dt: float = 0.05) -> dict:
    """Per-target and total indices of consecutive targets.

    ``segments[j]``: d(t) to target j from the step it became the target (inclusive) to the
    step that reached it (or the end of the episode). Returns ``{"per_target": [dict, ...],
    "total": dict}`` with the keys of ``error_indices``.
    """
    if len(segments) == 0:
        raise ValueError("target_indices needs at least one segment")
    per = [error_indices(seg, dt) for seg in segments]
    # One clock for the total: segment j starts when segment j - 1 ended, so the switch
    # instant holds two samples (old and new target) and contributes no area between them.
    ts, ds, start = [], [], 0.0
    for seg, ind in zip(segments, per, strict=True):
        seg = np.asarray(seg, np.float64).reshape(-1)
        ts.append(start + dt * np.arange(seg.size))
        ds.append(seg)
        start += ind["time"]
    t, d = np.concatenate(ts), np.concatenate(ds)
    a, s = np.abs(d), d * d
    total = {
        "time": float(start),
        "iae": _trapezoid(a, t),
        "ise": _trapezoid(s, t),
        "itae": _trapezoid(t * a, t),
        "itse": _trapezoid(t * s, t),
    }
    return {"per_target": per, "total": total}


def segments_from_episode(
    start_distance: float,
    distance: Sequence[float],
    target_index: Sequence[int],
    next_distance: Sequence[float],
    alive: Sequence[bool] | None = None,
) -> list[np.ndarray]:
    """Split a recorded position-control episode into per-target error signals.

    ``start_distance``: d at reset (``obs[0]``). Per step k (arrays of the same length):
    ``distance[k]`` and ``target_index[k]`` from the step's ``info`` (the target pursued in
    that step and the distance to it after the move), ``next_distance[k]`` the
    observation's d after the step (to the next target when this step reached one), and
    ``alive[k]`` whether step k belongs to the episode (False after it ended).
    """
    dist = np.asarray(distance, np.float64).reshape(-1)
    idx = np.asarray(target_index, np.int64).reshape(-1)
    nxt = np.asarray(next_distance, np.float64).reshape(-1)
    keep = np.ones(dist.size, bool) if alive is None else np.asarray(alive, bool).reshape(-1)
    if not (dist.size == idx.size == nxt.size == keep.size):
        raise ValueError("distance, target_index, next_distance and alive need equal lengths")
    dist, idx, nxt = dist[keep], idx[keep], nxt[keep]
    segments, current, first = [], [float(start_distance)], 0 if idx.size == 0 else int(idx[0])
    for k in range(dist.size):
        if int(idx[k]) != first:
            # The previous step reached target ``first``; the new target's signal starts
            # from the distance the observation reported after that step.
            segments.append(np.asarray(current))
            current, first = [float(nxt[k - 1])], int(idx[k])
        current.append(float(dist[k]))
    segments.append(np.asarray(current))
    return segments


def episode_indices(
    start_distance: float,
    distance: Sequence[float],
    target_index: Sequence[int],
    next_distance: Sequence[float],
    alive: Sequence[bool] | None = None,
    dt: float = 0.05,
) -> dict:
    """``target_indices`` of a recorded episode (arguments as ``segments_from_episode``)."""
    segs = segments_from_episode(start_distance, distance, target_index, next_distance, alive)
    return target_indices(segs, dt)
