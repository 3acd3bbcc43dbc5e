"""n-step returns of the replay (``replay.n_step``) on hand-made episodes, value by value,
and DQN's batch with them (DDPG's critic target with them: tests/agents/test_ddpg.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common import replay
from rovernav.agents.common.config import ConfigError
from rovernav.agents.dqn import DQNConfig, make_train
from rovernav.envs.position import PositionEnv


def _buffer(rows, capacity):
    """One env column; ``rows`` are (reward, terminated, truncated)."""
    ex = {
        "reward": jnp.zeros((1,)),
        "terminated": jnp.zeros((1,), bool),
        "done": jnp.zeros((1,), bool),
    }
    buf = replay.init(ex, capacity)
    for r, term, trunc in rows:
        buf = replay.add(
            buf,
            {
                "reward": jnp.asarray([r], jnp.float32),
                "terminated": jnp.asarray([term]),
                "done": jnp.asarray([term or trunc]),
            },
        )
    return buf


def _n_step(buf, rows, n, gamma):
    r = jnp.asarray(rows, jnp.int32)
    out = replay.n_step(buf, r, jnp.zeros_like(r), n, gamma)
    return [np.asarray(x) for x in out]


def test_n_step_sums_stop_at_the_episode_end_and_the_newest_row():
    # Episode A: rewards 1, 2, 3, terminated at the third; B: 4, 5, truncated (time limit)
    # at the second; C: 6, 7 still running (the newest row is 6).
    rows = [(1, False, False), (2, False, False), (3, True, False)]
    rows += [(4, False, False), (5, False, True)]
    rows += [(6, False, False), (7, False, False)]
    buf = _buffer(rows, 16)
    ret, disc, last = _n_step(buf, [0, 1, 2, 3, 4, 5, 6], n=3, gamma=0.5)
    # Row 0: 1 + 0.5 * 2 + 0.25 * 3, terminated: no bootstrap. Row 1: 2 + 0.5 * 3.
    # Row 3: 4 + 0.5 * 5, truncated: bootstrap from row 4's next_obs with 0.5^2.
    # Row 5: 6 + 0.5 * 7, the newest row: bootstrap from row 6 with 0.5^2. Row 6: 7, 0.5.
    np.testing.assert_allclose(ret, [2.75, 3.5, 3.0, 6.5, 5.0, 9.5, 7.0])
    np.testing.assert_allclose(disc, [0.0, 0.0, 0.0, 0.25, 0.5, 0.25, 0.5])
    np.testing.assert_array_equal(last, [2, 2, 2, 4, 4, 6, 6])


def test_n_step_of_one_is_the_one_step_target():
    rows = [(1, False, False), (2, True, False), (3, False, False)]
    buf = _buffer(rows, 8)
    ret, disc, last = _n_step(buf, [0, 1, 2], n=1, gamma=0.9)
    np.testing.assert_allclose(ret, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(disc, [0.9, 0.0, 0.9])
    np.testing.assert_array_equal(last, [0, 1, 2])


def test_n_step_wraps_around_the_ring_and_stops_at_n():
    # Capacity 4, 6 rows written: physical rows 2, 3, 0, 1 hold transitions 2, 3, 4, 5
    # (rewards 10, 20, 30, 40), no episode end among them.
    rows = [(10.0 * (i - 1), False, False) for i in range(6)]
    buf = _buffer(rows, 4)
    assert int(buf.size) == 4 and int(buf.head) == 2
    ret, disc, last = _n_step(buf, [3, 2], n=2, gamma=0.5)
    # Transition 3 (physical 3): 20 + 0.5 * 30, bootstrap from physical 0 with 0.25;
    # transition 2: 10 + 0.5 * 20, n = 2 reached, bootstrap from physical 3.
    np.testing.assert_allclose(ret, [35.0, 20.0])
    np.testing.assert_allclose(disc, [0.25, 0.25])
    np.testing.assert_array_equal(last, [0, 3])
    # Past the newest row (transition 5, physical 1) the sum stops even with n = 4.
    ret, disc, last = _n_step(buf, [0], n=4, gamma=0.5)
    np.testing.assert_allclose(ret, [30.0 + 0.5 * 40.0])
    np.testing.assert_allclose(disc, [0.25])
    np.testing.assert_array_equal(last, [1])


def test_dqn_n_step_batch_by_hand():
    """DQN's batch with ``n_step = 3`` on a hand-filled replay: each sample's reward is the
    discounted sum up to its episode's end (a termination or truncation) or the newest
    row, its bootstrap weight gamma^(k + 1) (0 after a termination) and its next
    observation the one after the last step summed."""
    env = PositionEnv(continuous=False)
    cfg = DQNConfig(num_envs=2, buffer_size=16, batch_size=16, gamma=0.5, n_step=3, hidden=(8,))
    agent = make_train(cfg, env, env.default_params)
    ts = agent.init(jax.random.PRNGKey(0))
    buf = ts.buffer
    rng = np.random.default_rng(0)
    rewards = rng.uniform(-1, 0, (6, 2)).astype(np.float32)
    term = np.zeros((6, 2), bool)
    trunc = np.zeros((6, 2), bool)
    term[2, 0] = True  # column 0: an episode terminates at step 2
    trunc[1, 1] = True  # column 1: a time limit at step 1 (ends the sum, keeps the bootstrap)
    nexts = rng.uniform(-1, 1, (6, 2, 12)).astype(np.float32)
    for t in range(6):
        tr = agent._transition(
            jnp.asarray(rng.uniform(-1, 1, (2, 12)), jnp.float32),
            jnp.asarray([t % 3, (t + 1) % 3], jnp.int32),
            jnp.asarray(rewards[t]),
            jnp.asarray(term[t]),
            jnp.asarray(term[t] | trunc[t]),
            jnp.zeros(2, bool),
            jnp.asarray(nexts[t]),
        )
        buf = replay.add(buf, tr)
    key = jax.random.PRNGKey(3)
    o, a, ret, disc, no = (np.asarray(x) for x in agent._batch(buf, key))
    k_idx = jax.random.split(key)[0]  # the batch's draw of indices (DQN._batch)
    rows, cols = (np.asarray(x) for x in replay.sample_indices(buf, k_idx, cfg.batch_size))
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) > 5  # a spread of samples
    for i, (r, c) in enumerate(zip(rows, cols, strict=True)):
        want, k = 0.0, r
        for j in range(3):
            k = r + j
            want += 0.5**j * rewards[k, c]
            if term[k, c] or trunc[k, c] or k == 5:
                break
        assert ret[i] == pytest.approx(want, rel=1e-6)
        assert disc[i] == pytest.approx(0.0 if term[k, c] else 0.5 ** (k - r + 1))
        np.testing.assert_array_equal(no[i], nexts[k, c])
        assert a[i] == (r % 3 if c == 0 else (r + 1) % 3)


def test_dqn_n_step_needs_the_plain_variant():
    for variant in ("her", "shape"):
        with pytest.raises(ConfigError, match="n_step > 1 needs variant 'dqn'"):
            DQNConfig(variant=variant, n_step=2).validate()
    with pytest.raises(ConfigError, match="n_step"):
        DQNConfig(n_step=0).validate()
    DQNConfig(n_step=4).validate()
