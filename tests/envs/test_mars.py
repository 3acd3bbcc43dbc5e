"""Mars world: dynamics on hand-made scenes, generator invariants, compile-once."""

from collections import deque

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovernav.envs.mars import MarsEnv, SceneConfigError
from rovernav.envs.mars.env import window_bits
from rovernav.envs.mars.generator import generate_scene

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3

# 5x5 hand-made map: '#' obstacle.
HAND = ["..#..", "..#..", ".....", "##...", "....."]


def hand_map():
    return np.array([[c == "#" for c in row] for row in HAND])


@pytest.fixture
def env():
    return MarsEnv(5, 5)


def test_window_observation_by_hand(env):
    s = env.state_from_map(hand_map(), (0, 1), (4, 4))
    obs = env.get_obs(s, env.default_params)
    win = np.asarray(obs["observation"][:25]).reshape(5, 5)
    # Rover at (0, 1): window rows -2..2, cols -1..3; out of map counts as obstacle.
    expected = np.array(
        [
            [1, 1, 1, 1, 1],
            [1, 1, 1, 1, 1],
            [1, 0, 0, 1, 0],
            [1, 0, 0, 1, 0],
            [1, 0, 0, 0, 0],
        ]
    )
    np.testing.assert_array_equal(win, expected)
    assert obs["observation"].dtype == jnp.uint8
    np.testing.assert_array_equal(obs["achieved_goal"], [0, 1])
    np.testing.assert_array_equal(obs["desired_goal"], [4, 4])


def test_collision_goal_and_timeout(env):
    p = env.default_params
    s = env.state_from_map(hand_map(), (0, 1), (2, 1))
    # Into the obstacle at (0, 2): collision, terminated, rover does not move.
    _, s2, r, term, trunc, info = env.step(None, s, RIGHT, p)
    assert bool(term) and not bool(trunc) and bool(info["is_collision"])
    assert float(r) == p.reward_collision == -50.0
    np.testing.assert_array_equal(s2.pos, [0, 1])
    # Off the map: collision too.
    _, _, r, term, _, info = env.step(None, s, UP, p)
    assert bool(term) and bool(info["is_collision"])
    # Two steps down reach the goal at (2, 1): -1 then 0, terminated with success.
    _, s1, r1, t1, _, i1 = env.step(None, s, DOWN, p)
    _, s2, r2, t2, _, i2 = env.step(None, s1, DOWN, p)
    assert float(r1) == -1.0 and not bool(t1) and not bool(i1["is_success"])
    assert float(r2) == 0.0 and bool(t2) and bool(i2["is_success"])
    # Timeout: pace left-right for max_steps = 10 steps.
    s = env.state_from_map(hand_map(), (2, 2), (4, 4))
    for k in range(p.max_steps):
        _, s, r, term, trunc, info = env.step(None, s, LEFT if k % 2 == 0 else RIGHT, p)
        assert not bool(term)
        assert bool(trunc) == (k == p.max_steps - 1)
    assert bool(info["is_timeout"])


def test_trail_window_by_hand():
    env = MarsEnv(10, 10)
    p = env.make_params(density=0.0, min_goal_dist=5, max_goal_dist=20)
    s = env.state_from_map(np.zeros((10, 10), bool), (5, 5), (0, 0))
    for a in (UP, UP, LEFT):
        obs, s, *_ = env.step(None, s, a, p)
    trail = np.asarray(obs["observation"][25:]).reshape(5, 5)
    # Rover now at (3, 4); it stood on (5, 5), (4, 5), (3, 5): window offsets (+2,+1),
    # (+1,+1), (0,+1) -> window cells (4,3), (3,3), (2,3).
    expected = np.zeros((5, 5), int)
    expected[4, 3] = expected[3, 3] = expected[2, 3] = 1
    np.testing.assert_array_equal(trail, expected)


def test_window_bits_match_direct_slicing():
    rng = np.random.default_rng(0)
    obst = rng.random((7, 9)) < 0.3
    bits = np.asarray(window_bits(jnp.asarray(obst), 5))
    padded = np.pad(obst, 2, constant_values=True)
    for r in range(7):
        for c in range(9):
            win = padded[r : r + 5, c : c + 5].ravel()
            assert bits[r, c] == sum(int(v) << i for i, v in enumerate(win))


