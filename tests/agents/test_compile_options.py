"""Run-once programs compiled with ``rovernav._compile.once_options`` give the same bits
as at XLA's default optimisation level (the claim ``rovernav/_compile.py`` rests on)."""

import jax
import numpy as np
import pytest

from rovernav._compile import jit_once, once_options
from rovernav.agents.common.driver import Run, RunConfig, over_seeds
from rovernav.evaluation.rollout import rollout

#: A Mars agent (GDH-DQN: two networks, the multi-goal generator) and a position one.
CASES = [
    ("rovernav/Mars-10x10-MultiGoal-v0", "gdh-dqn", {"hidden": [16], "scene_bank": 0}),
    ("rovernav/KheperaPositionContinuous-Obstacles-v0", "ddpg", {"actor_hidden": [16]}),
]


def _same(x, y):
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()


def same_bits(a, b):
    """Equal bytes, leaf by leaf (NaN equals NaN: the position env's ``shortest``)."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    pairs = zip(la, lb, strict=True)
    return len(la) == len(lb) and all(_same(np.asarray(x), np.asarray(y)) for x, y in pairs)


@pytest.mark.parametrize(("env_id", "agent", "cfg"), CASES)
def test_init_and_evaluation_are_bit_identical_at_the_run_once_level(env_id, agent, cfg):
    assert once_options() == {"xla_backend_optimization_level": 1}  # tests run on the CPU
    run = Run(RunConfig(env_id=env_id, agent=agent, seeds=2, agent_config=cfg)).prepare()
    keys = run.seed_keys()
    fresh = over_seeds(run.agent.init, 2)(keys)
    state = run.init(keys)  # the driver's: compiled with once_options
    assert same_bits(state, fresh)
    # A greedy evaluation of the (untrained) networks on fresh scenes.
    policy, key = run.agent.policy(), jax.random.PRNGKey(3)
    fn = lambda p: rollout(run.env, run.eval_params, policy, p, key, 16)  # noqa: E731
    assert same_bits(over_seeds(fn, 2, once=True)(state.params), over_seeds(fn, 2)(state.params))


def test_jit_once_inside_a_trace_is_a_plain_jit():
    f = jit_once(lambda x: x * 2.0 + 1.0)
    x = np.arange(4.0, dtype=np.float32)
    np.testing.assert_array_equal(f(x), 2 * x + 1)
    # Nested in another jit or under vmap JAX refuses compiler options; the wrapper then
    # calls the plain jitted function.
    np.testing.assert_array_equal(jax.jit(lambda y: f(y) - 1.0)(x), 2 * x)
    np.testing.assert_array_equal(jax.vmap(f)(x[:, None])[:, 0], 2 * x + 1)
