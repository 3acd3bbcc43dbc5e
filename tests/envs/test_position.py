"""Khepera IV position control: dynamics, rewards and ends by hand, layouts, compile-once."""

import math

import chex
import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rovernav  # noqa: F401  (registers the ids)
from rovernav.envs.gym import ENV_SPECS, make_env
from rovernav.envs.position import (
    SEQUENCE_BEARINGS_DEG,
    TEST_BEARINGS_DEG,
    Layout,
    LayoutError,
    PositionConfigError,
    PositionEnv,
    layout_scene,
)
from rovernav.envs.position.viewer import episode_frames, plot_paths, write_gif
from rovernav.envs.sim import integrate_pose, ir_readings

POSITION_IDS = [
    "rovernav/KheperaPosition-v0",
    "rovernav/KheperaPosition-Obstacles-v0",
    "rovernav/KheperaPositionContinuous-v0",
    "rovernav/KheperaPositionContinuous-Obstacles-v0",
]
KEY = jax.random.PRNGKey(0)


# One env per static form, each step jitted once for the whole module: every new env or
# eager call costs a compile (~0.6 s), the test budget is seconds.
@pytest.fixture(scope="module")
def cont():
    return PositionEnv(continuous=True)


@pytest.fixture(scope="module")
def step(cont):
    return jax.jit(cont.step)


@pytest.fixture(scope="module")
def three():
    """The three-target obstacle env with reset and step that may each trace only once."""
    env = PositionEnv(continuous=True, obstacles=True, n_targets=3)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def reset(key, params):
        return env.reset(key, params)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(key, state, action, params):
        return env.step(key, state, action, params)

    return env, reset, step


def test_reset_training_and_test_targets(cont):
    p = cont.default_params
    keys = jax.random.split(KEY, 64)
    reset = jax.jit(jax.vmap(cont.reset, in_axes=(0, None)))
    obs, s = reset(keys, p)
    assert obs.shape == (64, 12) and obs.dtype == jnp.float32
    np.testing.assert_allclose(obs[:, 0], 0.8, atol=1e-5)  # training circle
    np.testing.assert_allclose(s.pose[:, :2], 0.0)
    assert np.ptp(np.asarray(s.pose[:, 2])) > 3.0  # random headings
    assert np.all(obs[:, 2:] == 0.0)  # at rest, nothing in IR range
    space = cont.observation_space(p)
    assert all(bool(space.contains(o)) for o in obs[:4])

    pt = cont.test_params()
    obs, s = reset(keys, pt)
    np.testing.assert_allclose(obs[:, 0], 0.95, atol=1e-5)
    np.testing.assert_array_equal(s.pose[:, 2], 0.0)
    bearings = np.rad2deg(np.arctan2(s.targets[:, 0, 1], s.targets[:, 0, 0])) % 360
    assert set(np.round(bearings).astype(int)) == {int(b) % 360 for b in TEST_BEARINGS_DEG}
    # A fixed test target: TP1 at 178 degrees.
    _, s = reset(keys, cont.test_params(test_target=0))
    tp1 = [0.95 * math.cos(math.radians(178)), 0.95 * math.sin(math.radians(178))]
    np.testing.assert_allclose(s.targets[:, 0], np.tile(tp1, (64, 1)), atol=1e-6)


def test_observation_by_hand(cont):
    p = cont.default_params
    obs, _ = cont.init_state(p, jnp.array([[0.5, 0.5]]), jnp.array([0.0, 0.0, math.pi / 2]))
    # d = |(0.5, 0.5)| and the target lies 45 degrees to the right of the heading.
    assert float(obs[0]) == pytest.approx(math.sqrt(0.5), rel=1e-6)
    assert float(obs[1]) == pytest.approx(-math.pi / 4, rel=1e-6)
    # Oc wraps: heading -170 deg, target at bearing +170 deg is 20 deg to the right.
    obs, _ = cont.init_state(
        p,
        jnp.array([[math.cos(math.radians(170)), math.sin(math.radians(170))]]),
        jnp.array([0.0, 0.0, math.radians(-170)]),
    )
    assert float(obs[1]) == pytest.approx(math.radians(-20), abs=1e-5)


@pytest.fixture(scope="module")
def discrete():
    env = PositionEnv(continuous=False)
    return env, jax.jit(env.step)


