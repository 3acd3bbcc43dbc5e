"""H-DQN / GDH-DQN: hindsight at both levels value by value, and learning tiny tasks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav._compile import jit_once
from rovernav.agents.common import replay
from rovernav.agents.hdqn import HDQNConfig, HiReplay, make_train
from rovernav.envs.mars.multigoal import MarsMultiEnv
from rovernav.evaluation.rollout import rollout, summarize

G = 0.98


def agent(variant="gdh", **kw):
    env = MarsMultiEnv(5, 5, n_goals=2)
    cfg = HDQNConfig(variant=variant, num_envs=1, batch_size=64, gamma=G, **kw)
    return make_train(cfg, env, env.default_params), env


def obs_batch(pos, goals, visited):
    n = len(pos)
    return {
        "observation": jnp.zeros((n, 50), jnp.uint8),
        "achieved_goal": jnp.asarray(pos, jnp.float32),
        "desired_goal": jnp.asarray([g[0] for g in goals], jnp.float32),
        "goals": jnp.asarray(goals, jnp.float32),
        "visited": jnp.asarray(visited, jnp.uint8),
    }


def test_high_level_goal_relabel_by_hand():
    ag, _ = agent()
    goals = [[(4, 4), (0, 4)]] * 5
    start = obs_batch([(0, 0)] * 5, goals, [[0, 0]] * 5)
    ends = [(2, 1), (2, 1), (2, 1), (0, 4), (4, 4)]
    end = obs_batch(ends, goals, [[0, 0]] * 5)
    b = {
        "obs": start,
        "next_obs": end,
        "ret": jnp.full(5, -7.0),
        "tau": jnp.full(5, 3, jnp.int32),
        "terminated": jnp.array([False, False, True, False, False]),
        "collision": jnp.array([False, False, True, False, False]),
    }
    # Row 0: relabelled with the cell it ended on; row 1: with a later cell (3, 3), the
    # option having gone for slot 0's (4, 4) in vain; row 2: a collision, relabelled with
    # its end cell; row 3: it went for slot 1's (0, 4) and got there, later cell (3, 3);
    # row 4: it reached slot 0's (4, 4), later cell (1, 1).
    cell = jnp.array([[2, 1], [3, 3], [2, 1], [3, 3], [1, 1]], jnp.float32)
    action = ag.hindsight_action(start, jnp.array([1, 0, 0, 1, 0]), end["achieved_goal"])
    np.testing.assert_array_equal(action, [1, 0, 0, 1, 0])
    obs, ret, term, nobs, act = ag.relabel_hi(b, cell, jnp.ones(5, bool), action)
    # The env's rewards: -1 a step, +10 on the step that visits a goal, -50 on a collision.
    # Reached on the third step: -1 - G + 10 G^2; not reached: -(1 + G + G^2);
    # collision on the third step: -1 - G - 50 G^2.
    assert ag.env_params.reward_goal == 10.0 and ag.env_params.reward_step == -1.0
    reach, miss = -1 - G + 10 * G**2, -(1 + G + G**2)
    np.testing.assert_allclose(ret, [reach, miss, -1 - G - 50 * G**2, reach, reach], rtol=1e-6)
    # Only the one-goal tasks that were finished, and the collision, end.
    np.testing.assert_array_equal(term, [True, False, True, False, False])
    # One-goal task (rows 0, 2): the cell in slot 0 (its action now), slot 1 visited.
    np.testing.assert_array_equal(obs["goals"][0], [[2, 1], [2, 1]])
    np.testing.assert_array_equal(np.asarray(obs["visited"])[[0, 2]], [[0, 1]] * 2)
    np.testing.assert_array_equal(np.asarray(nobs["visited"])[[0, 2]], [[1, 1], [0, 1]])
    # Two-goal task: the action's slot keeps the cell it went for, the later cell takes
    # the other slot; the first is visited at the end only if the option got there.
    np.testing.assert_array_equal(obs["goals"][1], [[4, 4], [3, 3]])
    np.testing.assert_array_equal(obs["goals"][3], [[3, 3], [0, 4]])
    np.testing.assert_array_equal(obs["goals"][4], [[4, 4], [1, 1]])
    np.testing.assert_array_equal(np.asarray(obs["visited"])[[1, 3, 4]], [[0, 0]] * 3)
    np.testing.assert_array_equal(np.asarray(nobs["visited"])[[1, 3, 4]], [[0, 0], [0, 1], [1, 0]])
    np.testing.assert_array_equal(act, [0, 0, 0, 1, 0])
    # Every action is a valid node of the relabelled goal set.
    _, valid = ag.nodes(obs)
    assert bool(jnp.take_along_axis(valid, act[:, None], 1).all())
    # Not relabelled: the stored values come back unchanged.
    obs, ret, term, nobs, act = ag.relabel_hi(b, cell, jnp.zeros(5, bool), action)
    np.testing.assert_array_equal(ret, b["ret"])
    np.testing.assert_array_equal(term, b["terminated"])
    np.testing.assert_array_equal(obs["goals"], start["goals"])
    np.testing.assert_array_equal(act, action)


def test_high_level_relabel_one_goal_slot_and_lattice_actions():
    # One goal slot: no room for {went-for, later cell}, so such a sample keeps its goals.
    env1 = MarsMultiEnv(5, 5, n_goals=1)
    ag1 = make_train(HDQNConfig(num_envs=1, batch_size=8, gamma=G), env1, env1.default_params)
    o = obs_batch([(0, 0)], [[(4, 4)]], [[0]])
    e = obs_batch([(2, 1)], [[(4, 4)]], [[0]])
    b = {
        "obs": o,
        "next_obs": e,
        "ret": jnp.array([-7.0]),
        "tau": jnp.array([3], jnp.int32),
        "terminated": jnp.array([False]),
        "collision": jnp.array([False]),
    }
    obs, ret, term, _, act = ag1.relabel_hi(
        b, jnp.array([[3.0, 3.0]]), jnp.array([True]), jnp.array([0])
    )
    np.testing.assert_array_equal(obs["goals"], o["goals"])
    np.testing.assert_array_equal(ret, [-7.0])
    np.testing.assert_array_equal(act, [0])
    # A lattice action (GDH-DQN with waypoints): the one-goal relabel, the action kept.
    ag, _ = agent(waypoints=True)
    k = ag.k_goals
    goals = [[(4, 4), (0, 4)]]
    o = obs_batch([(2, 2)], goals, [[0, 0]])  # empty window: every lattice node free
    way = (2 + int(ag.offsets[0, 0]), 2 + int(ag.offsets[0, 1]))
    e = obs_batch([way], goals, [[0, 0]])
    b = {**b, "obs": o, "next_obs": e}
    action = ag.hindsight_action(o, jnp.array([1]), e["achieved_goal"])
    np.testing.assert_array_equal(action, [k])  # ended on the first lattice node
    obs, ret, term, nobs, act = ag.relabel_hi(b, jnp.array([[3.0, 3.0]]), jnp.array([True]), action)
    np.testing.assert_array_equal(obs["goals"][0], [[3, 3], [3, 3]])
    np.testing.assert_array_equal(np.asarray(obs["visited"]), [[0, 1]])
    np.testing.assert_array_equal(act, [k])
    _, valid = ag.nodes(obs)
    assert bool(valid[0, k])
    np.testing.assert_allclose(ret, [-(1 + G + G**2)], rtol=1e-6)
    assert not bool(term[0])


def test_high_level_samples_skip_empty_columns():
    ag, _ = agent()
    cap = ag.hi_capacity
    data = {"x": jnp.zeros((cap, 3))}
    buf = HiReplay(data, jnp.array([0, 5, 2]), jnp.array([0, 5, 2]))
    rows, cols = ag.hi_sample(buf, jax.random.PRNGKey(0))
    cols = np.asarray(cols)
    assert not (cols == 0).any()  # column 0 has no option yet
    assert set(np.asarray(rows)[cols == 2]) <= {0, 1}


def test_high_level_replay_capacity_in_options():
    # Per env column: hi_buffer_size // num_envs options (0: buffer_size's), and the
    # state's high-level replay has that many rows while the low level keeps buffer_size.
    env = MarsMultiEnv(5, 5, n_goals=2)
    for hi, want in [(0, 4000 // 4), (800, 800 // 4)]:
        cfg = HDQNConfig(num_envs=4, batch_size=32, buffer_size=4000, hi_buffer_size=hi)
        ag = make_train(cfg, env, env.default_params)
        ts = jax.eval_shape(ag.init, jax.random.PRNGKey(0))
        assert ag.hi_capacity == want and ag.capacity_t == 1000
        assert jax.tree.leaves(ts.hi_buffer.data)[0].shape[:2] == (want, 4)
    with pytest.raises(Exception, match="hi_buffer_size"):
        HDQNConfig(hi_buffer_size=-1).validate()


def test_hindsight_action_is_the_node_reached():
    ag, _ = agent()
    o = obs_batch([(0, 0)] * 3, [[(4, 4), (0, 4)]] * 3, [[0, 0], [0, 0], [0, 1]])
    end = jnp.array([[0, 4], [1, 1], [0, 4]])
    a = ag.hindsight_action(o, jnp.array([0, 0, 0]), end)
    # Ended on goal slot 1 -> action 1; on no node -> the chosen 0; on a visited goal
    # (not a valid node) -> the chosen 0.
    np.testing.assert_array_equal(a, [1, 0, 0])


def test_high_level_future_cells_stay_in_the_episode():
    ag, _ = agent()
    cap = ag.hi_capacity
    ends = jnp.zeros((cap, 1, 2), jnp.float32)
    ends = ends.at[0, 0].set(jnp.array([1, 1.0])).at[1, 0].set(jnp.array([2, 2.0]))
    ends = ends.at[2, 0].set(jnp.array([3, 3.0])).at[3, 0].set(jnp.array([4, 4.0]))
    done = jnp.zeros((cap, 1), bool).at[2, 0].set(True)  # episode: options 0..2; then 3
    data = {"next_obs": {"achieved_goal": ends}, "done": done}
    buf = HiReplay(data, jnp.array([4]), jnp.array([4]))
    rows = jnp.array([0] * 200 + [2] * 50 + [3] * 50)
    cells = np.asarray(ag.hi_future_cells(buf, jax.random.PRNGKey(0), rows, jnp.zeros(300, int)))
    first = {tuple(c) for c in cells[:200]}
    assert first == {(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)}  # never the next episode's (4, 4)
    assert {tuple(c) for c in cells[200:250]} == {(3.0, 3.0)}
    assert {tuple(c) for c in cells[250:]} == {(4.0, 4.0)}


def lo_column(cells, goal=4.0):
    """Low-level observations of one env column at ``cells``, all toward ``goal``."""
    n = len(cells)
    return {
        "observation": jnp.zeros((n, 1, 50), jnp.uint8),
        "achieved_goal": jnp.asarray(cells, jnp.float32)[:, None],
        "desired_goal": jnp.full((n, 1, 2), goal),
    }


def lo_buffer(ag, data):
    """A low-level replay holding ``data``'s rows (leaves ``(n, 1, ...)``) first."""
    n = data["action"].shape[0]
    cap = ag.capacity_t
    data = jax.tree.map(lambda x: jnp.zeros((cap, *x.shape[1:]), x.dtype).at[:n].set(x), data)
    return replay.ReplayState(data, jnp.int32(n), jnp.int32(n))


