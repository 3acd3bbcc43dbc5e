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
* ``fluctuation``: max - min of the curve over the last 20 % of its episodes.
* ``convergence_episode``: first episode (1-based, counted from the run's first episode)
  at which the curve reaches 90 % of its final value (its last point).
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
    tail = succ[int(np.floor(0.8 * succ.size)) :]
    final = succ[-1]
    reached = np.nonzero(succ >= 0.9 * final)[0]
    conv = int(reached[0]) + window if reached.size else float("nan")
    return {
        "highest": float(succ.max()),
        "average": float(succ.mean()),
        "fluctuation": float(tail.max() - tail.min()),
        "convergence_episode": float(conv),
        "collision_at_best": float(coll[best]),
        "timeout_at_best": float(tout[best]),
    }


def success_curve(outcomes: np.ndarray, window: int = 100) -> np.ndarray:
    """The rolling success curve itself (for plots); index i = episode i + window."""
    return rolling_rate(outcomes == SUCCESS, window)