@pytest.mark.parametrize(
    "action, w", [(0, -math.pi / 4), (1, 0.0), (2, math.pi / 4), (7, math.pi / 4)]
)
def test_discrete_actions(discrete, action, w):
    env, step = discrete
    p = env.default_params
    _, s = env.init_state(p, jnp.array([[0.8, 0.0]]), jnp.array([0.0, 0.0, 0.3]))
    obs, s2, r, term, trunc, info = step(KEY, s, jnp.int32(action), p)
    np.testing.assert_allclose(s2.pose, integrate_pose(s.pose, 0.05, w, 0.05), atol=1e-6)
    np.testing.assert_allclose(obs[2:4], [0.05, w], atol=1e-6)
    d = float(jnp.linalg.norm(s2.targets[0] - s2.pose[:2]))
    assert float(r) == pytest.approx(-(d**2), rel=1e-5)
    assert float(info["distance"]) == pytest.approx(d, rel=1e-6)
    assert not bool(term) and not bool(trunc)


@pytest.mark.parametrize(
    "action, v, w",
    [
        ([np.nan, 5.0], 0.0, math.pi / 4),
        ([-1.0, np.nan], 0.0, 0.0),
        ([np.inf, -np.inf], 0.05, -math.pi / 4),
        ([0.02, -0.1], 0.02, -0.1),
        ([1.0, -3.0], 0.05, -math.pi / 4),
    ],
)
def test_bad_continuous_actions_are_sanitised(cont, step, action, v, w):
    p = cont.default_params
    _, s = cont.init_state(p, jnp.array([[0.8, 0.0]]), jnp.zeros(3))
    obs, s2, r, *_ = step(KEY, s, jnp.asarray(action, jnp.float32), p)
    np.testing.assert_allclose([s2.prev_v, s2.prev_w], [v, w], atol=1e-6)
    for leaf in jax.tree.leaves(s2) + [obs, r]:
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_reaching_the_target(cont, step):
    p = cont.default_params
    # 0.052 m from the target, facing it: one 2.5 mm step at v_max ends inside 0.05 m.
    _, s = cont.init_state(p, jnp.array([[0.5, 0.0]]), jnp.array([0.448, 0.0, 0.0]))
    obs, s2, r, term, trunc, info = step(KEY, s, jnp.array([0.05, 0.0]), p)
    assert float(info["distance"]) == pytest.approx(0.0495, abs=1e-5)
    assert bool(term) and not bool(trunc) and bool(info["is_success"])
    assert float(r) == 100.0 and not bool(info["is_collision"])
    assert float(sum(info["reward_terms"].values())) == float(r)


def test_failures_ir_disc_and_square(cont, step):
    # The obstacles live in params (same padded shape as the obstacle-free scene: four
    # walls, one circle slot), so one compiled step serves every layout here.
    post = lambda r: cont.make_params(scene=layout_scene(Layout(circles=((0.3, 0.0, r),)), 1.2))
    act = jnp.array([0.05, 0.0])
    p = post(0.05)
    # Front sensor 2.5 mm + 5 mm from the circle: after the step its reading is > 0.97.
    x = 0.3 - 0.05 - 0.0704 - 0.0075
    _, s = cont.init_state(p, jnp.array([[0.8, 0.0]]), jnp.array([x, 0.0, 0.0]))
    _, _, r, term, trunc, info = step(KEY, s, act, p)
    assert bool(term) and bool(info["is_collision"]) and float(r) == -100.0
    assert not bool(info["is_success"]) and not bool(trunc)
    # A disc that overlaps a thin post between two IR rays fails though no ray sees it:
    # the post (r 0.01) at 22.5 deg, 0.074 m from the centre, is 0.029 m off both rays.
    p = post(0.01)
    a = math.radians(22.5)
    pose = jnp.array([0.3 - 0.074 * math.cos(a), -0.074 * math.sin(a), 0.0])
    _, s = cont.init_state(p, jnp.array([[0.8, 0.0]]), pose)
    assert float(s.ir.max()) == 0.0
    _, _, r, term, _, info = step(KEY, s, jnp.zeros(2), p)
    assert bool(term) and bool(info["is_collision"]) and float(r) == -100.0
    # Leaving the +-1.1 m square, before the wall at 1.2 m is touched or IR-critical.
    p = cont.default_params
    _, s = cont.init_state(p, jnp.array([[0.8, 0.0]]), jnp.array([1.099, 0.0, 0.0]))
    _, s2, r, term, _, info = step(KEY, s, act, p)
    assert bool(term) and bool(info["is_collision"]) and float(r) == -100.0
    assert float(s2.ir.max()) < 0.97