def test_low_level_relabel_within_options():
    ag, env = agent(her_k=1_000_000)  # relabel (almost) every sample
    # One column: an option of 3 steps (0,0)->(0,1)->(0,2)->(1,2) toward (4, 4), then a new
    # option. ``done`` marks option ends, which bound the relabelling.
    path = [(0, 1), (0, 2), (1, 2), (2, 2)]
    prev = [(0, 0), (0, 1), (0, 2), (1, 2)]
    n = len(path)
    data = {
        "obs": lo_column(prev),
        "action": jnp.ones((n, 1), jnp.int32),
        "terminated": jnp.zeros((n, 1), bool),
        "done": jnp.array([[False], [False], [True], [True]]),
        "collision": jnp.zeros((n, 1), bool),
        "next_obs": lo_column(path),
    }
    buf = lo_buffer(ag, data)
    obs, action, reward, term, nobs = ag.lo_batch(buf, jax.random.PRNGKey(1))
    g = np.asarray(obs["desired_goal"])
    ach = np.asarray(nobs["achieved_goal"])
    start = np.asarray(obs["achieved_goal"])
    for gi, ai, si, ri, ti in zip(g, ach, start, np.asarray(reward), np.asarray(term), strict=True):
        row = prev.index(tuple(int(v) for v in si))
        later = {path[j] for j in range(row, 3 if row < 3 else 4)}  # same option, not before
        assert tuple(int(v) for v in gi) in later
        hit = bool(np.all(gi == ai))
        assert ri == (0.0 if hit else -1.0) and bool(ti) == hit


