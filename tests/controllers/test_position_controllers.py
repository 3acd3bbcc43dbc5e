"""Villela, IPC and their Braitenberg compositions: laws by hand, then whole test runs."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.controllers import (
    CONTROLLERS,
    BraitenbergConfig,
    IPCConfig,
    VillelaConfig,
    braitenberg_twist,
    ipc_twist,
    make_controller,
    villela_twist,
)
from rovernav.envs.mars import MarsEnv
from rovernav.envs.position import SEQUENCE_BEARINGS_DEG, TEST_BEARINGS_DEG, PositionEnv
from rovernav.evaluation.indices import episode_indices
from rovernav.evaluation.rollout import rollout, summarize

W = math.pi / 4


def test_villela_law_by_hand():
    c = VillelaConfig()
    v, w = villela_twist(1.0, math.pi / 2, c)
    assert float(v) == pytest.approx(0.05) and float(w) == pytest.approx(W)
    v, w = villela_twist(0.03, -math.pi / 6, c)  # inside k_r = 0.05: v = 0.03 * 0.05 / 0.05
    assert float(v) == pytest.approx(0.03) and float(w) == pytest.approx(-W / 2)
    v, w = villela_twist(0.01, 1.0, c)  # inside the stop distance
    assert float(v) == 0.0 and float(w) == 0.0


def test_ipc_law_by_hand():
    c = IPCConfig()
    v, w, acc = ipc_twist(1.0, 0.0, jnp.float32(0.0), c)
    assert float(v) == pytest.approx(0.05) and float(w) == 0.0 and float(acc) == 0.0
    # |e| = pi/2: p = 0.5, v = min(0.1 * 0.3 * 0.5, 0.05) = 0.015.
    v, w, acc = ipc_twist(0.3, math.pi / 2, jnp.float32(0.0), c)
    assert float(v) == pytest.approx(0.015)
    assert float(w) == pytest.approx(0.75 + 0.00007 * math.pi / 2, rel=1e-6)
    # The integral sums the error over steps.
    acc = jnp.float32(0.0)
    for _ in range(3):
        _, w, acc = ipc_twist(1.0, 0.1, acc, c)
    assert float(acc) == pytest.approx(0.3, rel=1e-6)
    assert float(w) == pytest.approx(0.75 * math.sin(0.1) + 0.00007 * 0.3, rel=1e-6)
    v, w, _ = ipc_twist(0.02, 0.5, acc, c)  # inside k_r = 0.025
    assert float(v) == 0.0 and float(w) == 0.0


def test_braitenberg_terms_by_hand():
    c = BraitenbergConfig()
    ir = jnp.zeros(8)
    # Left sensor at 0.1, front clear: side rule, left wheel +0.05 * 6 * 0.1 = 0.03 m/s,
    # right wheel -0.03 m/s -> w changes by -0.06 / 0.1 = -0.6 rad/s (turn right), v kept.
    v, w = braitenberg_twist(0.05, 0.0, ir.at[1].set(0.1), c)
    assert float(v) == 0.05 and float(w) == pytest.approx(-0.6, rel=1e-5)
    v, w = braitenberg_twist(0.05, 0.0, ir.at[5].set(0.1), c)
    assert float(w) == pytest.approx(0.6, rel=1e-5)
    v, w = braitenberg_twist(0.05, 0.3, ir.at[2].set(0.05), c)  # front-left, weight 4
    assert float(w) == pytest.approx(0.3 - 2 * 0.05 * 4 * 0.05 / 0.1, rel=1e-5)
    # Front sensor sees something: front rule (5, 3, 2) turns right, then the clip.
    v, w = braitenberg_twist(0.05, 0.0, ir.at[3].set(0.02), c)
    assert float(w) == pytest.approx(-2 * 0.05 * 3 * 0.02 / 0.1, rel=1e-5)
    v, w = braitenberg_twist(0.05, 0.0, ir.at[3].set(0.5).at[4].set(0.5), c)
    assert float(w) == pytest.approx(-W)
    # Back sensors carry no weight.
    v, w = braitenberg_twist(0.05, 0.1, ir.at[0].set(1.0).at[7].set(1.0), c)
    assert float(w) == pytest.approx(0.1)


def test_braitenberg_authors_close_range_gate():
    # side_min_range=0.05 (the authors' rule): a side-rule sensor adds nothing once its
    # obstacle is nearer than 0.05 m, i.e. a reading of 0.75 or more; farther ones count.
    c = BraitenbergConfig(side_min_range=0.05)
    ir = jnp.zeros(8)
    v, w = braitenberg_twist(0.05, 0.2, ir.at[1].set(0.8), c)  # 0.04 m: gated
    assert float(w) == pytest.approx(0.2)
    v, w = braitenberg_twist(0.05, 0.2, ir.at[1].set(0.8), BraitenbergConfig())  # ungated
    assert float(w) == pytest.approx(-W)
    v, w = braitenberg_twist(0.05, 0.0, ir.at[1].set(0.1), c)  # 0.18 m: as without the gate
    assert float(w) == pytest.approx(-0.6, rel=1e-5)
    # Front-left (+4) at 0.74 and front-right (-4) at 0.75 nearly cancel without the gate;
    # with it only the 0.74 pushes (and w is clipped).
    both = ir.at[2].set(0.74).at[4].set(0.75)
    v, w = braitenberg_twist(0.05, 0.0, both, BraitenbergConfig())
    assert float(w) == pytest.approx(-2 * 0.05 * 4 * (0.74 - 0.75) / 0.1, rel=1e-4)
    v, w = braitenberg_twist(0.05, 0.0, both, c)
    assert float(w) == pytest.approx(-W)
    # The front rule has no gate.
    v, w = braitenberg_twist(0.05, 0.0, ir.at[3].set(0.9), c)
    assert float(w) == pytest.approx(-W)


# -- whole runs -----------------------------------------------------------------------------
# Every run uses the obstacle env; its obstacle-free twin is the same scene with the obstacle
# rows masked out (same padded shape), so one compiled run per controller covers both arenas
# (vmapped over scenes and targets).

ENV = PositionEnv(continuous=True, obstacles=True)
# 60 s limit: the slowest run needs 46 s, and the scan runs every step of the limit.
OBSTACLES = ENV.test_params(max_steps=1200)
FREE = ENV.test_params(
    max_steps=1200,
    scene=OBSTACLES.scene.replace(
        circle_mask=OBSTACLES.scene.circle_mask & False,
        box_mask=OBSTACLES.scene.box_mask & False,
    ),
)


def _points(bearings_deg, radius=0.95):
    b = np.deg2rad(np.asarray(bearings_deg, np.float64))
    return radius * np.stack([np.cos(b), np.sin(b)], -1)


def _run(env, params, policies, targets):
    """Episodes from the centre, heading 0: every policy in ``policies`` with every params
    in ``params`` against every row of ``targets`` ``(B, n, 2)``, in one compiled program.

    All policies act on every step and the row's own one is applied: four controllers
    cost one compile instead of four (their own arithmetic is negligible beside the env's).
    Returns arrays of shape (policies, params, B): success and collision; per step
    (policies, params, B, T) the info distance and target index, the observed distance
    and the alive flag (for the indices); and the distance at reset.
    """
    steps = env.max_episode_steps(params[0])
    stacked = jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)

    def episode(which, p, tg):
        obs, s = env.init_state(p, tg, jnp.zeros(3))
        carry = tuple(pol.init(jax.random.PRNGKey(0), None) for pol in policies)

        def act(carry, obs, s):
            outs = [pol.act(c, obs, s, None) for pol, c in zip(policies, carry, strict=True)]
            return jnp.stack([a for a, _ in outs])[which], tuple(c for _, c in outs)

        def body(c, _):
            obs, s, carry, alive, succ, coll = c
            action, carry2 = act(carry, obs, s)
            obs2, s2, _, term, trunc, info = env.step(None, s, action, p)
            keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, old)
            rec = (info["distance"], info["target_index"], obs2[0], alive)
            succ = succ | (alive & info["is_success"])
            coll = coll | (alive & info["is_collision"])
            obs, s, carry = keep(obs2, obs), keep(s2, s), keep(carry2, carry)
            return (obs, s, carry, alive & ~(term | trunc), succ, coll), rec

        no = jnp.bool_(False)
        c, rec = jax.lax.scan(body, (obs, s, carry, jnp.bool_(True), no, no), None, steps)
        return c[4], c[5], rec, obs[0]

    run = jax.vmap(episode, in_axes=(None, None, 0))  # targets
    run = jax.vmap(run, in_axes=(None, 0, None))  # params
    run = jax.jit(jax.vmap(run, in_axes=(0, None, None)))  # policies
    which = jnp.arange(len(policies))
    succ, coll, rec, d0 = run(which, stacked, jnp.asarray(targets, jnp.float32))
    return np.asarray(succ), np.asarray(coll), [np.asarray(x) for x in rec], np.asarray(d0)


SINGLE = _points(TEST_BEARINGS_DEG)[:, None, :]
BEARINGS = np.array(TEST_BEARINGS_DEG)
NAMES = ["villela", "ipc", "villela-braitenberg", "ipc-braitenberg"]


@pytest.fixture(scope="module")
def grid():
    """Every controller, both arenas (0 free, 1 obstacles), every single test target."""
    policies = [make_controller(name, ENV, OBSTACLES) for name in NAMES]
    succ, coll, rec, _ = _run(ENV, [FREE, OBSTACLES], policies, SINGLE)
    return succ, coll, rec[3].sum(axis=-1)


@pytest.mark.parametrize("name", ["villela", "ipc"])
def test_base_controller_reaches_every_test_target_without_obstacles(grid, name):
    i = NAMES.index(name)
    succ, coll, steps = (x[i] for x in grid)
    assert not coll[0].any(), f"{name} collided on bearings {BEARINGS[coll[0]]}"
    assert succ[0].all(), f"{name} missed bearings {BEARINGS[~succ[0]]}"
    # A 0.95 m trip at 0.05 m/s takes at least 18 s; nobody needs the 60 s limit.
    assert np.all(steps[0] * 0.05 > 0.9 / 0.05) and np.all(steps[0] < FREE.max_steps)
    # From the centre at heading 0 the times to TP1-TP3 (rows 0-2) reproduce the paper's
    # multiple-target table (no obstacles) to within 1.5 s: Villela 30.45, 20.80, 18.25 s;
    # IPC 25.85, 20.70, 18.25 s. A check of the kinematics, the control period and the
    # controllers' constants together.
    paper = {"villela": [30.45, 20.80, 18.25], "ipc": [25.85, 20.70, 18.25]}[name]
    np.testing.assert_allclose(steps[0, :3] * 0.05, paper, atol=1.5)
    # The layout matters: without avoidance the way to TP1-TP3 (rows 0-2) hits something.
    assert coll[1, :3].all()


@pytest.mark.parametrize("name", ["villela-braitenberg", "ipc-braitenberg"])
def test_braitenberg_reaches_every_test_target_among_obstacles(grid, name):
    i = NAMES.index(name)
    succ, coll, _ = (x[i] for x in grid)
    # Both arenas: the obstacle one, and the free one (avoidance must not hurt there).
    assert not coll.any(), f"{name} collided on bearings {BEARINGS[coll.any(0)]}"
    assert succ.all(), f"{name} missed bearings {BEARINGS[~succ.all(0)]}"


def test_three_targets_and_their_indices():
    env = PositionEnv(continuous=True, obstacles=True, n_targets=3)
    p = env.test_params(max_steps=1800)
    tps = _points(SEQUENCE_BEARINGS_DEG)[None]
    policy = make_controller("ipc-braitenberg", env, p)
    succ, coll, rec, d0 = _run(env, [p], [policy], tps)
    assert bool(succ[0, 0, 0]) and not bool(coll[0, 0, 0])
    dist, idx, nxt, alive = (x[0, 0, 0] for x in rec)
    ind = episode_indices(float(d0[0, 0, 0]), dist, idx, nxt, alive)
    per = ind["per_target"]
    assert len(per) == 3
    assert sum(t["time"] for t in per) == pytest.approx(alive.sum() * 0.05)
    assert ind["total"]["iae"] == pytest.approx(sum(t["iae"] for t in per), rel=1e-9)
    # TP1 starts 0.95 m away, TP2 and TP3 one chord of the circle from the last target.
    chord = lambda deg: 2 * 0.95 * math.sin(math.radians(deg / 2))
    for t, dist0 in zip(per, [0.95, chord(43), chord(90)], strict=True):
        assert t["time"] > (dist0 - 0.05) / 0.05 and t["ise"] > 0 and t["itse"] > t["ise"]


def test_controllers_run_through_the_common_rollout():
    env = PositionEnv(continuous=True)
    p = env.test_params(max_steps=800)
    policy = make_controller("ipc", env, p)
    res = rollout(env, p, policy, None, jax.random.PRNGKey(1), 8)
    stats = summarize(res)
    assert stats["success_rate"] == 1.0 and stats["collision_rate"] == 0.0


def test_make_controller_knows_the_names_and_refuses_other_envs():
    for name in ("villela", "ipc", "villela-braitenberg", "ipc-braitenberg"):
        assert name in CONTROLLERS
    p = PositionEnv(continuous=True).default_params
    with pytest.raises(ValueError, match="Khepera position envs"):
        make_controller("villela", MarsEnv(5, 5), MarsEnv(5, 5).default_params)
    with pytest.raises(ValueError, match="continuous"):
        make_controller("ipc-braitenberg", PositionEnv(continuous=False), p)
    with pytest.raises(KeyError, match="unknown controller"):
        make_controller("pid", PositionEnv(continuous=True), p)