def test_time_limit_is_truncation(cont, step):
    p = cont.make_params(max_steps=3)
    _, s = cont.init_state(p, jnp.array([[0.8, 0.0]]), jnp.array([0.0, 0.0, math.pi]))
    for k in range(3):
        _, s, r, term, trunc, info = step(KEY, s, jnp.array([0.0, 0.0]), p)
        assert not bool(term) and bool(trunc) == (k == 2)
    assert bool(info["is_timeout"]) and float(r) == -100.0
    assert float(info["reward_terms"]["timeout"]) == -100.0
    assert float(info["reward_terms"]["distance"]) == 0.0
    # The Markov variant: no penalty at the limit.
    p0 = p.replace(reward_timeout=0.0)
    _, s = cont.init_state(p0, jnp.array([[0.8, 0.0]]), jnp.zeros(3))
    for _ in range(3):
        _, s, r, *_ = step(KEY, s, jnp.array([0.0, 0.0]), p0)
    assert float(r) == 0.0


def test_three_targets_in_order(three):
    env, reset, step = three
    p = env.test_params()
    _, s = reset(KEY, p)
    b = np.deg2rad(SEQUENCE_BEARINGS_DEG)
    np.testing.assert_allclose(s.targets, 0.95 * np.stack([np.cos(b), np.sin(b)], -1), atol=1e-6)
    # Just short of TP1, facing it: reaching it pays +100 and moves on to TP2.
    tp1 = np.asarray(s.targets[0])
    pose = jnp.array([tp1[0] + 0.052, tp1[1], math.pi])
    _, s = env.init_state(p, s.targets, pose)
    obs, s2, r, term, _, info = step(KEY, s, jnp.array([0.05, 0.0]), p)
    assert float(r) == 100.0 and not bool(term) and not bool(info["is_success"])
    assert bool(info["target_reached"]) and int(info["target_index"]) == 0
    assert int(s2.target_index) == 1
    to_tp2 = float(jnp.linalg.norm(s2.targets[1] - s2.pose[:2]))
    assert float(obs[0]) == pytest.approx(to_tp2, rel=1e-6)
    # The last one ends the episode.
    tp3 = np.asarray(s.targets[2])
    s3 = s2.replace(target_index=jnp.int32(2), pose=jnp.array([tp3[0] - 0.052, tp3[1], 0.0]))
    _, _, r, term, _, info = step(KEY, s3, jnp.array([0.05, 0.0]), p)
    assert float(r) == 100.0 and bool(term) and bool(info["is_success"])


def test_obstacle_layouts_that_overlap_are_refused():
    with pytest.raises(LayoutError, match="overlaps the start"):
        PositionEnv(obstacles=Layout(circles=((0.05, 0.0, 0.1),)))
    with pytest.raises(LayoutError, match=r"box 0 .* overlaps the training circle"):
        PositionEnv(obstacles=Layout(boxes=((0.75, -0.05, 0.85, 0.05),)))
    with pytest.raises(LayoutError, match="overlaps test target 1"):
        tp2 = 0.95 * np.array([math.cos(math.radians(135)), math.sin(math.radians(135))])
        PositionEnv(obstacles=Layout(circles=((tp2[0], tp2[1], 0.03),)))
    # A ring of boxes around the start leaves every point clear but cuts them all off.
    ring = ((-0.5, -0.5, 0.5, -0.45), (-0.5, 0.45, 0.5, 0.5))
    ring += ((-0.5, -0.5, -0.45, 0.5), (0.45, -0.5, 0.5, 0.5))
    with pytest.raises(LayoutError, match="cut off"):
        PositionEnv(obstacles=Layout(boxes=ring))
    # Walls at +-1.0 m would overlap a robot on a test target 0.95 m out.
    with pytest.raises(LayoutError, match=r"wall 3 .* overlaps test target 0 at bearing 178"):
        PositionEnv(wall_half=1.0)
    # Params that move a target onto an obstacle are refused too.
    env = PositionEnv(obstacles=True)
    with pytest.raises(LayoutError, match="training circle"):
        env.make_params(train_radius=0.45)
    assert issubclass(LayoutError, ValueError)


def test_ir_beam_setting_reaches_the_observation():
    # Beside a box of the default layout (the seat of a dithering DDPG seed): one ray per
    # sensor by default, 20-degree beams with ir_half_angle=20; the step's observation
    # carries the readings of the beam it was asked for, and a beam, whose rays include
    # the axis, never reads less than the axis alone.
    env = PositionEnv(continuous=True, obstacles=True)
    key = jax.random.PRNGKey(0)
    seen = {}
    for half in (0.0, 20.0):
        params = env.make_params(ir_half_angle=half)
        _, state = env.reset(key, params)
        state = state.replace(pose=jnp.array([-0.107, 0.230, -2.6], jnp.float32))
        obs, after, *_ = env.step(key, state, jnp.zeros(2, jnp.float32), params)
        want = ir_readings(params.scene, after.pose, 0.2, params.body_radius, half)
        np.testing.assert_allclose(np.asarray(obs[4:]), np.asarray(want), atol=1e-6)
        seen[half] = np.asarray(obs[4:])
    assert np.all(seen[20.0] >= seen[0.0]) and seen[20.0].max() > seen[0.0].max() + 0.05


