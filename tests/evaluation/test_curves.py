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
    # Last 20 % of the 10 episodes = episodes 9, 10: the points ending there, [1, 1] -> 0.
    assert m["fluctuation"] == 0.0
    # Final value 1 -> first point >= 0.9 is index 4 -> episode 4 + 2 = 6.
    assert m["convergence_episode"] == 6
    # At the first best point (episodes 5-6: S S) no collision or timeout.
    assert m["collision_at_best"] == 0.0 and m["timeout_at_best"] == 0.0
    short = curve_metrics(np.array([SUCCESS]), window=2)
    assert np.isnan(short["highest"])


def test_fluctuation_spans_the_last_fifth_of_the_episodes():
    # Window 6 over 10 episodes S S S S S S T T T T: points (ending at episodes 6..10)
    # 6/6, 5/6, 4/6, 3/6, 2/6. The last 20 % of the run are episodes 9 and 10, so the
    # points 3/6 and 2/6: fluctuation 1/6 (the last 20 % of the 5 points would be 2/6
    # alone: 0).
    seq = np.array([SUCCESS] * 6 + [TIMEOUT] * 4)
    m = curve_metrics(seq, window=6)
    assert m["fluctuation"] == pytest.approx(1 / 6)
    # Final 2/6: the first point >= 0.9 * 2/6 is the first one, episode 6.
    assert m["convergence_episode"] == 6
    # 12 episodes, window 10: points 1, 9/10, 8/10 end at episodes 10, 11, 12; the last
    # fifth is episodes 11 and 12: 9/10 - 8/10 (the last 20 % of 3 points: 8/10 alone, 0).
    seq = np.array([SUCCESS] * 10 + [TIMEOUT] * 2)
    assert curve_metrics(seq, window=10)["fluctuation"] == pytest.approx(0.1)


def test_a_curve_that_ends_at_zero_has_no_convergence_episode():
    # Was episode 100 (the first point): every point is >= 90 % of 0.
    for seq in ([COLLISION] * 500, [SUCCESS] * 300 + [COLLISION] * 300):
        assert np.isnan(curve_metrics(np.array(seq))["convergence_episode"])


def test_aggregate_mean_iqm_and_ci():
    a = aggregate([0.2, 0.4, 0.6, 0.8, float("nan")])
    assert a["n"] == 4 and a["mean"] == pytest.approx(0.5)
    assert a["iqm"] == pytest.approx(0.5)  # middle half: 0.4, 0.6
    assert 0.2 <= a["ci_low"] < 0.5 < a["ci_high"] <= 0.8
    same = aggregate([0.7, 0.7])
    assert same["ci_low"] == same["ci_high"] == 0.7
    assert aggregate([])["n"] == 0


def test_difference_of_means_and_its_unpaired_bootstrap_ci_by_hand():
    from rovernav.evaluation.stats import difference

    # a = (0, 2) resampled: mean 0, 1 or 2 with chances 1/4, 1/2, 1/4, so the 2.5 and 97.5
    # percentiles are 0 and 2; b, one deterministic value, is held: difference in [-1, +1].
    d = difference([0.0, 2.0, float("nan")], [1.0])
    assert d["value"] == pytest.approx(0.0)
    assert d["ci_low"] == pytest.approx(-1.0) and d["ci_high"] == pytest.approx(1.0)
    # Both sides resampled on their own: (1, 3) - (0, 0) is +2 [+1, +3].
    d = difference([1.0, 3.0], [0.0, 0.0])
    assert d["value"] == pytest.approx(2.0)
    assert (d["ci_low"], d["ci_high"]) == (pytest.approx(1.0), pytest.approx(3.0))
    # Spread on both sides widens the CI beyond either side's alone.
    one, both = difference([1.0, 3.0], [0.0]), difference([1.0, 3.0], [-1.0, 1.0])
    assert both["ci_low"] < one["ci_low"] and both["ci_high"] > one["ci_high"]
    assert np.isnan(difference([], [1.0])["value"])
    assert np.isnan(difference([1.0], [float("nan")])["ci_low"])


def test_claim_holds_fails_or_clears_the_spread_by_hand():
    from rovernav.evaluation.stats import claim

    # (1, 3) against (0, 0): +2 [+1, +3], wholly above 0.
    c = claim([1.0, 3.0], [0.0, 0.0], strict=True)
    assert c["holds"] and c["beyond"] and not c["fails"] and not c["within"]
    # The same data with lower better: it fails, and beyond the spread (0 not in the CI).
    c = claim([1.0, 3.0], [0.0, 0.0], strict=False, higher_is_better=False)
    assert c["fails"] and not c["holds"] and not c["within"]
    # (0, 2) against (1): 0 [-1, +1]. A tie holds as "at least as good" but does not clear
    # the spread; as "better" it fails within it.
    c = claim([0.0, 2.0], [1.0], strict=False, higher_is_better=False)
    assert c["holds"] and not c["beyond"]
    c = claim([0.0, 2.0], [1.0], strict=True)
    assert c["fails"] and c["within"]
    # A side with nothing measured neither holds nor fails.
    c = claim([], [1.0], strict=False)
    assert not c["holds"] and not c["fails"] and not c["beyond"] and not c["within"]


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


def test_mean_success_steps_by_hand():
    from rovernav.evaluation.curves import mean_success_steps

    # Four blocks: 2, 0, 3, 1 episodes; successes 1, 0, 2, 1 of 5, -, 7 + 9, 4 steps.
    ep, su, st = [2, 0, 3, 1], [1, 0, 2, 1], [5, 0, 16, 4]
    # Last 20 % of 6 episodes = episode 6, which ends in the last block: 4 / 1.
    assert mean_success_steps(ep, su, st) == pytest.approx(4.0)
    # Last half = episodes 4..6, from the third block on: (16 + 4) / 3.
    assert mean_success_steps(ep, su, st, tail=0.5) == pytest.approx(20 / 3)
    assert mean_success_steps(ep, su, st, tail=1.0) == pytest.approx(25 / 4)
    assert np.isnan(mean_success_steps([3], [0], [0]))
    assert np.isnan(mean_success_steps([0, 0], [0, 0], [0, 0]))


def test_episode_stats_by_hand():
    import jax.numpy as jnp

    from rovernav.agents.common.episodes import episode_stats

    # Five envs this step: 0 succeeds after 7 steps, 1 collides after 3, 2 times out after
    # 20, 3 and 4 go on (4 "succeeds" in info but has not ended: not counted).
    done = jnp.array([True, True, True, False, False])
    trunc = jnp.array([False, False, True, False, False])
    success = jnp.array([True, False, False, False, True])
    collision = jnp.array([False, True, False, False, False])
    ep_len = jnp.array([7, 3, 20, 5, 9])
    got = {k: int(v) for k, v in episode_stats(done, trunc, success, collision, ep_len).items()}
    assert got == {
        "episodes": 3,
        "successes": 1,
        "collisions": 1,
        "timeouts": 1,
        "episode_steps": 30,
        "success_steps": 7,
    }
