"""Two policies on the same evaluation scenes: the difference of their means, with a 95 %
bootstrap CI that resamples the scenes (paired) and each side's seeds, and the probability
of improvement over seeds.

Every run and controller is evaluated on the same fresh scenes (``driver.EVAL_KEY``), so
episode ``j`` of one side and episode ``j`` of the other are the same start, goal and map.
Two sources of chance make a difference of means uncertain:

* the scenes, drawn from the generator: shared by both sides, so they are resampled
  *together* (a paired bootstrap). A hard scene lowers both sides, and the difference
  does not carry that scene-to-scene spread;
* the seeds, each an independent training run: resampled within each side, independently
  (a controller is one deterministic "seed").

Each bootstrap replicate draws both at once, as a two-way (scenes x seeds) bootstrap of the
grand mean does. The probability of improvement is rliable's (Agarwal et al. 2021),
P(a seed of A scores better than a seed of B), ties counted half, from the per-seed means.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Bootstrap replicates of the difference.
REPS = 2000
#: Per-episode metrics compared, and whether a higher value is better.
METRICS = {"success_rate": True, "collision_rate": False, "timeout_rate": False, "spl": True}


def episode_metrics(res: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per-episode values of ``METRICS`` (arrays shaped like ``res["success"]``): the rates'
    0/1 outcomes and each episode's SPL term, as ``rollout.summarize`` averages them. SPL
    is NaN everywhere when the episodes have no shortest path (the Khepera worlds)."""
    from rovernav.evaluation.rollout import episode_spl

    succ = np.asarray(res["success"], bool)
    shortest = np.asarray(res["shortest"], np.float64)
    if np.isfinite(shortest).all():
        spl = episode_spl(succ, res["steps"], shortest)
    else:
        spl = np.full(succ.shape, np.nan)
    return {
        "success_rate": succ.astype(np.float64),
        "collision_rate": np.asarray(res["collision"], bool).astype(np.float64),
        "timeout_rate": np.asarray(res["timeout"], bool).astype(np.float64),
        "spl": spl,
    }


def paired_difference(a, b, reps: int = REPS, seed: int = 0) -> dict[str, float]:
    """``mean(a) - mean(b)`` and its 95 % percentile-bootstrap CI.

    ``a``: ``(seeds_a, scenes)``, ``b``: ``(seeds_b, scenes)``; column ``j`` of both is the
    same scene. Each replicate resamples the scene columns (one draw for both sides) and
    each side's seed rows (one draw per side).
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or a.shape[1] == 0:
        raise ValueError(
            f"need (seeds, scenes) arrays over the same scenes, got {a.shape} and {b.shape}"
        )
    rng = np.random.default_rng(seed)
    n = a.shape[1]
    # How often each scene is drawn in each replicate: (reps, scenes).
    counts = np.stack([np.bincount(rng.integers(0, n, n), minlength=n) for _ in range(reps)])

    def side(x):
        per_seed = x @ counts.T / n  # (seeds, reps): each seed's mean over the drawn scenes
        rows = rng.integers(0, x.shape[0], (reps, x.shape[0]))
        return np.take_along_axis(per_seed.T, rows, axis=1).mean(axis=1)

    d = side(a) - side(b)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return {"value": float(a.mean() - b.mean()), "ci_low": float(lo), "ci_high": float(hi)}


def probability_of_improvement(a_seeds, b_seeds, higher_is_better: bool = True) -> float:
    """P(a seed of A is better than a seed of B), ties half (rliable's measure), from the
    per-seed means ``a_seeds`` and ``b_seeds``."""
    from rliable import metrics

    x = np.asarray(a_seeds, np.float64)[:, None]
    y = np.asarray(b_seeds, np.float64)[:, None]
    if not higher_is_better:
        x, y = -x, -y
    return float(metrics.probability_of_improvement(x, y))


def scene_wins(a, b) -> dict[str, int]:
    """Scenes where A's mean over its seeds is above B's, below it, or equal."""
    ma = np.asarray(a, np.float64).mean(axis=0)
    mb = np.asarray(b, np.float64).mean(axis=0)
    return {
        "a_better": int((ma > mb).sum()),
        "b_better": int((ma < mb).sum()),
        "tied": int((ma == mb).sum()),
    }


def compare(
    res_a: dict[str, Any],
    res_b: dict[str, Any],
    reps: int = REPS,
    metrics: tuple[str, ...] = tuple(METRICS),
) -> dict[str, Any]:
    """The comparison of two sides' per-episode arrays (``Run.eval_episodes`` or
    ``driver.policy_episodes``; a missing seed axis is one seed) on the same scenes.

    Returns per metric of ``metrics`` (keys of ``METRICS``): each side's mean, the
    difference A - B with its CI, the probability that A is better (higher success and
    SPL, lower collision and timeout); and for success the scenes each side solves more
    often. Raises ``ValueError`` when the episode counts
    differ or the two sides' scenes have different shortest paths (not the same scenes).
    """
    ma, mb = episode_metrics(res_a), episode_metrics(res_b)
    ma = {k: np.atleast_2d(v) for k, v in ma.items()}
    mb = {k: np.atleast_2d(v) for k, v in mb.items()}
    n_a, n_b = ma["success_rate"].shape[1], mb["success_rate"].shape[1]
    if n_a != n_b:
        raise ValueError(f"the two sides played {n_a} and {n_b} episodes")
    sa = np.atleast_2d(np.asarray(res_a["shortest"], np.float64))
    sb = np.atleast_2d(np.asarray(res_b["shortest"], np.float64))
    if not np.array_equal(sa[0], sb[0], equal_nan=True):
        raise ValueError("the two sides were not evaluated on the same scenes")
    out: dict[str, Any] = {
        "episodes": int(n_a),
        "seeds": [int(ma["success_rate"].shape[0]), int(mb["success_rate"].shape[0])],
        "metrics": {},
    }
    for i, (k, higher) in enumerate(METRICS.items()):
        if k not in metrics:
            continue
        a, b = ma[k], mb[k]
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue  # SPL without a shortest path
        diff = paired_difference(a, b, reps, seed=i)
        out["metrics"][k] = {
            "a": float(a.mean()),
            "b": float(b.mean()),
            "difference": diff["value"],
            "ci_low": diff["ci_low"],
            "ci_high": diff["ci_high"],
            "p_a_better": probability_of_improvement(a.mean(1), b.mean(1), higher),
        }
    out["scenes"] = scene_wins(ma["success_rate"], mb["success_rate"])
    return out


def verdict(metric: dict[str, float], higher_is_better: bool) -> str:
    """``"A"`` or ``"B"``: the side the 95 % CI of the difference A - B favours where it
    excludes 0; ``""`` where it does not."""
    if metric["ci_low"] > 0:
        return "A" if higher_is_better else "B"
    if metric["ci_high"] < 0:
        return "B" if higher_is_better else "A"
    return ""