def _bfs(free, start):
    h, w = free.shape
    dist = np.full((h, w), -1)
    dist[start] = 0
    q = deque([start])
    while q:
        r, c = q.popleft()
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and free[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = dist[r, c] + 1
                q.append((nr, nc))
    return dist


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    size=st.sampled_from([(6, 6), (10, 10), (12, 20)]),
    density=st.sampled_from([0.0, 0.1, 0.25, 0.35]),
)
def test_generated_scenes_are_solvable(seed, size, density):
    h, w = size
    lo, hi = max(1, (h + w) // 4), h + w
    obst, start, goal, plen = jax.jit(generate_scene, static_argnums=(1, 2))(
        jax.random.PRNGKey(seed), h, w, density, lo, hi
    )
    obst, start, goal = np.asarray(obst), tuple(np.asarray(start)), tuple(np.asarray(goal))
    assert obst.sum() == round(density * h * w)
    assert not obst[start] and not obst[goal]
    d = _bfs(~obst, start)[goal]
    assert d == int(plen)
    assert lo <= d <= hi


def test_reset_and_step_compile_once():
    env = MarsEnv(10, 10)
    p = env.default_params

    @jax.jit
    @chex.assert_max_traces(n=1)
    def reset(key, params):
        return env.reset(key, params)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(key, state, action, params):
        return env.step(key, state, action, params)

    chex.clear_trace_counter()
    key = jax.random.PRNGKey(0)
    _, s = reset(key, p)
    # New runtime values (density, rewards) must not recompile.
    _, s = reset(jax.random.PRNGKey(1), p.replace(density=0.3, reward_step=-2.0))
    for a in range(4):
        step(key, s, jnp.int32(a), p.replace(reward_goal=1.0 * a))


def test_scene_bank_reset_matches_its_scenes():
    env = MarsEnv(10, 10)
    p = env.default_params
    bank = env.make_bank(jax.random.PRNGKey(3), 64, p)
    assert bank.bits.shape == (64, 10, 10)
    pb = p.replace(bank=bank)
    obs, s = env.reset(jax.random.PRNGKey(4), pb)
    i = int(s.scene)
    np.testing.assert_array_equal(s.pos, bank.start[i])
    np.testing.assert_array_equal(s.goal, bank.goal[i])
    assert s.bits is None
    # The bank state observes the same window as a procedural state of that scene.
    obst = np.asarray(env.obstacles(s, pb))
    s2 = env.state_from_map(obst, bank.start[i], bank.goal[i])
    np.testing.assert_array_equal(obs["observation"], env.get_obs(s2, p)["observation"])
    assert int(s2.shortest) == int(bank.shortest[i])


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"density": 1.0}, "density"),
        ({"density": -0.1}, "density"),
        ({"min_goal_dist": 30}, "too small"),
        ({"colour": 3}, "unknown env parameter"),
    ],
)
def test_bad_params_are_refused(overrides, match):
    with pytest.raises(SceneConfigError, match=match):
        MarsEnv(10, 10).make_params(**overrides)


def test_too_small_map_is_refused():
    with pytest.raises(SceneConfigError, match="too small"):
        MarsEnv(1, 1)
    with pytest.raises(SceneConfigError, match="free cell"):
        MarsEnv(2, 2).make_params(density=0.75, min_goal_dist=1)


def test_render_shapes():
    env = MarsEnv(10, 20)
    _, s = env.reset(jax.random.PRNGKey(0))
    img = env.render(s)
    assert img.shape == (160, 320, 3) and img.dtype == np.uint8


def test_bfs_counts_the_envs_own_moves():
    from rovernav.envs.mars.generator import bfs_distance

    free = jnp.ones((5, 5), bool)
    src = jnp.array([0, 0])
    assert int(bfs_distance(free, src)[4, 4]) == 8
    assert int(bfs_distance(free, src, diagonal=True)[4, 4]) == 4
    # The 8-move env checks only the cell moved into: a diagonal step between two
    # obstacles is one step, as the env lets the rover take it.
    walled = free.at[0, 1].set(False).at[1, 0].set(False)
    assert int(bfs_distance(walled, src, diagonal=True)[1, 1]) == 1
    assert int(bfs_distance(walled, src)[1, 1]) >= 10**6  # 4 moves: cut off
    env = MarsEnv(5, 5, n_actions=8)
    s = env.state_from_map(np.asarray(~walled), (0, 0), (1, 1))
    _, s2, _, term, _, info = env.step(jax.random.PRNGKey(0), s, jnp.int32(5), env.default_params)
    assert int(s.shortest) == 1 and bool(info["is_success"]) and bool(term)


@pytest.mark.parametrize("env_id", ["single", "multi"])
def test_astar_path_is_the_shortest_with_eight_moves(env_id):
    # SPL's reference length must count diagonal moves too: A* walks exactly it on every
    # scene (with 4-move BFS lengths the reference was longer and SPL was capped at 1).
    from rovernav.controllers.astar import astar_policy
    from rovernav.envs.mars.multigoal import MarsMultiEnv
    from rovernav.evaluation.rollout import rollout

    env = MarsEnv(10, 10, n_actions=8) if env_id == "single" else MarsMultiEnv(10, 10, n_actions=8)
    p = env.default_params
    res = jax.device_get(rollout(env, p, astar_policy(env, p), None, jax.random.PRNGKey(3), 100))
    assert np.all(res["success"])
    np.testing.assert_array_equal(res["steps"], res["shortest"])


def test_eight_moves_bound_the_goal_distance_by_their_own_paths():
    # With diagonal moves no cell of a 10x10 map is more than 9 steps away.
    env = MarsEnv(10, 10, n_actions=8)
    with pytest.raises(SceneConfigError, match="longest straight path is 9"):
        env.make_params(density=0.0, min_goal_dist=12, max_goal_dist=18)
    env.make_params(density=0.0, min_goal_dist=9, max_goal_dist=18)
