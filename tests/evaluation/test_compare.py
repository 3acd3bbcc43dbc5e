"""Comparing two policies on the same scenes: the paired, seed-aware bootstrap of the
difference, the probability of improvement and the scene counts, worked by hand."""

import numpy as np
import pytest

from rovernav.evaluation.compare import (
    compare,
    episode_metrics,
    paired_difference,
    probability_of_improvement,
    scene_wins,
    verdict,
)


def test_a_shift_on_shared_scenes_has_a_zero_width_ci():
    # Scenes that differ a lot (0.1 to 0.9), every seed of a side alike: A is B + 0.1 on
    # every scene, so every replicate, whatever scenes it draws, differs by exactly 0.1.
    scenes = np.linspace(0.1, 0.9, 50)
    a = np.tile(scenes + 0.1, (3, 1))
    b = np.tile(scenes, (2, 1))
    d = paired_difference(a, b)
    assert d["value"] == pytest.approx(0.1)
    assert d["ci_low"] == pytest.approx(0.1) and d["ci_high"] == pytest.approx(0.1)


def test_the_scenes_are_resampled_together():
    # One seed a side, the same outcomes: paired, every replicate's difference is 0. Drawn
    # apart (unpaired), the same scenes would give a CI of about +-0.1.
    rng = np.random.default_rng(1)
    a = (rng.random((1, 400)) < 0.5).astype(float)
    d = paired_difference(a, a.copy())
    assert d == {"value": 0.0, "ci_low": 0.0, "ci_high": 0.0}


def test_the_seeds_are_resampled_within_each_side():
    # A's two seeds solve everything and nothing, B's both half of every scene: the means
    # are equal, and resampling A's seeds gives A 0, 0.5 or 1 (1/4, 1/2, 1/4): the 2.5 and
    # 97.5 percentiles of A - B are -0.5 and +0.5.
    a = np.array([[1.0] * 20, [0.0] * 20])
    b = np.full((2, 20), 0.5)
    d = paired_difference(a, b)
    assert d["value"] == 0.0
    assert d["ci_low"] == pytest.approx(-0.5) and d["ci_high"] == pytest.approx(0.5)


def test_a_real_difference_is_found_and_covered():
    # 1,000 scenes, A solves 90 % of them, B 80 % (independent draws, one seed each): the
    # standard error of the difference is about sqrt(0.09 + 0.16) / sqrt(1000) = 0.016.
    rng = np.random.default_rng(0)
    a = (rng.random((1, 1000)) < 0.9).astype(float)
    b = (rng.random((1, 1000)) < 0.8).astype(float)
    d = paired_difference(a, b)
    assert d["value"] == pytest.approx(a.mean() - b.mean())
    assert d["ci_low"] < 0.1 < d["ci_high"] and d["ci_low"] > 0.03
    assert 0.04 < d["ci_high"] - d["ci_low"] < 0.09  # about 4 standard errors wide


def test_paired_difference_refuses_other_scenes():
    with pytest.raises(ValueError, match="same scenes"):
        paired_difference(np.zeros((2, 5)), np.zeros((2, 6)))


def test_probability_of_improvement_by_hand():
    # Pairs (A seed, B seed): 0.9 > 0.85, 0.9 > 0.8, 0.8 < 0.85, 0.8 = 0.8 (half): 2.5 / 4.
    assert probability_of_improvement([0.9, 0.8], [0.85, 0.8]) == pytest.approx(0.625)
    # Lower is better (a collision rate): 0.8 < 0.85 wins, the tie half: 1.5 / 4.
    assert probability_of_improvement([0.9, 0.8], [0.85, 0.8], False) == pytest.approx(0.375)
    assert probability_of_improvement([0.5, 0.5], [0.5, 0.5]) == 0.5


def test_scene_wins_and_verdict_by_hand():
    a = np.array([[1, 0, 1, 0], [1, 1, 0, 0]])  # per scene 1, 0.5, 0.5, 0
    b = np.array([[0, 1, 1, 0]])  # 0, 1, 1, 0
    assert scene_wins(a, b) == {"a_better": 1, "b_better": 2, "tied": 1}
    up = {"ci_low": 0.01, "ci_high": 0.05}
    down = {"ci_low": -0.05, "ci_high": -0.01}
    both = {"ci_low": -0.01, "ci_high": 0.01}
    assert (verdict(up, True), verdict(down, True), verdict(both, True)) == ("A", "B", "")
    assert (verdict(up, False), verdict(down, False)) == ("B", "A")  # collisions: lower


def _episodes(success, steps, shortest, collision=None):
    success = np.asarray(success, bool)
    collision = np.zeros_like(success) if collision is None else np.asarray(collision, bool)
    return {
        "success": success,
        "collision": collision,
        "timeout": ~success & ~collision,
        "steps": np.asarray(steps, np.int32),
        "shortest": np.asarray(shortest, np.float32),
    }


def test_episode_metrics_spl_by_hand():
    m = episode_metrics(_episodes([1, 1, 0], [10, 4, 20], [8, 4, 6]))
    np.testing.assert_allclose(m["spl"], [0.8, 1.0, 0.0])
    np.testing.assert_array_equal(m["timeout_rate"], [0, 0, 1])
    assert np.isnan(episode_metrics(_episodes([1], [5], [np.nan]))["spl"]).all()


def test_compare_two_sides_by_hand():
    # Two seeds of A (one axis per seed) and one controller "seed" (no seed axis) on the
    # same three scenes.
    a = _episodes([[1, 1, 0], [1, 0, 0]], [[8, 6, 20], [10, 20, 20]], [[8, 4, 6]] * 2)
    b = _episodes([1, 1, 1], [8, 4, 6], [8, 4, 6])
    r = compare(a, b, reps=200)
    assert r["episodes"] == 3 and r["seeds"] == [2, 1]
    s = r["metrics"]["success_rate"]
    assert s["a"] == pytest.approx(0.5) and s["b"] == 1.0
    assert s["difference"] == pytest.approx(-0.5) and s["p_a_better"] == 0.0
    assert r["metrics"]["spl"]["a"] == pytest.approx((1 + 4 / 6 + 0.8) / 6)
    assert r["scenes"] == {"a_better": 0, "b_better": 2, "tied": 1}
    with pytest.raises(ValueError, match="same scenes"):
        compare(a, _episodes([1, 1, 1], [8, 4, 6], [8, 5, 6]))
    with pytest.raises(ValueError, match="3 and 2 episodes"):
        compare(a, _episodes([1, 1], [8, 4], [8, 4]))
    # Without a shortest path (the Khepera worlds) SPL is left out.
    k = _episodes([1, 0], [5, 9], [np.nan, np.nan])
    assert "spl" not in compare(k, k, reps=50)["metrics"]
