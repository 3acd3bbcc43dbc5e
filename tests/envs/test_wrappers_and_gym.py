"""Wrappers (auto-reset, vmap, stats, flatten) and the Gymnasium adapters."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rovernav  # noqa: F401  (registers the ids)
from rovernav.envs.gym import ENV_SPECS, GymEnv
from rovernav.envs.mars import MarsEnv
from rovernav.envs.wrappers import AutoReset, EpisodeStats, FlattenGoal, VmapEnv


def _corridor():
    """1 x 5 corridor, start at 0, goal at 4: RIGHT x4 succeeds."""
    env = MarsEnv(2, 5)
    obst = np.zeros((2, 5), bool)
    obst[1] = True
    return env, env.state_from_map(obst, (0, 0), (0, 4))


def test_autoreset_keeps_final_obs():
    env, s = _corridor()
    p = env.default_params
    ar = AutoReset(env)
    for _ in range(3):
        obs, s, r, term, trunc, info = ar.step(jax.random.PRNGKey(0), s, 1, p)
        assert not bool(term)
    obs, s2, r, term, trunc, info = ar.step(jax.random.PRNGKey(1), s, 1, p)
    assert bool(term) and float(r) == 0.0
    # The final observation is the goal cell; the returned one is a fresh episode.
    np.testing.assert_array_equal(info["final_obs"]["achieved_goal"], [0, 4])
    assert int(s2.t) == 0
    np.testing.assert_array_equal(obs["achieved_goal"], s2.pos)


def test_episode_stats_and_vmap():
    env = MarsEnv(10, 10)
    venv = VmapEnv(AutoReset(EpisodeStats(env)), 16)
    p = env.default_params
    obs, s = venv.reset(jax.random.PRNGKey(0), p)
    assert obs["observation"].shape == (16, 50)
    total = np.zeros(16)
    lengths = []
    step = jax.jit(venv.step)
    for t in range(30):
        obs, s, r, term, trunc, info = step(jax.random.PRNGKey(t), s, jnp.full(16, t % 4), p)
        total += np.asarray(r)
        done = np.asarray(term | trunc)
        for i in np.flatnonzero(done):
            assert info["episode_return"][i] == pytest.approx(total[i])
            lengths.append(int(info["episode_length"][i]))
            total[i] = 0.0
    assert lengths and max(lengths) <= p.max_steps


def test_flatten_goal():
    env = MarsEnv(10, 20)
    flat = FlattenGoal(env)
    p = env.default_params
    obs, s = flat.reset(jax.random.PRNGKey(0), p)
    assert obs.shape == flat.observation_space(p).shape == (52,)
    rel = (np.asarray(s.goal) - np.asarray(s.pos)) / np.array([10, 20])
    np.testing.assert_allclose(obs[-2:], rel, rtol=1e-6)


@pytest.mark.parametrize("env_id", list(ENV_SPECS))
def test_check_env_passes_on_every_id(env_id):
    e = gym.make(env_id, render_mode="rgb_array")
    check_env(e.unwrapped, skip_render_check=False)


def test_ids_live_in_the_namespace():
    ids = [k for k in gym.registry if k.startswith("rovernav/")]
    assert set(ids) == set(ENV_SPECS)


def test_same_seed_same_trajectory():
    def run(seed):
        e = gym.make("rovernav/Mars-10x10-v0")
        obs, _ = e.reset(seed=seed)
        e.action_space.seed(seed)
        traj = [obs["achieved_goal"].copy()]
        for _ in range(15):
            obs, r, term, trunc, _ = e.step(e.action_space.sample())
            traj.append(obs["achieved_goal"].copy())
            if term or trunc:
                obs, _ = e.reset()
        return np.array(traj)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_vector_env_same_step_autoreset():
    v = gym.make_vec("rovernav/Mars-10x10-v0", num_envs=8, vectorization_mode="vector_entry_point")
    obs, _ = v.reset(seed=0)
    assert obs["observation"].shape == (8, 50)
    seen_done = False
    for t in range(25):
        obs, r, term, trunc, info = v.step(np.full(8, t % 4))
        done = term | trunc
        np.testing.assert_array_equal(info["_final_obs"], done)
        seen_done |= done.any()
        assert v.observation_space.contains(obs)
    assert seen_done


def test_compute_reward_batched_and_with_collision():
    e = GymEnv(MarsEnv(10, 10))
    ach = np.array([[1, 2], [3, 4], [5, 5]], np.float32)
    des = np.array([[1, 2], [3, 5], [5, 5]], np.float32)
    np.testing.assert_array_equal(e.compute_reward(ach, des, None), [0, -1, 0])
    infos = np.array([{"is_collision": False}, {"is_collision": False}, {"is_collision": True}])
    np.testing.assert_array_equal(e.compute_reward(ach, des, infos), [0, -1, -50])
