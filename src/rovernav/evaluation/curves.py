"""The paper's training-curve metrics (REFERENCE.md section 1, "Training-curve metrics").

Agents report per vector step ("block") how many episodes ended and how (success,
collision, timeout). ``episode_outcomes`` turns those counts into one outcome per episode in
the order they ended (within one block, whose episodes end at the same step, successes are
listed first, then collisions, then timeouts; a window of 100 episodes spans many blocks, so
the order inside one block moves the curve by at most a few points at one episode).

Definitions, on the success rate over a rolling window of ``window`` training episodes
(the curve starts at the ``window``-th episode):

* ``highest``: max of the curve.
* ``average``: mean of the curve over the whole run.
* ``fluctuation``: max - min of the curve over the last 20 % of the run's episodes (the
  points whose window ends there; at least the last point).
* ``convergence_episode``: first episode (1-based, counted from the run's first episode)
  at which the curve reaches 90 % of its final value (its last point); NaN when that final
  value is 0 (a curve that ends at 0 has converged to nothing, and "90 % of 0" would be
  met by its very first point).
* ``collision_at_best`` / ``timeout_at_best``: the rolling collision and timeout rates at
  the episode where the curve first reaches ``highest`` (the paper's tables list them beside
  the highest success, and the three add up to 100 %).
"""

from __future__ import annotations

import numpy as np

SUCCESS, COLLISION, TIMEOUT = 1, 2, 3

CURVE_METRICS = (
    "highest",
    "average",
    "fluctuation",
    "convergence_episode",
    "collision_at_best",
    "timeout_at_best",
)


def episode_outcomes(episodes, successes, collisions, timeouts) -> np.ndarray:
    """int8 ``(n_episodes,)`` outcome codes from per-block counts (1-D arrays)."""
    episodes, successes, collisions, timeouts = (
        np.asarray(a, np.int64) for a in (episodes, successes, collisions, timeouts)
    )
    if np.any(successes + collisions + timeouts > episodes):
        raise ValueError("per-block outcome counts exceed the number of episodes")
    other = episodes - successes - collisions - timeouts
    codes = np.stack([successes, collisions, timeouts, other], axis=1).ravel()
    labels = np.tile(np.array([SUCCESS, COLLISION, TIMEOUT, 0], np.int8), len(episodes))
    return np.repeat(labels, codes)


def seed_outcomes(counts: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Each seed's outcome sequence from a run's per-block counts (``curve.npz``: arrays of
    shape ``(seeds, blocks)``), by ``episode_outcomes``."""
    keys = ("episodes", "successes", "collisions", "timeouts")
    return [
        episode_outcomes(*(counts[k][s] for k in keys)) for s in range(counts["episodes"].shape[0])
    ]


def rolling_rate(flags: np.ndarray, window: int) -> np.ndarray:
    """Mean of ``flags`` over each run of ``window`` consecutive episodes."""
    x = np.asarray(flags, np.float64)
    if x.size < window:
        return np.zeros(0)
    c = np.concatenate([[0.0], np.cumsum(x)])
    return (c[window:] - c[:-window]) / window


def curve_metrics(outcomes: np.ndarray, window: int = 100) -> dict[str, float]:
    """The definitions above for one seed's outcome sequence (NaN if it is too short)."""
    succ = rolling_rate(outcomes == SUCCESS, window)
    if succ.size == 0:
        return {k: float("nan") for k in CURVE_METRICS}
    coll = rolling_rate(outcomes == COLLISION, window)
    tout = rolling_rate(outcomes == TIMEOUT, window)
    best = int(np.argmax(succ))
    n = outcomes.size
    # Point i covers episodes i + 1 .. i + window; the last 20 % are episodes > n - n // 5.
    first_tail = min(max(0, n - n // 5 + 1 - window), succ.size - 1)
    tail = succ[first_tail:]
    final = succ[-1]
    reached = np.nonzero(succ >= 0.9 * final)[0]
    conv = int(reached[0]) + window if final > 0 else float("nan")
    return {
        "highest": float(succ.max()),
        "average": float(succ.mean()),
        "fluctuation": float(tail.max() - tail.min()),
        "convergence_episode": float(conv),
        "collision_at_best": float(coll[best]),
        "timeout_at_best": float(tout[best]),
    }


def mean_success_steps(episodes, successes, success_steps, tail: float = 0.2) -> float:
    """Mean length of the successful training episodes in the last ``tail`` of the run (the
    span of ``fluctuation``): the training "mean steps to the target". From per-block
    counts (1-D arrays), over the blocks from the one where that span begins; NaN where
    no episode in it succeeded."""
    episodes, successes, success_steps = (
        np.asarray(a, np.int64) for a in (episodes, successes, success_steps)
    )
    n = int(episodes.sum())
    if n == 0:
        return float("nan")
    first = n - int(n * tail) + 1  # 1-based first episode of the span
    ended = np.cumsum(episodes)  # episodes ended up to and including each block
    b = int(np.searchsorted(ended, first))  # the block in which episode `first` ends
    k = int(successes[b:].sum())
    return float(success_steps[b:].sum() / k) if k else float("nan")


def success_curve(outcomes: np.ndarray, window: int = 100) -> np.ndarray:
    """The rolling success curve itself (for plots); index i = episode i + window."""
    return rolling_rate(outcomes == SUCCESS, window)
