"""Training-curve metrics and seed aggregation against hand-worked values."""

import numpy as np
import pytest

from rovernav.evaluation.curves import (
    COLLISION,
    SUCCESS,
    TIMEOUT,
    curve_metrics,
    episode_outcomes,
    rolling_rate,
)
from rovernav.evaluation.stats import aggregate


def test_outcomes_from_block_counts():
    out = episode_outcomes([2, 0, 3], [1, 0, 1], [1, 0, 0], [0, 0, 2])
    np.testing.assert_array_equal(out, [SUCCESS, COLLISION, SUCCESS, TIMEOUT, TIMEOUT])
    with pytest.raises(ValueError):
        episode_outcomes([1], [1], [1], [0])


def test_rolling_rate_by_hand():
    np.testing.assert_allclose(rolling_rate([1, 0, 1, 1], 2), [0.5, 0.5, 1.0])
    assert rolling_rate([1, 0], 3).size == 0


def test_curve_metrics_by_hand():
    # Window 2 over 10 episodes: F F S F S S C S S S  (S success, F timeout, C collision)
    seq = [
        TIMEOUT,
        TIMEOUT,
        SUCCESS,
        TIMEOUT,
        SUCCESS,
        SUCCESS,
        COLLISION,
        SUCCESS,
        SUCCESS,
        SUCCESS,
    ]
    m = curve_metrics(np.array(seq), window=2)
    # Curve (episodes 2..10): 0, .5, .5, .5, 1, .5, .5, 1, 1
    assert m["highest"] == 1.0
    assert m["average"] == pytest.approx(5.5 / 9)
    # Last 20 % of 9 points = from index 7: [1, 1] -> fluctuation 0.
    assert m["fluctuation"] == 0.0
    # Final value 1 -> first point >= 0.9 is index 4 -> episode 4 + 2 = 6.
    assert m["convergence_episode"] == 6
    # At the first best point (episodes 5-6: S S) no collision or timeout.
    assert m["collision_at_best"] == 0.0 and m["timeout_at_best"] == 0.0
    short = curve_metrics(np.array([SUCCESS]), window=2)
    assert np.isnan(short["highest"])


def test_aggregate_mean_iqm_and_ci():
    a = aggregate([0.2, 0.4, 0.6, 0.8, float("nan")])
    assert a["n"] == 4 and a["mean"] == pytest.approx(0.5)
    assert a["iqm"] == pytest.approx(0.5)  # middle half: 0.4, 0.6
    assert 0.2 <= a["ci_low"] < 0.5 < a["ci_high"] <= 0.8
    same = aggregate([0.7, 0.7])
    assert same["ci_low"] == same["ci_high"] == 0.7
    assert aggregate([])["n"] == 0


def test_interquartile_mean_by_hand_and_as_rliable():
    from rliable import metrics

    from rovernav.evaluation.stats import finite_mean, interquartile_mean

    # 8 values: a quarter (2) cut from each end leaves 3, 4, 5, 6.
    assert interquartile_mean([7, 1, 100, 3, 5, 2, 6, 4]) == pytest.approx(4.5)
    rng = np.random.default_rng(0)
    for n in range(1, 13):
        x = rng.normal(size=(n, 1))
        assert interquartile_mean(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12)
    assert finite_mean([0.2, float("nan"), 0.4]) == pytest.approx(0.3)
    assert np.isnan(finite_mean([float("nan")]))
