"""Metric definitions on hand-worked values."""

import numpy as np
import pytest

from rovernav.agents.common.driver import mean_metrics
from rovernav.evaluation.rollout import summarize


def test_summarize_by_hand():
    res = {
        "success": np.array([1, 1, 0, 0], bool),
        "collision": np.array([0, 0, 1, 0], bool),
        "timeout": np.array([0, 0, 0, 1], bool),
        "steps": np.array([10, 5, 3, 20]),
        "shortest": np.array([5, 5, 4, 6]),
    }
    m = summarize(res)
    assert m["success_rate"] == 0.5
    assert m["collision_rate"] == 0.25 and m["timeout_rate"] == 0.25
    assert m["mean_steps"] == 7.5  # over the successful episodes only
    # SPL = (5/10 + 5/5 + 0 + 0) / 4
    assert m["spl"] == pytest.approx(0.375)
    assert m["episodes"] == 4


def test_mean_over_seeds():
    a = {
        "success_rate": 1.0,
        "collision_rate": 0.0,
        "timeout_rate": 0.0,
        "mean_steps": 4.0,
        "spl": 1.0,
        "episodes": 10,
    }
    b = {
        "success_rate": 0.5,
        "collision_rate": 0.5,
        "timeout_rate": 0.0,
        "mean_steps": float("nan"),
        "spl": 0.5,
        "episodes": 10,
    }
    m = mean_metrics([a, b])
    assert m["success_rate"] == 0.75 and m["mean_steps"] == 4.0 and m["episodes"] == 20


def _six_episodes():
    return {
        "success": np.array([1, 0, 1, 1, 0, 0], bool),
        "collision": np.array([0, 1, 0, 0, 0, 0], bool),
        "timeout": np.array([0, 0, 0, 0, 1, 1], bool),
        "steps": np.array([3, 2, 11, 10, 40, 50]),
        "shortest": np.array([3, 4, 9, 10, 12, 25]),
    }


def test_by_path_length_by_hand():
    from rovernav.evaluation.rollout import by_path_length

    bins = by_path_length(_six_episodes(), 10)
    assert [b["path_length"] for b in bins] == [[0, 10], [10, 20], [20, 30]]
    a, b, c = bins
    # [0, 10): shortest 3, 4, 9; one collision; steps to the goal (3 + 11) / 2;
    # SPL (3/3 + 0 + 9/11) / 3.
    assert a["episodes"] == 3 and a["success_rate"] == pytest.approx(2 / 3)
    assert a["collision_rate"] == pytest.approx(1 / 3) and a["timeout_rate"] == 0.0
    assert a["mean_steps"] == 7.0 and a["spl"] == pytest.approx((1 + 9 / 11) / 3)
    # [10, 20): shortest 10 (reached in 10 steps), 12 (timed out).
    assert b["episodes"] == 2 and b["success_rate"] == 0.5 and b["timeout_rate"] == 0.5
    assert b["mean_steps"] == 10.0 and b["spl"] == 0.5
    # [20, 30): one time-out; no steps to the goal.
    assert c["episodes"] == 1 and c["success_rate"] == 0.0 and np.isnan(c["mean_steps"])
    # Empty bins are left out: at width 4, nothing in [16, 20) and [20, 24).
    assert [b["path_length"][0] for b in by_path_length(_six_episodes(), 4)] == [0, 4, 8, 12, 24]


def test_by_path_length_pools_a_seed_axis_and_refuses_what_it_cannot_bin():
    from rovernav.evaluation.rollout import by_path_length

    one = _six_episodes()
    two = {k: np.stack([v, v[::-1]]) for k, v in one.items()}  # (seed, episode)
    flat = {k: np.concatenate([v, v[::-1]]) for k, v in one.items()}
    np.testing.assert_equal(by_path_length(two, 10), by_path_length(flat, 10))  # nan == nan
    assert sum(b["episodes"] for b in by_path_length(two, 10)) == 12
    with pytest.raises(ValueError, match="bin width must be >= 1"):
        by_path_length(one, 0)
    with pytest.raises(ValueError, match="no shortest path length"):
        by_path_length({**one, "shortest": np.full(6, np.nan)}, 10)