@pytest.mark.parametrize("near", [False, True])
def test_reset_reads_the_ir_ring_at_the_start(near):
    # reset skips the IR cast when nothing lies within body radius + IR range (0.2704 m)
    # of the start; its readings must be what the cast gives at the start pose either way.
    # With a 3 cm circle 0.2 m ahead of the start (0.17 m clear, inside that reach) the
    # cast runs, and some headings do see it: a sensor facing it reads
    # (0.2 - (0.17 - 0.0704)) / 0.2 = 0.502 at most.
    layout = Layout(circles=((0.2, 0.0, 0.03),)) if near else None
    env = PositionEnv(obstacles=layout or False)
    params = env.make_params(ir_half_angle=20.0)
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    want = jax.vmap(lambda p: ir_readings(params.scene, p, 0.2, params.body_radius, 20.0))(
        state.pose
    )
    np.testing.assert_allclose(np.asarray(obs[:, 4:]), np.asarray(want), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(obs[:, 4:]), np.asarray(state.ir))
    top = float(np.asarray(want).max())
    if near:
        assert 0.3 < top <= (0.2 - (0.17 - 0.0704)) / 0.2 + 1e-5
    else:
        assert top == 0.0


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"colour": 1}, "unknown env parameter 'colour'"),
        ({"v_max": "fast"}, "cannot use 'fast' as float"),
        ({"max_steps": 1.5}, "as int"),
        ({"test": "maybe"}, "as bool"),
        ({"test_target": 8}, "test_target"),
        ({"ir_fail": 0.0}, "ir_fail"),
        ({"ir_half_angle": -5.0}, "ir_half_angle must be in"),
        ({"ir_half_angle": 90.0}, "ir_half_angle must be in"),
        ({"dt": -0.05}, "dt must be"),
    ],
)
def test_bad_params_are_refused(overrides, match):
    with pytest.raises(PositionConfigError, match=match):
        PositionEnv().make_params(**overrides)
    with pytest.raises(PositionConfigError, match="n_targets"):
        PositionEnv(n_targets=2)


def test_reset_and_step_compile_once(three):
    env, reset, step = three
    p = env.default_params
    _, s = reset(KEY, p)
    # New runtime values (test mode, speeds, rewards, limits, obstacle positions) must not
    # recompile; ``three`` refuses a second trace.
    moved = p.scene.replace(circles=p.scene.circles.at[:, 1].add(0.01))
    pt = env.test_params(v_max=0.08, reward_goal=10.0, scene=moved)
    _, s = reset(jax.random.PRNGKey(1), pt)
    for k in range(3):
        _, s, *_ = step(KEY, s, jnp.array([0.05, 0.1 * k]), p.replace(max_steps=5 + k))
    step(KEY, s, jnp.array([0.05, 0.0]), pt)


@pytest.mark.parametrize("env_id", POSITION_IDS)
def test_check_env_passes(env_id):
    e = gym.make(env_id, render_mode="rgb_array")
    check_env(e.unwrapped, skip_render_check=False)


def test_three_targets_through_the_id_kwarg():
    # gym.make(id, n_targets=3) passes the kwarg to this same factory.
    env = make_env("rovernav/KheperaPositionContinuous-Obstacles-v0", n_targets=3)
    assert env.n_targets == 3 and env.continuous and env.layout is not None
    assert set(POSITION_IDS) <= set(ENV_SPECS)


def test_viewer_pictures(three, tmp_path):
    env, reset, _ = three
    p = env.test_params()
    _, s0 = reset(KEY, p)
    img = env.render(s0, p)
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    states = jax.tree.map(lambda x: jnp.stack([x, x]), s0)
    frames = episode_frames(env, p, s0, states, every=1, size=120)
    assert len(frames) == 3
    gif = write_gif(frames, tmp_path / "ep.gif")
    assert gif.stat().st_size > 0
    paths = [np.array([[0, 0], [-0.5, 0.1]]), np.array([[0, 0], [0.3, 0.6]])]
    out = tmp_path / "paths.png"
    img = plot_paths(env, p, paths, ["a", "b"], targets=s0.targets, title="t", file=out)
    assert out.exists() and img.shape == (600, 600, 3)