@pytest.mark.parametrize("variant", ["gdh", "hdqn"])
@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_low_level_collision_reward_scale(variant, scale):
    # Two stored steps toward (4, 4): a move (0,0)->(0,1), then a collision at (0,1). The
    # low level's reward is -1 for the move and scale * the env's -50 for the collision,
    # whatever goal a sample is relabelled with (-50 * 1.2 = -60, worked by hand).
    ag, env = agent(variant, her_k=4, lo_collision_scale=scale)
    data = {
        "obs": lo_column([(0, 0), (0, 1)]),
        "action": jnp.ones((2, 1), jnp.int32),
        "terminated": jnp.array([[False], [True]]),
        "done": jnp.array([[False], [True]]),
        "collision": jnp.array([[False], [True]]),
        "next_obs": lo_column([(0, 1), (0, 1)]),
    }
    buf = lo_buffer(ag, data)
    obs, action, reward, term, nobs = ag.lo_batch(buf, jax.random.PRNGKey(3))
    start = np.asarray(obs["achieved_goal"])
    goal = np.asarray(obs["desired_goal"])
    reward, term = np.asarray(reward), np.asarray(term)
    hit = start[:, 1] == 1  # the collision's samples
    assert hit.any() and (~hit).any()
    assert np.all(reward[hit] == -50.0 * scale) and np.all(term[hit])
    # The move's samples: 0 and terminal when relabelled with the cell it reached, else -1.
    reached = np.all(goal[~hit] == (0, 1), axis=-1)
    assert np.all(reward[~hit] == np.where(reached, 0.0, -1.0))
    assert np.array_equal(term[~hit], reached)


