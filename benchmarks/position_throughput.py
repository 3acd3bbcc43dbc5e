"""Khepera IV position-control env throughput: batched JAX against numpy, same dynamics.

rovernav: ``PositionEnv`` (continuous actions) under ``AutoReset``, vmapped over N copies
inside one jitted ``lax.scan``; uniformly random (v, w) actions drawn inside the scan;
finished episodes reset in the same step (target on the 0.8 m circle, random heading).

Peers, written here with the same dynamics: ``NumpyKhepera`` steps N copies with numpy
(exact unicycle arcs over 50 ms with wheel saturation, eight IR rays, or beams of five
rays each, cast in closed form against walls, circles and boxes, the disc collision and bound
checks, reward -d^2 / +100 / -100, auto-reset). Run with N = 1 in a Python loop it is
the authors' style of env (one robot, numpy per step; their own env drives CoppeliaSim
and cannot run here); with N = 4,096 it is a vectorised numpy env, the strongest CPU
peer. Before timing, a lockstep check drives the JAX env and the numpy one with the same
actions from the same state and stops the benchmark if their observations ever differ by
more than 1e-4.

Run: ``.venv/bin/python benchmarks/position_throughput.py`` (``--obstacles`` for the
obstacle arena; ``--ir-half-angle 20`` for the position study's IR beams; ``--json`` for a
machine-readable line).
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from bench_report import report

from rovernav.agents.common.driver import over_seeds
from rovernav.envs.position import PositionEnv
from rovernav.envs.sim.sensors import IR_BEAM_RAYS, KHEPERA_IV_IR_ANGLES_DEG
from rovernav.envs.wrappers import AutoReset, VmapEnv

EPS = 1e-9


# -- the numpy peer ----------------------------------------------------------------------------
class NumpyKhepera:
    """N Khepera IV position-control envs in numpy (float64), auto-reset, one target."""

    def __init__(self, env: PositionEnv, params, n: int, seed: int = 0):
        p = params
        self.n = n
        self.rng = np.random.default_rng(seed)
        self.v_max, self.w_max, self.dt = float(p.v_max), float(p.w_max), float(p.dt)
        self.r = float(p.wheel_radius)
        self.axle = float(p.axle_length)
        self.wheel_max = float(p.wheel_speed_max)
        self.body = float(p.body_radius)
        self.ir_range = float(p.ir_range)
        self.ir_fail = float(p.ir_fail)
        self.bound = float(p.bound)
        self.tol = float(p.goal_tolerance)
        self.max_steps = int(p.max_steps)
        self.train_radius = float(p.train_radius)
        s = jax.device_get(p.scene)
        self.seg = np.asarray(s.segments, np.float64)[np.asarray(s.segment_mask)]
        self.circ = np.asarray(s.circles, np.float64)[np.asarray(s.circle_mask)]
        self.box = np.asarray(s.boxes, np.float64)[np.asarray(s.box_mask)]
        self.ir_angles = np.deg2rad(np.asarray(KHEPERA_IV_IR_ANGLES_DEG, np.float64))
        half = float(p.ir_half_angle)  # 0: one ray per sensor
        self.beam = np.deg2rad(np.linspace(-half, half, IR_BEAM_RAYS if half else 1))
        self.pose = np.zeros((n, 3))
        self.target = np.zeros((n, 2))
        self.t = np.zeros(n, np.int64)
        self.prev = np.zeros((n, 2))
        self.ir = np.zeros((n, 8))
        self.reset_where(np.ones(n, bool))

    # geometry
    def ray_cast(self, ox, oy, dx, dy):
        """Distance along rays (any equal shapes) to the nearest obstacle, capped at range."""
        t = np.full(ox.shape, np.inf)
        if len(self.seg):
            ax, ay = self.seg[:, 0], self.seg[:, 1]
            ex, ey = self.seg[:, 2] - ax, self.seg[:, 3] - ay
            px, py, rx, ry = ox[..., None], oy[..., None], dx[..., None], dy[..., None]
            den = rx * ey - ry * ex
            ok = np.abs(den) > EPS
            safe = np.where(ok, den, 1.0)
            wx, wy = ax - px, ay - py
            tt = (wx * ey - wy * ex) / safe
            u = (wx * ry - wy * rx) / safe
            hit = ok & (tt >= 0) & (u >= 0) & (u <= 1)
            t = np.minimum(t, np.where(hit, tt, np.inf).min(-1))
        if len(self.circ):
            qx = ox[..., None] - self.circ[:, 0]
            qy = oy[..., None] - self.circ[:, 1]
            b = dx[..., None] * qx + dy[..., None] * qy
            cc = qx * qx + qy * qy - self.circ[:, 2] ** 2
            disc = b * b - cc
            near = -b - np.sqrt(np.maximum(disc, 0.0))
            inside = cc <= 0
            hit = inside | ((disc >= 0) & (near >= 0))
            t = np.minimum(t, np.where(hit, np.where(inside, 0.0, near), np.inf).min(-1))
        if len(self.box):
            near_all, far_all = [], []
            for p, d, lo, hi in (
                (ox, dx, self.box[:, 0], self.box[:, 2]),
                (oy, dy, self.box[:, 1], self.box[:, 3]),
            ):
                p, d = p[..., None], d[..., None]
                par = np.abs(d) < EPS
                inv = 1.0 / np.where(par, 1.0, d)
                t0, t1 = (lo - p) * inv, (hi - p) * inv
                inside = (p >= lo) & (p <= hi)
                near_all.append(
                    np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
                )
                far_all.append(np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1)))
            near, far = np.maximum(*near_all), np.minimum(*far_all)
            hit = (near <= far) & (far >= 0)
            t = np.minimum(t, np.where(hit, np.maximum(near, 0.0), np.inf).min(-1))
        return np.minimum(t, self.ir_range)

    def clearance(self, x, y):
        c = np.full(x.shape, np.inf)
        if len(self.seg):
            s = self.seg
            ex, ey = s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]
            ee = ex * ex + ey * ey
            h = np.clip(((x[:, None] - s[:, 0]) * ex + (y[:, None] - s[:, 1]) * ey) / ee, 0, 1)
            c = np.minimum(
                c, np.hypot(x[:, None] - s[:, 0] - h * ex, y[:, None] - s[:, 1] - h * ey).min(-1)
            )
        if len(self.circ):
            k = self.circ
            c = np.minimum(
                c, (np.hypot(x[:, None] - k[:, 0], y[:, None] - k[:, 1]) - k[:, 2]).min(-1)
            )
        if len(self.box):
            b = self.box
            qx = np.abs(x[:, None] - 0.5 * (b[:, 0] + b[:, 2])) - 0.5 * (b[:, 2] - b[:, 0])
            qy = np.abs(y[:, None] - 0.5 * (b[:, 1] + b[:, 3])) - 0.5 * (b[:, 3] - b[:, 1])
            out = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
            c = np.minimum(c, out.min(-1))
        return c

    def readings(self, pose):
        ang = pose[:, 2:3] + self.ir_angles  # (N, 8) mounting directions
        ca, sa = np.cos(ang), np.sin(ang)
        ox, oy = pose[:, 0:1] + self.body * ca, pose[:, 1:2] + self.body * sa
        beam = ang[..., None] + self.beam  # (N, 8, rays): each sensor's beam from its rim point
        ox, oy = (np.broadcast_to(o[..., None], beam.shape) for o in (ox, oy))
        r = self.ray_cast(ox, oy, np.cos(beam), np.sin(beam)).min(-1)
        return np.where(r < self.ir_range, (self.ir_range - r) / self.ir_range, 0.0)

    def obs(self):
        dx, dy = self.target[:, 0] - self.pose[:, 0], self.target[:, 1] - self.pose[:, 1]
        a = np.arctan2(dy, dx) - self.pose[:, 2]
        oc = np.arctan2(np.sin(a), np.cos(a))
        head = np.stack([np.hypot(dx, dy), oc, self.prev[:, 0], self.prev[:, 1]], -1)
        return np.concatenate([head, self.ir], -1)

    def reset_where(self, m):
        k = int(m.sum())
        if k == 0:
            return
        heading = self.rng.uniform(-math.pi, math.pi, k)
        bearing = self.rng.uniform(-math.pi, math.pi, k)
        self.pose[m] = np.stack([np.zeros(k), np.zeros(k), heading], -1)
        self.target[m] = self.train_radius * np.stack([np.cos(bearing), np.sin(bearing)], -1)
        self.t[m] = 0
        self.prev[m] = 0.0
        self.ir[m] = self.readings(self.pose[m])

    def step(self, action):
        """One step of every copy; returns (obs, reward, terminated, truncated)."""
        a = np.nan_to_num(np.asarray(action, np.float64), nan=0.0)
        v = np.clip(a[:, 0], 0.0, self.v_max)
        w = np.clip(a[:, 1], -self.w_max, self.w_max)
        half = 0.5 * self.axle
        left, right = (v - w * half) / self.r, (v + w * half) / self.r
        peak = np.maximum(np.abs(left), np.abs(right))
        scale = np.minimum(1.0, self.wheel_max / np.maximum(peak, 1e-12))
        left, right = left * scale, right * scale
        v = 0.5 * self.r * (left + right)
        w = self.r * (right - left) / self.axle
        hw = 0.5 * w * self.dt
        chord = v * self.dt * np.sinc(hw / math.pi)
        mid = self.pose[:, 2] + hw
        x = self.pose[:, 0] + chord * np.cos(mid)
        y = self.pose[:, 1] + chord * np.sin(mid)
        th = (self.pose[:, 2] + w * self.dt + math.pi) % (2 * math.pi) - math.pi
        self.pose = np.stack([x, y, th], -1)
        self.ir = self.readings(self.pose)
        self.prev = np.stack([v, w], -1)
        d = np.hypot(self.target[:, 0] - x, self.target[:, 1] - y)
        hit = (self.ir.max(-1) > self.ir_fail) | (self.clearance(x, y) < self.body)
        fail = hit | (np.abs(x) > self.bound) | (np.abs(y) > self.bound)
        reached = (d < self.tol) & ~fail
        self.t += 1
        term = fail | reached
        trunc = ~term & (self.t >= self.max_steps)
        reward = np.where(term | trunc, 0.0, -(d**2))
        reward += 100.0 * reached - 100.0 * fail - 100.0 * trunc
        obs = self.obs()
        self.reset_where(term | trunc)
        return obs, reward, term, trunc


def lockstep_check(env: PositionEnv, params, steps: int = 400, n: int = 8) -> float:
    """Largest |obs difference| between the JAX env and ``NumpyKhepera`` over ``steps``
    random steps from the same states (each copy compared until its episode ends)."""
    obs, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(
        jax.random.split(jax.random.PRNGKey(3), n), params
    )
    peer = NumpyKhepera(env, params, n)
    st = jax.device_get(state)
    peer.pose = np.asarray(st.pose, np.float64).copy()
    peer.target = np.asarray(st.targets, np.float64)[:, 0].copy()
    peer.ir = peer.readings(peer.pose)
    step = jax.jit(jax.vmap(env.step, in_axes=(None, 0, 0, None)))
    rng = np.random.default_rng(1)
    live = np.ones(n, bool)
    worst = 0.0
    for _ in range(steps):
        a = rng.uniform([0.0, -params.w_max], [params.v_max, params.w_max], (n, 2))
        obs, state, _, term, trunc, _ = step(None, state, jnp.asarray(a, jnp.float32), params)
        p_obs, _, p_term, p_trunc = peer.step(a)
        done = np.asarray(term | trunc)
        if np.any((done != (p_term | p_trunc)) & live):
            raise SystemExit("lockstep: the numpy peer ends an episode on another step")
        diff = np.abs(np.asarray(obs, np.float64) - p_obs)[live]
        worst = max(worst, float(diff.max(initial=0.0)))
        live &= ~done
        # The peer resets finished copies; keep it on the JAX trajectory for the live ones.
        peer.pose[live] = np.asarray(jax.device_get(state.pose), np.float64)[live]
    return worst


def rovernav_steps_per_s(
    env, params, n_envs: int, steps: int, repeats: int = 3, groups: int = 1
) -> float:
    """``groups`` > 1: the copies in that many groups side by side through the driver's
    ``over_seeds``, one group per device (one device per core, ``rovernav._devices``), as
    ``env_throughput.py``'s ``_split`` rows."""
    per = n_envs // groups
    venv = VmapEnv(AutoReset(env), per)
    scale = jnp.asarray([params.v_max, 2 * params.w_max], jnp.float32)
    shift = jnp.asarray([0.0, params.w_max], jnp.float32)

    def run(key):
        obs, s = venv.reset(key, params)

        def body(c, i):
            s, acc = c
            k = jax.random.fold_in(key, i)
            a = jax.random.uniform(k, (per, 2)) * scale - shift
            obs, s, r, term, trunc, _ = venv.step(k, s, a, params)
            # Consume the outputs so that nothing is optimised away.
            return (s, acc + r.sum() + obs[:, 0].sum() + term.sum()), None

        (s, acc), _ = jax.lax.scan(body, (s, jnp.float32(0)), jnp.arange(steps))
        return acc

    grouped = over_seeds(run, groups)  # vmapped over the groups, split over the devices

    def keys(i):
        return jax.random.split(jax.random.PRNGKey(i), groups)

    jax.block_until_ready(grouped(keys(1)))  # compile
    best = float("inf")
    for r in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(grouped(keys(2 + r)))
        best = min(best, time.perf_counter() - t)
    return per * groups * steps / best


