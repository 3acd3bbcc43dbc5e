"""Performance indices (IAE, ISE, ITAE, ITSE, time) on hand-worked error signals."""

import numpy as np
import pytest

from rovernav.evaluation.indices import (
    episode_indices,
    error_indices,
    segments_from_episode,
    target_indices,
)


def test_constant_error_for_two_seconds():
    # d = 1 m for 2 s sampled every 50 ms (41 samples): every integral is 2.
    ind = error_indices(np.ones(41), dt=0.05)
    assert ind["time"] == pytest.approx(2.0)
    for key in ("iae", "ise", "itae", "itse"):
        assert ind[key] == pytest.approx(2.0, rel=1e-12), key


def test_ramp_by_hand():
    # d = (0, 1, 2) at t = (0, 1, 2) s, trapezoids of width 1:
    # IAE = (0+1)/2 + (1+2)/2 = 2; ISE on d^2 = (0, 1, 4): 0.5 + 2.5 = 3;
    # ITAE on t d = (0, 1, 4): 3; ITSE on t d^2 = (0, 1, 8): 0.5 + 4.5 = 5.
    ind = error_indices([0.0, 1.0, 2.0], dt=1.0)
    assert (ind["time"], ind["iae"], ind["ise"], ind["itae"], ind["itse"]) == (2, 2, 3, 3, 5)
    # The sign of the error does not matter.
    assert error_indices([0.0, -1.0, -2.0], dt=1.0) == ind


def test_fine_ramp_against_the_trapezoid_error():
    # d = t on [0, 1] s at dt = 0.05: IAE exact (1/2); ISE = int t^2 = 1/3 plus the
    # trapezoid error dt^2 / 6 (f'' = 2 over a unit interval).
    dt = 0.05
    t = np.arange(21) * dt
    ind = error_indices(t, dt)
    assert ind["iae"] == pytest.approx(0.5, rel=1e-12)
    assert ind["ise"] == pytest.approx(1 / 3 + dt**2 / 6, rel=1e-12)
    assert ind["itae"] == pytest.approx(ind["ise"], rel=1e-12)
    # ITSE = int t^3 = 1/4 plus h^2 / 12 (f'(1) - f'(0)) = dt^2 / 4 (exact for a cubic).
    assert ind["itse"] == pytest.approx(0.25 + dt**2 / 4, rel=1e-12)


def test_per_target_and_total_clocks():
    # Two targets, d = 1 for 1 s each: per target IAE 1 and ITAE 1/2 (own clock); the
    # total runs on one 2 s clock: IAE 2, ITAE 2.
    ind = target_indices([np.ones(21), np.ones(21)], dt=0.05)
    for per in ind["per_target"]:
        assert per["iae"] == pytest.approx(1.0) and per["itae"] == pytest.approx(0.5)
    assert ind["total"]["time"] == pytest.approx(2.0)
    assert ind["total"]["iae"] == pytest.approx(2.0) and ind["total"]["itae"] == pytest.approx(2.0)
    assert ind["total"]["ise"] == pytest.approx(2.0) and ind["total"]["itse"] == pytest.approx(2.0)


def test_segments_from_an_episode():
    # Reset at d = 1.0; steps 0-1 pursue target 0 and reach it (0.04 m); the observation
    # then reports 0.8 m to target 1, which steps 2-3 pursue; step 4 is after the end.
    segs = segments_from_episode(
        1.0,
        distance=[0.9, 0.04, 0.7, 0.03, 0.03],
        target_index=[0, 0, 1, 1, 1],
        next_distance=[0.9, 0.8, 0.7, 0.03, 0.03],
        alive=[True, True, True, True, False],
    )
    assert [s.tolist() for s in segs] == [[1.0, 0.9, 0.04], [0.8, 0.7, 0.03]]
    ind = episode_indices(1.0, [0.9, 0.04], [0, 0], [0.9, 0.8], dt=1.0)
    assert len(ind["per_target"]) == 1 and ind["total"]["iae"] == pytest.approx(0.95 + 0.47)


def test_bad_signals_are_refused():
    with pytest.raises(ValueError, match="at least one"):
        error_indices([])
    with pytest.raises(ValueError, match="NaN"):
        error_indices([0.1, np.nan])
    with pytest.raises(ValueError, match="equal lengths"):
        segments_from_episode(1.0, [0.5], [0, 0], [0.5])
