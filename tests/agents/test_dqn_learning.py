"""DQN-family agents must actually learn small tasks; resume must be exact."""

import jax
import numpy as np
import pytest

from rovernav._compile import jit_once
from rovernav.agents.common.driver import RunConfig, json_safe, load_run, train
from rovernav.agents.dqn import DQNConfig, make_train
from rovernav.controllers import random_policy
from rovernav.envs.mars import MarsEnv
from rovernav.evaluation.rollout import rollout, summarize


def _train(cfg, env, params, seeds=2):
    agent = make_train(cfg, env, params)
    ts = jit_once(jax.vmap(agent.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    chunk = jax.jit(jax.vmap(agent.train_chunk))
    for _ in range(cfg.num_chunks):
        ts, m = chunk(ts)
    return agent, ts


def small_mars_task(variant, density, size=6, goal_dist=(3, 12), **config):
    """A 6x6 field and a 40k-step DQN config that learns it in ~10 s (one seed); ``size``,
    ``goal_dist`` (min, max) and ``config`` change the field and the config."""
    env = MarsEnv(size, size)
    params = env.make_params(
        density=density, min_goal_dist=goal_dist[0], max_goal_dist=goal_dist[1]
    )
    cfg = DQNConfig(
        **{
            "variant": variant,
            "total_steps": 40_000,
            "chunk_steps": 20_000,
            "num_envs": 8,
            "learning_starts": 500,
            "hidden": (64, 64),
            "scene_bank": 0,
        }
        | config
    )
    return env, params, cfg


def _greedy(agent, env, params, ts, seed=0, n=300):
    pol = agent.policy()
    p = jax.tree.map(lambda x: x[seed], ts.params)
    return summarize(rollout(env, params, pol, p, jax.random.PRNGKey(11), n))


@pytest.mark.parametrize(
    "variant, density, floor, dtype",
    # Plain DQN gets no help with sparse rewards: it must learn an open 6x6 field, and less
    # well; the HER and shaped variants a cluttered one.
    # One HER case again in mixed precision (bfloat16 products, networks.MLP).
    [
        ("her", 0.15, 0.6, "float32"),
        ("shape", 0.15, 0.6, "float32"),
        ("dqn", 0.0, 0.4, "float32"),
        ("her", 0.15, 0.6, "bfloat16"),
    ],
)
def test_learns_a_small_mars_task(variant, density, floor, dtype):
    env, params, cfg = small_mars_task(variant, density, compute_dtype=dtype)
    agent, ts = _train(cfg, env, params, seeds=1)
    learned = _greedy(agent, env, params, ts)
    rnd = summarize(
        rollout(env, params, random_policy(env, params), None, jax.random.PRNGKey(11), 300)
    )
    # Random walks rarely make it (about 5 %); a learner must do far better.
    assert rnd["success_rate"] < 0.15
    assert learned["success_rate"] > floor, learned
    assert learned["collision_rate"] < 0.2, learned


def test_plain_dqn_reaches_goals_in_sight_on_a_10x10_map():
    """Goals 1-3 steps away, which the rover's window shows: plain DQN must reach nearly all
    of them on their shortest paths. This needs ``goal_input``'s window-scaled offset: with
    the offset over the map size alone (one cell = 0.1 of input) the same run reached 42 %
    and 34 % (SPL 0.29 and 0.26; 2-core AMD EPYC Zen 4), now 100 % (SPL 1.00)."""
    env, params, cfg = small_mars_task(
        "dqn", 0.25, size=10, goal_dist=(1, 3), total_steps=20_000, chunk_steps=10_000
    )
    agent, ts = _train(cfg, env, params, seeds=2)
    for seed in range(2):
        learned = _greedy(agent, env, params, ts, seed=seed)
        assert learned["success_rate"] > 0.9 and learned["spl"] > 0.9, (seed, learned)


def test_resume_is_exact(tmp_path):
    rc = dict(
        env_id="rovernav/Mars-10x10-v0",
        agent="dqn-her",
        seeds=2,
        agent_config={
            "total_steps": 3_000,
            "chunk_steps": 1_000,
            "learning_starts": 200,
            "scene_bank": 64,
            "hidden": [16],
            "buffer_size": 2_000,
        },
        eval_episodes=20,
    )
    full = train(RunConfig(**rc), tmp_path / "full", progress=False)
    part = train(RunConfig(**rc), tmp_path / "part", progress=False, max_chunks=1)
    assert part["stopped_at_chunk"] == 0
    resumed = train(RunConfig(**rc), tmp_path / "part", resume=True, progress=False)
    _, s_full, _ = load_run(tmp_path / "full")
    _, s_part, _ = load_run(tmp_path / "part")
    for a, b in zip(jax.tree.leaves(s_full.params), jax.tree.leaves(s_part.params), strict=True):
        np.testing.assert_array_equal(a, b)
    assert json_safe(full["per_seed"]) == json_safe(resumed["per_seed"])
    rows = (tmp_path / "part" / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3 * 2  # header + 3 chunks x 2 seeds, no duplicates
    # Killed before its first checkpoint (config.json and the metrics header written, no
    # chunk done): --resume starts over, to the same weights and evaluation.
    none = train(RunConfig(**rc), tmp_path / "none", progress=False, max_chunks=0)
    assert none["stopped_at_chunk"] == -1 and not (tmp_path / "none" / "checkpoint.npz").exists()
    again = train(RunConfig(**rc), tmp_path / "none", resume=True, progress=False)
    _, s_none, _ = load_run(tmp_path / "none")
    for a, b in zip(jax.tree.leaves(s_full.params), jax.tree.leaves(s_none.params), strict=True):
        np.testing.assert_array_equal(a, b)
    assert json_safe(full["per_seed"]) == json_safe(again["per_seed"])
    rows = (tmp_path / "none" / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3 * 2
