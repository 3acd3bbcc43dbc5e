"""Replay and HER relabelling on hand-made episodes, value by value."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common import replay
from rovernav.agents.dqn import DQNConfig, make_train
from rovernav.envs.mars import MarsEnv


def _buffer(rows, capacity):
    """One env column; ``rows`` are (achieved_next, done, collision)."""
    ex = {
        "next_obs": {"achieved_goal": jnp.zeros((1, 2))},
        "done": jnp.zeros((1,), bool),
    }
    buf = replay.init(ex, capacity)
    for ach, done in rows:
        buf = replay.add(
            buf,
            {
                "next_obs": {"achieved_goal": jnp.asarray([ach], jnp.float32)},
                "done": jnp.asarray([done]),
            },
        )
    return buf


def test_future_offsets_stay_in_the_episode():
    # Episode A: rows 0-2 (done at 2); episode B: rows 3-6 (done at 6); C: 7-8 running.
    rows = [((0, i), i == 2) for i in range(3)]
    rows += [((1, i), i == 3) for i in range(4)]
    rows += [((2, i), False) for i in range(2)]
    buf = _buffer(rows, 16)
    r = jnp.arange(9)
    c = jnp.zeros(9, jnp.int32)
    ends = np.array([2, 1, 0, 3, 2, 1, 0, 1, 0])  # offsets to the episode's last row
    seen = np.zeros((9, 5), bool)
    for k in range(200):
        off = np.asarray(replay.future_offsets(buf, jax.random.PRNGKey(k), r, c, horizon=5))
        assert (off >= 0).all() and (off <= ends).all()
        seen[np.arange(9), off] = True
    # Every allowed offset is drawn.
    for i, e in enumerate(ends):
        assert seen[i, : e + 1].all()


def test_future_offsets_wrap_around_the_ring():
    # Capacity 4, 6 rows written: rows hold transitions 2..5 (done at 3 and 5).
    rows = [((0, i), i in (1, 3, 5)) for i in range(6)]
    buf = _buffer(rows, 4)
    assert int(buf.size) == 4 and int(buf.head) == 2
    # Physical row 2 holds transition 2 (episode 2-3), row 0 holds transition 4 (4-5).
    off = [
        np.asarray(
            replay.future_offsets(
                buf, jax.random.PRNGKey(k), jnp.array([2, 0]), jnp.zeros(2, jnp.int32), 4
            )
        )
        for k in range(100)
    ]
    off = np.stack(off)
    assert off.max() == 1 and off.min() == 0


def _corridor_episode(her_k):
    """DQN-HER and its replay holding a hand-made 1x5 corridor episode towards (0, 4):
    right, right, left, cut after three steps. Returns (agent, buffer, cells achieved)."""
    env = MarsEnv(2, 5)
    p = env.default_params
    cfg = DQNConfig(variant="her", num_envs=1, buffer_size=64, batch_size=64, her_k=her_k)
    agent = make_train(cfg, env, p)
    obst = np.zeros((2, 5), bool)
    obst[1] = True
    s = env.state_from_map(obst, (0, 0), (0, 4))
    ts = agent.init(jax.random.PRNGKey(0))
    buf = replay.ReplayState(
        data=jax.tree.map(lambda x: jnp.zeros((8, *x.shape[1:]), x.dtype), ts.buffer.data),
        head=jnp.int32(0),
        size=jnp.int32(0),
    )
    obs = env.get_obs(s, p)
    achieved = []
    for t, a in enumerate([1, 1, 3]):  # right, right, left: cells (0,1), (0,2), (0,1)
        nobs, s, r, term, trunc, info = env.step(None, s, a, p)
        done = t == 2  # cut the episode here (as a truncation would)
        tr = agent._transition(
            obs, jnp.int32(a), r, term, jnp.bool_(done), info["is_collision"], nobs
        )
        buf = replay.add(buf, jax.tree.map(lambda x: jnp.asarray(x)[None], tr))
        achieved.append(tuple(int(v) for v in nobs["achieved_goal"]))
        obs = nobs
    return agent, buf, achieved


def test_her_relabelled_goal_reward_and_done_by_hand():
    """Nearly every sample is relabelled (her_k huge); each relabelled goal must be the cell
    achieved after this or a later transition of the episode, the reward 0 exactly when the
    transition reaches it, and terminated exactly then."""
    agent, buf, achieved = _corridor_episode(10**6)
    assert achieved == [(0, 1), (0, 2), (0, 1)]
    for k in range(30):
        o, act, rew, disc, no = agent._batch(buf, jax.random.PRNGKey(k))
        o, act, rew, disc, no = jax.device_get((o, act, rew, disc, no))
        for i in range(len(rew)):
            g = tuple(int(v) for v in o["desired_goal"][i])
            ach_next = tuple(int(v) for v in no["achieved_goal"][i])
            # Transitions start at (0,0), (0,1), (0,2): the start cell names the row.
            row = {(0, 0): 0, (0, 1): 1, (0, 2): 2}[tuple(int(v) for v in o["achieved_goal"][i])]
            assert g in achieved[row:]
            assert no["desired_goal"][i].tolist() == list(g)
            hit = ach_next == g
            assert rew[i] == (0.0 if hit else -1.0)
            assert disc[i] == pytest.approx(0.0 if hit else agent.gamma)  # terminated if hit


def test_her_ratio_may_be_a_fraction():
    """her_k relabelled per real sample: a fraction k / (k + 1) of the batch gets an
    achieved cell as its goal (the episode's own goal, (0, 4), is never achieved here)."""
    for her_k, want in ((0.5, 1 / 3), (4, 0.8), (0, 0.0)):
        agent, buf, _ = _corridor_episode(her_k)
        goals = np.concatenate(
            [agent._batch(buf, jax.random.PRNGKey(k))[0]["desired_goal"] for k in range(40)]
        )
        relabelled = np.mean(np.any(goals != np.asarray([0, 4]), axis=-1))
        assert abs(relabelled - want) < 0.04, (her_k, relabelled)


def test_plain_dqn_batch_keeps_rewards():
    env = MarsEnv(10, 10)
    cfg = DQNConfig(variant="dqn", num_envs=4, buffer_size=400)
    agent = make_train(cfg, env, env.default_params)
    ts = jax.jit(agent.init)(jax.random.PRNGKey(0))
    step = jax.jit(agent._env_step)
    for _ in range(5):
        ts, _ = step(ts, 1.0)
    o, a, r, disc, no = jax.jit(agent._batch)(ts.buffer, jax.random.PRNGKey(1))
    # Sparse rewards only: -1, 0 or the collision penalty.
    assert set(np.unique(np.asarray(r)).tolist()) <= {-1.0, 0.0, -50.0}
    np.testing.assert_array_equal(o["desired_goal"], no["desired_goal"])


def test_shaping_is_potential_difference():
    env = MarsEnv(10, 10)
    agent = make_train(DQNConfig(variant="shape", gamma=0.5), env, env.default_params)
    o = {"achieved_goal": jnp.array([[0.0, 0.0]]), "desired_goal": jnp.array([[3.0, 1.0]])}
    no = {"achieved_goal": jnp.array([[1.0, 0.0]]), "desired_goal": jnp.array([[3.0, 1.0]])}
    # phi(s) = -4, phi(s') = -3: 0.5 * -3 - (-4) = 2.5
    np.testing.assert_allclose(agent.shaping(o, no), [2.5])


def test_take_is_two_index_gather():
    # replay.take is d[rows, cols] written as one gather on the flattened leading axes.
    d = np.arange(5 * 3 * 2, dtype=np.float32).reshape(5, 3, 2)
    rows = np.array([[0, 4, 2], [3, 3, 1]])
    cols = np.array([[2], [0]])
    got = np.asarray(replay.take(jnp.asarray(d), jnp.asarray(rows), jnp.asarray(cols)))
    assert got.shape == (2, 3, 2)
    for i in range(2):
        for j in range(3):
            assert got[i, j].tolist() == d[rows[i, j], cols[i, 0]].tolist()
    assert np.asarray(replay.take(jnp.asarray(d), jnp.int32(4), jnp.int32(1))).tolist() == [
        26.0,
        27.0,
    ]  # row 4, column 1: (4 * 3 + 1) * 2
