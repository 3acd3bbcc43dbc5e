"""Env.mirror (the reflection an env is symmetric under) and the agents' mirror option."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common.config import ConfigError
from rovernav.agents.ddpg import DDPGConfig
from rovernav.agents.ddpg import make_train as make_ddpg
from rovernav.agents.dqn import DQNConfig
from rovernav.agents.dqn import make_train as make_dqn
from rovernav.envs.core import Mirror
from rovernav.envs.mars import MarsEnv
from rovernav.envs.position import PositionEnv
from rovernav.envs.position.layout import Layout
from rovernav.envs.wrappers import ActionRepeat, AutoReset

#: Obstacles symmetric about the x axis (the walls are too), one circle in IR view of the
#: start pose below.
SYMMETRIC = Layout(
    circles=((0.45, 0.3, 0.06), (0.45, -0.3, 0.06)),
    boxes=((-0.55, -0.15, -0.45, 0.15),),
)


def _pair(env, p, pose, target):
    """A state and its mirror image about the world's x axis (y -> -y, heading ->
    -heading), each built by the env (its IR ring read at its own pose)."""
    flip = jnp.asarray([1.0, -1.0, -1.0])
    _, s = env.init_state(p, jnp.asarray([target], jnp.float32), jnp.asarray(pose, jnp.float32))
    _, sm = env.init_state(
        p, jnp.asarray([target], jnp.float32) * flip[:2], flip * jnp.asarray(pose)
    )
    return s, sm


@pytest.mark.parametrize("continuous", [False, True])
def test_the_khepera_mirror_maps_steps_onto_mirrored_steps(continuous):
    env = PositionEnv(continuous=continuous, obstacles=SYMMETRIC)
    p = env.default_params
    m = env.mirror(p)
    m.check()
    s, sm = _pair(env, p, [0.3, 0.22, -0.5], [0.7, 0.5])
    np.testing.assert_allclose(env.get_obs(sm, p), m.obs(env.get_obs(s, p)), atol=1e-6)
    actions = [[0.05, 0.7], [0.02, -0.3], [0.04, 0.0]] if continuous else [0, 2, 2, 1, 0]
    ir_seen = False
    for a in actions * 4:
        a = jnp.asarray(a)
        am = m.q_row(jnp.arange(3))[a] if not continuous else m.action(a)
        o, s, r, term, _, _ = env.step(jax.random.PRNGKey(0), s, a, p)
        om, sm, rm, termm, _, _ = env.step(jax.random.PRNGKey(0), sm, am, p)
        np.testing.assert_allclose(om, m.obs(o), atol=1e-5)
        assert float(rm) == pytest.approx(float(r), abs=1e-5) and bool(termm) == bool(term)
        ir_seen |= bool((o[4:] != o[jnp.asarray(m.obs_perm[4:])]).any())
    assert ir_seen  # the IR ring read the circle on one side only, so the swap was tested


def test_mirror_check_refuses_maps_that_are_not_reflections():
    Mirror((1, 0, 2), (1.0, 1.0, -1.0), (2, 1, 0)).check()
    with pytest.raises(ValueError, match="not its own inverse"):
        Mirror((1, 2, 0), (1.0, 1.0, 1.0), (0,)).check()
    with pytest.raises(ValueError, match="not its own inverse"):
        Mirror((1, 0), (1.0, -1.0), (0,)).check()  # swapped with a sign flip one way only
    with pytest.raises(ValueError, match="signed permutation"):
        Mirror((0, 0), (1.0, 1.0), (0,)).check()


def test_wrappers_pass_the_mirror_through():
    env = PositionEnv()
    p = env.default_params
    assert AutoReset(ActionRepeat(env, 4)).mirror(p) == env.mirror(p)
    assert MarsEnv(10, 10).mirror(MarsEnv(10, 10).default_params) is None


def _symmetric_obs():
    # d, Oc = 0, v, w = 0, IR equal on mirrored sensors: the mirror image is itself.
    return jnp.asarray([0.6, 0.0, 0.03, 0.0, 0.1, 0.2, 0.3, 0.4, 0.3, 0.2, 0.1, 0.5])


def test_mirrored_ddpg_actor_is_equivariant_and_its_critic_invariant():
    env = PositionEnv(continuous=True)
    p = env.default_params
    cfg = DDPGConfig(mirror=True, actor_hidden=(16, 16), critic_hidden=(16, 16), final_init=0.3)
    ag = make_ddpg(cfg, env, p)
    ts = ag.init(jax.random.PRNGKey(0))
    m = ag.mirror
    obs = jax.random.uniform(jax.random.PRNGKey(1), (6, 12))
    u = ag.actor_u(ts.params, obs)
    assert np.abs(np.asarray(u[:, 1])).max() > 1e-3  # not trivially zero
    np.testing.assert_allclose(
        ag.actor_u(ts.params, m.obs(obs)), u * jnp.asarray([1.0, -1.0]), atol=1e-6
    )
    q = ag.q_value(ts.critic_params, obs, u)
    np.testing.assert_allclose(ag.q_value(ts.critic_params, m.obs(obs), m.action(u)), q, rtol=1e-5)
    # Target dead ahead, nothing sensed asymmetrically: the actor drives straight.
    assert float(ag.greedy_action(ts.params, _symmetric_obs())[1]) == pytest.approx(0.0, abs=1e-6)
    # Without the option the same init does turn there.
    plain = make_ddpg(
        DDPGConfig(actor_hidden=(16, 16), critic_hidden=(16, 16), final_init=0.3), env, p
    )
    ts0 = plain.init(jax.random.PRNGKey(0))
    assert abs(float(plain.greedy_action(ts0.params, _symmetric_obs())[1])) > 1e-4


def test_mirrored_dqn_swaps_the_turns():
    env = PositionEnv()
    p = env.default_params
    for dtype in ("float32", "bfloat16"):
        ag = make_dqn(DQNConfig(mirror=True, hidden=(16,), compute_dtype=dtype), env, p)
        ts = ag.init(jax.random.PRNGKey(0))
        obs = jax.random.uniform(jax.random.PRNGKey(1), (6, 12))
        q = ag.q_values(ts.params, obs)
        np.testing.assert_allclose(
            ag.q_values(ts.params, ag.mirror.obs(obs)), q[:, ::-1], rtol=1e-5
        )
        q0 = ag.q_values(ts.params, _symmetric_obs())
        assert float(q0[0]) == pytest.approx(float(q0[2]), rel=1e-6)


def test_mirror_needs_an_env_with_one():
    mars = MarsEnv(10, 10)
    with pytest.raises(ConfigError, match="mirror=true"):
        make_dqn(DQNConfig(variant="her", mirror=True), mars, mars.default_params)
