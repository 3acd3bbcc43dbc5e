"""Multi-goal Mars world: hand-made episodes, generator invariants, compile-once."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.envs.mars import SceneConfigError
from rovernav.envs.mars.generator import bfs_distance
from rovernav.envs.mars.multigoal import MarsMultiEnv, shortest_tour

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
# 5x5, '#' obstacle.
HAND = ["..#..", "..#..", ".....", "##...", "....."]


def hand_map():
    return np.array([[c == "#" for c in row] for row in HAND])


@pytest.fixture
def env():
    return MarsMultiEnv(5, 5, n_goals=3)


def test_goals_in_any_order_success_only_when_all_visited(env):
    p = env.default_params
    assert p.max_steps == 3 * (5 + 5)
    # Start (2, 0); goals listed (2, 4), (2, 1), (4, 4): the rover visits 2nd, then 1st, 3rd.
    s = env.state_from_map(hand_map(), (2, 0), [(2, 4), (2, 1), (4, 4)])
    # Hand-worked shortest tour: (2,0)->(2,1) 1, ->(2,4) 3, ->(4,4) 2 = 6.
    assert int(s.shortest) == 6
    obs = env.get_obs(s, p)
    np.testing.assert_array_equal(obs["desired_goal"], [2, 4])  # first unvisited in list order
    _, s, r, term, trunc, info = env.step(None, s, RIGHT, p)  # reaches goal 1 (listed 2nd)
    assert float(r) == p.reward_goal and not bool(term) and not bool(info["is_success"])
    np.testing.assert_array_equal(s.visited, [False, True, False])
    np.testing.assert_array_equal(s.order, [0, 1, 0])
    for a in (RIGHT, RIGHT):
        _, s, r, term, *_ = env.step(None, s, a, p)
        assert float(r) == p.reward_step and not bool(term)
    _, s, r, term, trunc, info = env.step(None, s, RIGHT, p)  # (2, 4): goal 0
    assert float(r) == p.reward_goal and not bool(term)
    np.testing.assert_array_equal(s.order, [2, 1, 0])
    obs = env.get_obs(s, p)
    np.testing.assert_array_equal(obs["desired_goal"], [4, 4])
    _, s, r, term, trunc, info = env.step(None, s, DOWN, p)
    assert not bool(term)
    obs, s, r, term, trunc, info = env.step(None, s, DOWN, p)  # (4, 4): last goal
    assert bool(term) and not bool(trunc) and bool(info["is_success"])
    np.testing.assert_array_equal(s.order, [2, 1, 3])
    np.testing.assert_array_equal(obs["visited"], [1, 1, 1])
    assert int(info["goals_visited"]) == 3


def test_goal_visit_reward_and_the_relabelling_reward_by_hand(env):
    # The task pays +10 for a new goal; compute_reward, what HER and the low level relabel
    # with, keeps the single-goal 0 / -1 / -50 (reward_reach, reward_step, collision).
    p = env.default_params
    assert (p.reward_goal, p.reward_reach, p.reward_step) == (10.0, 0.0, -1.0)
    s = env.state_from_map(hand_map(), (2, 0), [(2, 1), (0, 0), (4, 4)])
    _, s, r, *_ = env.step(None, s, RIGHT, p)
    assert float(r) == 10.0
    ach = jnp.array([[2.0, 1.0], [2.0, 1.0], [2.0, 1.0]])
    des = jnp.array([[2.0, 1.0], [0.0, 0.0], [2.0, 1.0]])
    r = env.compute_reward(ach, des, jnp.array([False, False, True]), p)
    np.testing.assert_array_equal(r, [0.0, -1.0, -50.0])
    r = env.compute_reward(ach, des, None, p.replace(reward_reach=3.0, reward_goal=-7.0))
    np.testing.assert_array_equal(r, [3.0, -1.0, 3.0])


def test_revisit_pays_step_reward_collision_and_timeout(env):
    p = env.default_params.replace(max_steps=4)
    s = env.state_from_map(hand_map(), (2, 0), [(2, 1), (0, 0), (4, 4)])
    _, s, r, *_ = env.step(None, s, RIGHT, p)
    assert float(r) == p.reward_goal
    _, s, r, *_ = env.step(None, s, LEFT, p)
    _, s, r, term, *_ = env.step(None, s, RIGHT, p)  # back on a visited goal: a plain step
    assert float(r) == p.reward_step and not bool(term)
    _, s4, r, term, trunc, info = env.step(None, s, RIGHT, p)
    assert bool(trunc) and not bool(term) and bool(info["is_timeout"])
    # Into the obstacle at (3, 1) from (2, 1): collision ends the episode.
    _, _, r, term, trunc, info = env.step(None, s, DOWN, env.default_params)
    assert bool(term) and bool(info["is_collision"]) and float(r) == p.reward_collision


def test_shortest_tour_by_hand():
    # start->goals 5, 1, 9; goal0->(0, 4, 3), goal1->(4, 0, 8), goal2->(3, 8, 0)
    d = jnp.array([[5, 1, 9], [0, 4, 3], [4, 0, 8], [3, 8, 0]], jnp.int32)
    # Orders: 1,0,2: 1 + 4 + 3 = 8 is the best.
    assert int(shortest_tour(d)) == 8


def test_generated_scenes_are_valid():
    env = MarsMultiEnv(10, 10, n_goals=3)
    p = env.default_params
    bank = jax.device_get(env.make_bank(jax.random.PRNGKey(3), 64, p))
    for i in range(64):
        obst = ~((np.asarray(bank.bits[i]) >> env._center_bit) & 1).astype(bool)
        free = obst  # free-cell mask
        start, goals = bank.start[i], bank.goals[i]
        dist = np.asarray(bfs_distance(jnp.asarray(free), jnp.asarray(start)))
        assert len({tuple(g) for g in goals}) == 3
        for g in goals:
            assert free[g[0], g[1]]
            assert p.min_goal_dist <= dist[g[0], g[1]] <= p.max_goal_dist
        assert bank.shortest[i] >= max(dist[g[0], g[1]] for g in goals)


def test_bad_scene_settings(env):
    with pytest.raises(SceneConfigError, match="n_goals"):
        MarsMultiEnv(5, 5, n_goals=0)
    with pytest.raises(SceneConfigError, match="free cells"):
        MarsMultiEnv(3, 3, n_goals=8).make_params(density=0.2)
    with pytest.raises(SceneConfigError, match="obstacle"):
        env.state_from_map(hand_map(), (2, 0), [(0, 2), (2, 1), (4, 4)])


def test_reset_and_step_compile_once():
    env = MarsMultiEnv(10, 10)
    p = env.default_params

    @jax.jit
    @chex.assert_max_traces(n=1)
    def run(key, params):
        obs, s = env.reset(key, params)
        obs, s, r, term, trunc, info = env.step(key, s, jnp.int32(1), params)
        return r

    run(jax.random.PRNGKey(0), p)
    run(jax.random.PRNGKey(1), p.replace(reward_step=-2.0, density=0.3))