def numpy_steps_per_s(env, params, n_envs: int, steps: int) -> float:
    peer = NumpyKhepera(env, params, n_envs)
    rng = np.random.default_rng(0)
    low, high = [0.0, -params.w_max], [params.v_max, params.w_max]
    acc = 0.0
    t = time.perf_counter()
    for _ in range(steps):
        obs, r, term, _ = peer.step(rng.uniform(low, high, (n_envs, 2)))
        acc += r.sum()
    return n_envs * steps / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--obstacles", action="store_true", help="the obstacle arena")
    ap.add_argument("--steps", type=int, default=200, help="scan length of a batched run")
    ap.add_argument("--envs", type=int, nargs="+", default=[4096, 16384])
    ap.add_argument("--loop-steps", type=int, default=3000, help="steps of the Python loop")
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--ir-half-angle",
        type=float,
        default=0.0,
        help="IR beam half-angle (deg): 0 = one ray per sensor (the default), 20 = the study's",
    )
    a = ap.parse_args()
    env = PositionEnv(continuous=True, obstacles=a.obstacles)
    params = env.make_params(ir_half_angle=a.ir_half_angle)
    worst = lockstep_check(env, params)
    if worst > 1e-4:
        raise SystemExit(f"lockstep: observations differ by {worst:.2e} > 1e-4")
    rows = {
        "numpy_python_loop_1_env": numpy_steps_per_s(env, params, 1, a.loop_steps),
        "numpy_vectorised_4096": numpy_steps_per_s(env, params, 4096, max(5, a.steps // 10)),
    }
    for n in a.envs:
        rows[f"rovernav_jax_{n}"] = rovernav_steps_per_s(env, params, n, a.steps)
    cores = len(jax.devices())
    if cores > 1:
        for n in a.envs:
            rows[f"rovernav_jax_{n}_split"] = rovernav_steps_per_s(
                env, params, n, a.steps, groups=cores
            )
    report(rows, "numpy_python_loop_1_env", "steps/s", a.json, digits=0)
    if not a.json:
        best = max(v for k, v in rows.items() if k.startswith("rovernav"))
        arena = "obstacles" if a.obstacles else "no obstacles"
        arena += f", IR beam +-{a.ir_half_angle:g} deg" if a.ir_half_angle else ", IR rays"
        print(
            f"{arena}; lockstep max |obs diff| {worst:.1e}; best rovernav / vectorised numpy "
            f"{best / rows['numpy_vectorised_4096']:.1f}x; jax {jax.__version__} on "
            f"{jax.devices()[0].platform}; _split: over {cores} devices (one per core)"
        )


if __name__ == "__main__":
    main()
