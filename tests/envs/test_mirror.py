"""Env.mirror (the reflection an env is symmetric under) and the agents' mirror option."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common.config import ConfigError
from rovernav.agents.common.mirror import symmetrized
from rovernav.agents.ddpg import DDPGConfig
from rovernav.agents.ddpg import make_train as make_ddpg
from rovernav.agents.dqn import DQNConfig
from rovernav.agents.dqn import make_train as make_dqn
from rovernav.envs.core import Mirror
from rovernav.envs.mars import MarsEnv
from rovernav.envs.position import PositionEnv
from rovernav.envs.position.layout import Layout, layout_scene, mirror_axes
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


#: (start pose, target, action, steps): the circle at (0.45, 0.3) seen by the front-left,
#: then the left, then the back-left sensor (pairs 2/4, 1/5, 0/6), then a drive straight
#: into the box, which ends the episode (a failure).
DRIVES = [
    ([0.3, 0.22, -0.5], [0.7, 0.5], "turn", 12),
    ([0.3, 0.22, -1.2], [0.7, 0.5], "turn", 6),
    ([0.42, 0.1, -1.0], [0.7, -0.5], "turn", 6),
    ([-0.25, 0.05, 3.1], [0.7, 0.5], "straight", 60),
]


@pytest.mark.parametrize("continuous", [False, True])
def test_the_khepera_mirror_maps_steps_onto_mirrored_steps(continuous):
    env = PositionEnv(continuous=continuous, obstacles=SYMMETRIC)
    p = env.default_params
    m = env.mirror(p)
    m.check()
    ir = jnp.asarray(m.obs_perm[4:]) - 4  # within the IR block
    asym = np.zeros(8, bool)  # sensors that read differently from their mirror partner
    ended = False
    for pose, target, kind, n in DRIVES:
        s, sm = _pair(env, p, pose, target)
        np.testing.assert_allclose(env.get_obs(sm, p), m.obs(env.get_obs(s, p)), atol=1e-6)
        if continuous:
            a = jnp.asarray([0.04, 0.6] if kind == "turn" else [0.05, 0.0])
            am = m.action(a)
        else:
            a = jnp.int32(2 if kind == "turn" else 1)
            am = m.q_row(jnp.arange(3))[a]
        for _ in range(n):
            o, s, r, term, _, _ = env.step(jax.random.PRNGKey(0), s, a, p)
            om, sm, rm, termm, _, _ = env.step(jax.random.PRNGKey(0), sm, am, p)
            np.testing.assert_allclose(om, m.obs(o), atol=1e-5)
            assert float(rm) == pytest.approx(float(r), abs=1e-4)
            assert bool(termm) == bool(term)
            asym |= np.asarray(o[4:] != o[4:][ir])
            if bool(term):
                ended = True
                assert float(r) == p.reward_failure
                break
    assert asym[[0, 1, 2, 4, 5, 6]].all(), asym  # every swapped pair was tested
    assert ended


def test_only_mirror_symmetric_arenas_have_a_mirror():
    free = PositionEnv()
    assert free.mirror(free.default_params) is not None
    assert free.mirror(free.test_params()) is None  # its fixed target bearings are not
    assert PositionEnv(obstacles=SYMMETRIC).mirror(PositionEnv(obstacles=SYMMETRIC).default_params)
    assert PositionEnv(obstacles=True).mirror(PositionEnv(obstacles=True).default_params) is None
    p = free.make_params(random_heading=False, start_heading=0.7)
    assert free.mirror(p) is None  # a fixed heading off both axes has no mirror image
    # Mirror-symmetric about the vertical line only: still a reflection.
    one_side = Layout(boxes=((0.3, 0.1, 0.4, 0.2), (-0.4, 0.1, -0.3, 0.2)))
    env = PositionEnv(obstacles=one_side)
    assert env.mirror(env.default_params) is not None
    assert env.mirror(env.make_params(random_heading=False, start_heading=0.0)) is None
    # No walls: the failure square about the origin still needs the line through it.
    open_env = PositionEnv(wall_half=None)
    assert open_env.mirror(open_env.make_params(start_x=0.05, start_y=0.0)) is not None
    assert open_env.mirror(open_env.make_params(start_x=0.05, start_y=0.05)) is None
    with pytest.raises(ConfigError, match="mirror-symmetric"):
        ob = PositionEnv(continuous=True, obstacles=True)
        make_ddpg(DDPGConfig(mirror=True), ob, ob.default_params)


def test_mirror_check_refuses_maps_that_are_not_reflections():
    Mirror((1, 0, 2), (1.0, 1.0, -1.0), (2, 1, 0)).check()
    with pytest.raises(ValueError, match="not its own inverse"):
        Mirror((1, 2, 0), (1.0, 1.0, 1.0), (0,)).check()
    with pytest.raises(ValueError, match="not its own inverse"):
        Mirror((1, 0), (1.0, -1.0), (0,)).check()  # swapped with a sign flip one way only
    with pytest.raises(ValueError, match="signed permutation"):
        Mirror((0, 0), (1.0, 1.0), (0,)).check()
    with pytest.raises(ValueError, match="signed permutation"):
        Mirror((1, 0), (2.0, 0.5), (0,)).check()  # scales, not signs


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
    with pytest.raises(ConfigError, match="mirror-symmetric"):
        make_dqn(DQNConfig(variant="her", mirror=True), mars, mars.default_params)


def test_mirror_axes_by_hand():
    walls = layout_scene(None, 1.2)
    assert mirror_axes(walls, (0.0, 0.0)) == ("x", "y")
    assert mirror_axes(walls, (0.1, 0.0)) == ("x",)
    # A box flipped about y = 0 trades its ymin and ymax: symmetric only when centred.
    assert mirror_axes(layout_scene(Layout(boxes=((0.2, -0.1, 0.3, 0.1),)), 1.2), (0, 0)) == ("x",)
    assert mirror_axes(layout_scene(Layout(boxes=((0.2, -0.1, 0.3, 0.3),)), 1.2), (0, 0)) == ()
    # Segments match with their ends in either order, and within the tolerance.
    segs = Layout(segments=((0.3, 0.1, 0.3, 0.2), (-0.3, 0.2, -0.3000001, 0.1)))
    assert mirror_axes(layout_scene(segs, 1.2), (0.0, 0.0)) == ("y",)
    near = Layout(circles=((0.3000004, 0.5, 0.05), (0.3000006, -0.5, 0.05)))
    assert mirror_axes(layout_scene(near, 1.2), (0.0, 0.0)) == ("x",)
    assert mirror_axes(layout_scene(Layout(circles=((0.3, 0.5, 0.05),)), 1.2), (0, 0)) == ()


def test_the_gated_mirror_holds_only_where_nothing_is_sensed():
    m = Mirror((1, 0, 2, 3), (1.0, 1.0, -1.0, 1.0), (0,), (), gate=(2, 3))
    m.check()
    x = jnp.asarray([[0.3, 0.4, 0.0, 0.0], [0.3, 0.4, 0.0, 0.2], [0.1, 0.0, -0.5, 0.0]])
    np.testing.assert_array_equal(m.holds(x), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(Mirror((0,), (1.0,), (0,)).holds(jnp.zeros((2, 1))), [1, 1])
    with pytest.raises(ValueError, match="gate index"):
        Mirror((0, 1), (1.0, 1.0), (0,), (), gate=(2,)).check()
    # The Khepera's gated map is the plain one's, gated on the IR block, in any layout.
    for obstacles in (False, True):
        env = PositionEnv(obstacles=obstacles)
        g = env.mirror_unsensed(env.default_params)
        assert g.gate == tuple(range(4, 12))
        assert g.obs_perm == PositionEnv().mirror(PositionEnv().default_params).obs_perm
    env = PositionEnv(obstacles=True)
    assert AutoReset(ActionRepeat(env, 4)).mirror_unsensed(env.default_params) == g
    assert MarsEnv(10, 10).mirror_unsensed(MarsEnv(10, 10).default_params) is None


def test_symmetrized_with_a_gate_by_hand():
    # f(x) = x[..., :2] * (1, 2); image map flips the second coordinate's sign.
    f = lambda x: x * jnp.asarray([1.0, 2.0])  # noqa: E731
    x = jnp.asarray([[1.0, 3.0], [1.0, 3.0]])
    mx = jnp.asarray([[5.0, 7.0], [5.0, 7.0]])
    flip = lambda y: y * jnp.asarray([1.0, -1.0])  # noqa: E731
    out = symmetrized(f, (x,), (mx,), flip, holds=jnp.asarray([1.0, 0.0]))
    # Holds: ((1, 6) + (5, -14)) / 2 = (3, -4); not: the plain f(x) = (1, 6).
    np.testing.assert_allclose(out, [[3.0, -4.0], [1.0, 6.0]])


def _sensed(obs, k):
    """``obs`` with IR sensor ``k`` (0-7) reading 0.4, the others 0."""
    return obs.at[..., 4:].set(0.0).at[..., 4 + k].set(0.4)


def test_gated_ddpg_and_dqn_are_symmetric_where_nothing_is_sensed_and_plain_elsewhere():
    env = PositionEnv(continuous=True, obstacles=True)  # DEFAULT_LAYOUT: no mirror of its own
    p = env.default_params
    nets = dict(actor_hidden=(16, 16), critic_hidden=(16, 16), final_init=0.3)
    with pytest.raises(ConfigError, match="mirror-symmetric"):
        make_ddpg(DDPGConfig(mirror=True, **nets), env, p)
    with pytest.raises(ConfigError, match="needs mirror=true"):
        make_ddpg(DDPGConfig(mirror_gate=True, **nets), env, p)
    ag = make_ddpg(DDPGConfig(mirror=True, mirror_gate=True, **nets), env, p)
    plain = make_ddpg(DDPGConfig(**nets), env, p)
    ts = ag.init(jax.random.PRNGKey(0))
    m = ag.mirror
    obs = jax.random.uniform(jax.random.PRNGKey(1), (6, 12)).at[:, 4:].set(0.0)
    u = ag.actor_u(ts.params, obs)
    assert np.abs(np.asarray(u[:, 1])).max() > 1e-3
    np.testing.assert_allclose(
        ag.actor_u(ts.params, m.obs(obs)), u * jnp.asarray([1.0, -1.0]), atol=1e-6
    )
    q = ag.q_value(ts.critic_params, obs, u)
    np.testing.assert_allclose(ag.q_value(ts.critic_params, m.obs(obs), m.action(u)), q, rtol=1e-5)
    straight = _symmetric_obs().at[4:].set(0.0)
    assert float(ag.greedy_action(ts.params, straight)[1]) == pytest.approx(0.0, abs=1e-6)
    # An obstacle dead ahead (front sensor 3): symmetric observation, yet the gated actor
    # may turn; it is the plain network there, the same params giving the same output.
    for k in (3, 2):
        s = _sensed(obs, k)
        np.testing.assert_allclose(ag.actor_u(ts.params, s), plain.actor_u(ts.params, s), atol=1e-6)
        np.testing.assert_allclose(
            ag.q_value(ts.critic_params, s, u), plain.q_value(ts.critic_params, s, u), rtol=1e-6
        )
    assert abs(float(ag.greedy_action(ts.params, _sensed(straight, 3))[1])) > 1e-4
    # The advantage critic (V and A) is symmetrized the same way.
    adv = make_ddpg(
        DDPGConfig(mirror=True, mirror_gate=True, critic_form="advantage", **nets), env, p
    )
    ats = adv.init(jax.random.PRNGKey(0))
    ref = jnp.flip(u, axis=0)
    qa = adv.q_value(ats.critic_params, obs, u, ref)
    qm = adv.q_value(ats.critic_params, m.obs(obs), m.action(u), m.action(ref))
    np.testing.assert_allclose(qm, qa, rtol=1e-5)
    np.testing.assert_allclose(
        adv.state_value(ats.critic_params, m.obs(obs)),
        adv.state_value(ats.critic_params, obs),
        rtol=1e-5,
    )
    s = _sensed(obs, 3)
    assert not np.allclose(
        adv.state_value(ats.critic_params, s), adv.state_value(ats.critic_params, m.obs(s))
    )

    denv = PositionEnv(obstacles=True)
    dq = make_dqn(DQNConfig(mirror=True, mirror_gate=True, hidden=(16,)), denv, p)
    dplain = make_dqn(DQNConfig(hidden=(16,)), denv, p)
    dts = dq.init(jax.random.PRNGKey(0))
    qv = dq.q_values(dts.params, obs)
    np.testing.assert_allclose(dq.q_values(dts.params, dq.mirror.obs(obs)), qv[:, ::-1], rtol=1e-5)
    s = _sensed(obs, 3)
    np.testing.assert_allclose(
        dq.q_values(dts.params, s), dplain.q_values(dts.params, s), rtol=1e-6
    )