def _learn(variant, **kw):
    env = MarsMultiEnv(5, 5, n_goals=2)
    params = env.make_params(density=0.1, min_goal_dist=2, max_goal_dist=6)
    cfg = HDQNConfig(
        variant=variant,
        total_steps=40_000,
        num_envs=8,
        buffer_size=20_000,
        hidden=(64, 64),
        hi_hidden=(64, 64),
        learning_starts=500,
        chunk_steps=10_000,
        scene_bank=0,
        **kw,
    )
    ag = make_train(cfg, env, params)
    ts = jit_once(jax.vmap(ag.init))(jax.random.split(jax.random.PRNGKey(0), 2))
    chunk = jax.jit(jax.vmap(ag.train_chunk))
    for _ in range(cfg.num_chunks):
        ts, m = chunk(ts)
    pol = ag.policy()
    fn = jit_once(jax.vmap(lambda p: rollout(env, params, pol, p, jax.random.PRNGKey(5), 300)))
    res = jax.device_get(fn(ts.params))
    return [summarize(jax.tree.map(lambda x, s=s: x[s], res))["success_rate"] for s in range(2)]


def test_random_policy_fails_the_tiny_scene():
    from rovernav.controllers import random_policy

    env = MarsMultiEnv(5, 5, n_goals=2)
    params = env.make_params(density=0.1, min_goal_dist=2, max_goal_dist=6)
    res = rollout(env, params, random_policy(env, params), None, jax.random.PRNGKey(5), 2000)
    assert summarize(res)["success_rate"] < 0.05  # 1.7 % measured


@pytest.mark.parametrize("variant, kw", [("gdh", {}), ("hdqn", {"waypoints": True})])
def test_learns_a_tiny_multi_goal_scene(variant, kw):
    ok = _learn(variant, **kw)
    # Both seeds must visit both goals on most of 300 fresh scenes (random: under 5 %).
    assert min(ok) >= 0.7, ok


def test_low_level_explores_on_its_own_schedule():
    """The low level's epsilon follows ``lo_exploration_fraction``, not the high level's."""
    env = MarsMultiEnv(5, 5, n_goals=2)
    cfg = HDQNConfig(
        total_steps=8_000, num_envs=8, chunk_steps=2_000, exploration_fraction=0.5,
        lo_exploration_fraction=0.05, scene_bank=0, hidden=(16,), hi_hidden=(16,),
    )
    ag = make_train(cfg, env, env.default_params)
    blocks = cfg.num_chunks * cfg.blocks_per_chunk  # 1,000 blocks of 8 env steps
    lo_end, hi_end = int(0.05 * blocks), int(0.5 * blocks)
    assert float(ag.lo_eps(lo_end)) == 0.0 and float(ag.eps(lo_end)) == pytest.approx(0.9)
    assert float(ag.eps(hi_end)) == 0.0
    # With the high level fully random and the low level greedy, every low-level action
    # written to replay is the low-level greedy action for the chosen subgoal.
    @jax.jit
    def step(ts, lo_eps):
        new, _ = ag._env_step(ts, jnp.float32(1.0), lo_eps)
        row = (new.lo_buffer.head - 1) % new.lo_buffer.data["action"].shape[0]
        lo_obs = jax.tree.map(lambda x: x[row], new.lo_buffer.data["obs"])
        greedy = jnp.argmax(ag.lo_q(ts.lo.params, lo_obs), axis=-1)
        return new, (new.lo_buffer.data["action"][row] == greedy).mean()

    ts = jit_once(ag.init)(jax.random.PRNGKey(0))
    for _ in range(5):
        ts, agree = step(ts, jnp.float32(0.0))
        assert float(agree) == 1.0
    _, agree = step(ts, jnp.float32(1.0))  # a random low level: not all 8 actions greedy
    assert float(agree) < 1.0
