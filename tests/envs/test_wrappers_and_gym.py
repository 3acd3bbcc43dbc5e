"""Wrappers (auto-reset, vmap, stats, flatten) and the Gymnasium adapters."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rovernav  # noqa: F401  (registers the ids)
from rovernav.envs.gym import ENV_SPECS, GymGoalEnv, gym_env, key_from_seed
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
    # 25 occupancy + 25 trail bits, the offset over the map size, the offset in the window.
    assert obs.shape == flat.observation_space(p).shape == (54,)
    d = np.asarray(s.goal) - np.asarray(s.pos)
    np.testing.assert_allclose(obs[-4:-2], d / np.array([10, 20]), rtol=1e-6)
    np.testing.assert_allclose(obs[-2:], np.clip(d, -2, 2) / 2, rtol=1e-6)
    # By hand: a goal 1 row down and 7 columns left of the rover, on an empty map.
    state = env.state_from_map(np.zeros((10, 20), bool), (4, 9), (5, 2))
    x = np.asarray(env.goal_input(env.get_obs(state, p)))
    np.testing.assert_allclose(x[-4:], [0.1, -0.35, 0.5, -1.0], rtol=1e-6)
    assert x[:25].sum() == 0 and x.min() >= -1 and x.max() <= 1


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
        np.testing.assert_array_equal(info["_final_info"], done)
        # Gymnasium's layout: an object array, one final observation per finished copy.
        assert info["final_obs"].dtype == object and info["final_obs"].shape == (8,)
        for i in range(8):
            fin = info["final_obs"][i]
            assert (fin is None) == (not done[i])
            if done[i]:
                assert v.single_observation_space.contains(fin)
                # The ending step's info: a success ends on the goal cell.
                if info["final_info"]["is_success"][i]:
                    np.testing.assert_array_equal(fin["achieved_goal"], fin["desired_goal"])
        seen_done |= done.any()
        assert v.observation_space.contains(obs)
    assert seen_done


def test_vector_seeds_follow_gymnasium():
    v = gym.make_vec("rovernav/Mars-10x10-v0", num_envs=3, vectorization_mode="vector_entry_point")
    single = gym.make("rovernav/Mars-10x10-v0")
    obs, _ = v.reset(seed=5)
    # reset(seed=s): copy i starts as a single env reset with seed s + i.
    for i in range(3):
        ref, _ = single.reset(seed=5 + i)
        for k in ref:
            np.testing.assert_array_equal(obs[k][i], ref[k])
    # A list seeds each copy; changing one entry changes only that copy.
    a, _ = v.reset(seed=[0, 1, 2])
    b, _ = v.reset(seed=[0, 1, 7])
    np.testing.assert_array_equal(a["desired_goal"][:2], b["desired_goal"][:2])
    c, _ = v.reset(seed=[0, None, 2])
    np.testing.assert_array_equal(a["desired_goal"][[0, 2]], c["desired_goal"][[0, 2]])
    for bad in ([0, 1], [0, 1, "x"], 1.5):
        with pytest.raises(ValueError, match="seed"):
            v.reset(seed=bad)


def test_vector_reset_without_seed_continues_the_seeded_stream():
    def two_resets():
        v = gym.make_vec(
            "rovernav/Mars-10x10-v0", num_envs=3, vectorization_mode="vector_entry_point"
        )
        a, _ = v.reset(seed=11)
        b, _ = v.reset()
        return a["desired_goal"], b["desired_goal"]

    (a1, b1), (_, b2) = two_resets(), two_resets()
    np.testing.assert_array_equal(b1, b2)  # reproducible after the seeded reset
    assert not np.array_equal(a1, b1)  # and a new draw, not the seeded episodes again


def test_large_seeds_keep_their_bits():
    e = gym.make("rovernav/Mars-20x20-v0")

    def first(seed):
        obs, _ = e.reset(seed=seed)
        return np.concatenate([obs["achieved_goal"], obs["desired_goal"]])

    # PRNGKey(3) kept only the low 32 bits: 3 and 3 + 2**32 were the same episode.
    assert not np.array_equal(first(3), first(3 + 2**32))
    np.testing.assert_array_equal(first(2**63 + 1), first(2**63 + 1))  # overflowed before
    np.testing.assert_array_equal(key_from_seed(12345), jax.random.PRNGKey(12345))
    assert first(2**70) is not None


def test_render_modes():
    e = gym.make("rovernav/Mars-10x10-v0", render_mode="rgb_array_list")
    e.reset(seed=0)
    e.step(1)
    frames = e.render()
    assert isinstance(frames, list) and frames and frames[0].ndim == 3
    v = gym.make_vec(
        "rovernav/Mars-10x10-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
    )
    v.reset(seed=0)
    frames = v.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].shape[-1] == 3
    assert gym.spec("rovernav/Mars-10x10-v0").to_json()


@pytest.mark.parametrize(
    "env_id, bad",
    [
        ("rovernav/Mars-10x10-v0", np.array([1])),
        ("rovernav/Mars-10x10-v0", [1, 2]),
        ("rovernav/Mars-10x10-v0", 1.0),
        ("rovernav/KheperaPosition-v0", np.array([1])),
        ("rovernav/KheperaPositionContinuous-v0", 0.5),
        ("rovernav/KheperaPositionContinuous-v0", np.zeros((1, 2))),
        ("rovernav/KheperaPositionContinuous-v0", "fast"),
        ("rovernav/KheperaPositionContinuous-v0", None),
    ],
)
def test_bad_actions_one_clear_error(env_id, bad):
    e = gym.make(env_id)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="not in"):
        e.step(bad)


def test_vector_bad_actions_and_step_before_reset():
    v = gym.make_vec(
        "rovernav/KheperaPositionContinuous-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    with pytest.raises(RuntimeError, match="reset"):
        v.step(np.zeros((2, 2)))
    v.reset(seed=0)
    v.step(np.zeros((2, 2), np.float32))  # a good one goes through
    for bad in (np.zeros(2), np.zeros((3, 2)), 0.5):
        with pytest.raises(ValueError, match="not in"):
            v.step(bad)


def test_compute_reward_batched_and_with_collision():
    e = gym_env(MarsEnv(10, 10))
    assert isinstance(e, GymGoalEnv)
    ach = np.array([[1, 2], [3, 4], [5, 5]], np.float32)
    des = np.array([[1, 2], [3, 5], [5, 5]], np.float32)
    infos = np.array([{"is_collision": False}, {"is_collision": False}, {"is_collision": True}])
    np.testing.assert_array_equal(e.compute_reward(ach, des, infos), [0, -1, -50])
    np.testing.assert_array_equal(e.compute_reward(ach, des, list(infos)), [0, -1, -50])
    # (B, k, 2) goals with a (B, k) array of infos.
    r = e.compute_reward(ach[None].repeat(2, 0), des[None].repeat(2, 0), np.stack([infos] * 2))
    np.testing.assert_array_equal(r, [[0, -1, -50]] * 2)
    one = e.compute_reward(ach[2], des[2], {"is_collision": True})
    assert one.shape == () and float(one) == -50
    # Without each transition's collision flag the reward is not knowable: refused.
    for bad in (None, [{}] * 3, infos[:2], [{"is_collision": False}, {}, {}]):
        with pytest.raises(ValueError, match="is_collision"):
            e.compute_reward(ach, des, bad)


def test_only_goal_worlds_have_compute_reward():
    # Stable-Baselines3 takes an env with a compute_reward attribute for a goal env.
    for env_id in ENV_SPECS:
        env = gym.make(env_id)
        goal = isinstance(env.observation_space, gym.spaces.Dict)
        assert hasattr(env.unwrapped, "compute_reward") == goal, env_id
        env.close()


def test_make_takes_env_parameters_as_keywords():
    # Constructor keywords build the env, the others are its runtime params, validated as
    # the CLI's --density / --env-set are.
    e = gym.make("rovernav/Mars-10x10-v0", density=0.0, max_steps=7)
    assert (float(e.unwrapped.params.density), int(e.unwrapped.params.max_steps)) == (0.0, 7)
    obs, _ = e.reset(seed=3)
    assert obs["observation"][:25].sum() == sum(  # empty map: only off-map cells blocked
        not (0 <= r < 10 and 0 <= c < 10)
        for r in range(int(obs["achieved_goal"][0]) - 2, int(obs["achieved_goal"][0]) + 3)
        for c in range(int(obs["achieved_goal"][1]) - 2, int(obs["achieved_goal"][1]) + 3)
    )
    for _ in range(7):
        *_, term, trunc, info = e.step(0)
        if term or trunc:
            break
    assert term or trunc  # at most 7 steps
    small = gym.make("rovernav/Mars-10x10-v0", height=4, width=6)
    assert small.unwrapped.env.height == 4 and small.unwrapped.env.width == 6
    v = gym.make_vec(
        "rovernav/Mars-20x20-v0", num_envs=3, vectorization_mode="vector_entry_point", density=0.1
    )
    assert float(v.params.density) == pytest.approx(0.1)


@pytest.mark.parametrize(
    "kw, error, needle",
    [
        ({"density": 1.5}, ValueError, "density must be in [0, 1)"),
        ({"foo": 1}, TypeError, "unknown keyword 'foo'"),
        ({"density": 0.2, "params": "p"}, ValueError, "not both"),
    ],
)
def test_make_refuses_bad_keywords_by_name(kw, error, needle):
    if "params" in kw:
        kw = {**kw, "params": MarsEnv(10, 10).default_params}
    with pytest.raises(error) as e:
        gym.make("rovernav/Mars-10x10-v0", **kw)
    assert needle in str(e.value)


@pytest.mark.parametrize("n", [0, -2, 1.5, True])
def test_vector_env_refuses_bad_num_envs(n):
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        gym.make_vec("rovernav/Mars-10x10-v0", num_envs=n, vectorization_mode="vector_entry_point")
