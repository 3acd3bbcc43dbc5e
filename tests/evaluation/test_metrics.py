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
