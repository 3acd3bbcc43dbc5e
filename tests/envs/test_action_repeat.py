"""ActionRepeat (frame skip) and the held greedy policy, checked by hand."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common.config import ConfigError
from rovernav.agents.dqn import DQN, DQNConfig
from rovernav.envs.mars import MarsEnv
from rovernav.envs.position import PositionEnv
from rovernav.envs.wrappers import ActionRepeat, AutoReset
from rovernav.evaluation.policy import held_policy
from tests.envs.test_wrappers_and_gym import _corridor


def test_repeat_discounts_the_substeps_and_stops_at_the_end():
    env, s = _corridor()
    p = env.default_params
    rep = ActionRepeat(env, 3, discount=0.5)
    assert rep.max_episode_steps(p) == -(-env.max_episode_steps(p) // 3)
    obs, s, r, term, trunc, info = rep.step(jax.random.PRNGKey(0), s, 1, p)
    # Three moves right, -1 each: -1 - 0.5 - 0.25.
    assert float(r) == pytest.approx(-1.75)
    assert not bool(term) and not bool(trunc) and int(info["substeps"]) == 3
    np.testing.assert_array_equal(obs["achieved_goal"], [0, 3])
    # One move reaches the goal (0); the two sub-steps after the end change nothing.
    obs, s, r, term, trunc, info = rep.step(jax.random.PRNGKey(1), s, 1, p)
    assert float(r) == 0.0 and bool(term) and bool(info["is_success"])
    assert int(info["substeps"]) == 1 and int(s.t) == 4
    np.testing.assert_array_equal(obs["achieved_goal"], [0, 4])


def test_repeat_one_is_the_env_itself():
    env, s = _corridor()
    p = env.default_params
    a = env.step(jax.random.PRNGKey(0), s, 1, p)
    b = ActionRepeat(env, 1).step(jax.random.PRNGKey(0), s, 1, p)
    for x, y in zip(jax.tree.leaves(a[:5]), jax.tree.leaves(b[:5]), strict=True):
        np.testing.assert_array_equal(x, y)


def test_repeat_keeps_a_target_reached_mid_step():
    # Straight ahead at 0.0025 m a step: TP1 0.061 m out is within 0.05 m after 5 steps; the
    # last of the 8 sub-steps already pursues TP2, yet the step reports TP1 reached.
    env = PositionEnv(n_targets=3)
    p = env.make_params()
    targets = jnp.array([[0.061, 0.0], [0.0, 0.8], [-0.8, 0.0]])
    obs, s = env.init_state(p, targets, jnp.array([0.0, 0.0, 0.0]))
    obs, s, r, term, trunc, info = ActionRepeat(env, 8, 0.99).step(jax.random.PRNGKey(0), s, 1, p)
    assert bool(info["target_reached"]) and int(s.target_index) == 1
    # The reward terms are held-step sums like the reward: +100 for TP1 in them, and the
    # seven -d^2 of the other sub-steps, discounted.
    terms = info["reward_terms"]
    assert float(sum(terms.values())) == pytest.approx(float(r), rel=1e-6)
    assert float(terms["goal"]) == pytest.approx(100.0 * 0.99**4, rel=1e-6)
    assert int(info["substeps"]) == 8 and int(s.t) == 8
    assert float(s.pose[0]) == pytest.approx(8 * 0.0025, abs=1e-6)


def test_autoreset_outside_repeat_resets_after_the_held_step():
    env, s = _corridor()
    p = env.default_params
    ar = AutoReset(ActionRepeat(env, 4))
    obs, s2, r, term, trunc, info = ar.step(jax.random.PRNGKey(0), s, 1, p)
    assert bool(term) and float(r) == -3.0  # -1 -1 -1 then 0 at the goal (discount 1)
    np.testing.assert_array_equal(info["final_obs"]["achieved_goal"], [0, 4])
    assert int(s2.t) == 0


def test_held_policy_chooses_every_k_steps():
    pol = held_policy("t", lambda params, obs: obs + params, 3, jnp.int32(0))
    carry = pol.init(jax.random.PRNGKey(0), jnp.int32(100))
    acts = []
    for t in range(7):
        a, carry = pol.act(carry, jnp.int32(t), None, None)
        acts.append(int(a))
    assert acts == [100, 100, 100, 103, 103, 103, 106]


def test_dqn_repeat_budget_discount_and_checks():
    env = MarsEnv(10, 10)
    p = env.default_params
    cfg = DQNConfig(
        variant="dqn",
        action_repeat=2,
        total_steps=4096,
        num_envs=16,
        chunk_steps=1024,
        scene_bank=0,
    )
    agent = DQN(cfg, env, p)
    assert cfg.steps_per_block == 32  # env steps of one vector step of held actions
    # 4,096 env steps = 128 blocks of 32; warm-up 2,000 steps = 63 blocks; 2 steps a block.
    assert cfg.learn_after_blocks == agent.learn_after_blocks == 63
    assert cfg.gradient_updates == (128 - 63) * 2
    assert agent.gamma == pytest.approx(0.98**2)
    assert agent.horizon == 10  # (10 + 10) steps of the env, held 2 at a time
    with pytest.raises(ConfigError, match="action_repeat"):
        DQNConfig(action_repeat=0).validate()
    with pytest.raises(ConfigError, match="'her' needs action_repeat = 1"):
        DQN(dataclasses.replace(cfg, variant="her"), env, p)
    # A time limit inside a held step would bootstrap with the wrong discount: refused.
    with pytest.raises(ConfigError, match="must divide the env's step limit \\(20 steps\\)"):
        DQN(dataclasses.replace(cfg, action_repeat=3), env, p)
    with pytest.raises(ConfigError, match="action_repeat must be an integer"):
        DQN(dataclasses.replace(cfg, action_repeat=2.5), env, p)


def test_ddpg_repeat_discount_and_budget():
    from rovernav.agents.ddpg import DDPGConfig, make_train

    env = PositionEnv(continuous=True)
    cfg = DDPGConfig(action_repeat=4, total_steps=4096, chunk_steps=1024)
    agent = make_train(cfg, env, env.default_params)
    assert cfg.steps_per_block == cfg.num_envs * cfg.train_freq * 4
    assert agent.gamma == pytest.approx(0.99**4)
    # The deterministic policy holds its (v, w) for 4 steps: 4 distinct choices in 16.
    pol = agent.policy()
    params = agent.init(jax.random.PRNGKey(0)).params
    obs, s = env.reset(jax.random.PRNGKey(1), env.default_params)
    carry = pol.init(jax.random.PRNGKey(2), params)
    seen = []
    for t in range(16):
        a, carry = pol.act(carry, obs, s, None)
        obs, s, *_ = env.step(jax.random.PRNGKey(t), s, a, env.default_params)
        seen.append(tuple(np.asarray(a).round(6)))
    for t in range(16):
        assert seen[t] == seen[4 * (t // 4)]
    assert len(set(seen)) > 1  # it does choose again (the observation changed)
