"""The IPC position controller (REFERENCE.md section 3), a PI heading loop.

With the wrapped heading error ``e = Oc`` and ``p = (pi - |e|) / pi`` (1 facing the
target, 0 facing away):

    v = min(k1 d p, v_max),  v = v_max if p > p_fast and d > k_r
    w = kp sin(Oc) + ki sum(e)
    v = w = 0 if d < k_r

The running sum of ``e`` (one term per 50 ms step, as in the authors' code, so ``ki`` is
per step, not per second) lives in the policy carry and restarts with every episode.
Outputs the continuous action (v m/s, w rad/s), clipped to the action box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from rovernav.evaluation.policy import Policy


@dataclass(frozen=True)
class IPCConfig:
    v_max: float = 0.05  # m/s, top linear speed
    w_max: float = math.pi / 4  # rad/s, top angular speed (output clip)
    k1: float = 0.1  # 1/s, linear-speed gain on d p
    kp: float = 0.75  # rad/s, proportional heading gain (on sin(Oc))
    ki: float = 0.00007  # rad/s per rad per step, integral heading gain
    k_r: float = 0.025  # m, stop radius
    p_fast: float = 0.9  # full speed when p exceeds this (|e| < 18 degrees)


def ipc_twist(
    d: jax.Array, oc: jax.Array, integral: jax.Array, config: IPCConfig
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(v, w, integral')`` for distance ``d`` (m), bearing error ``oc`` (rad) and the sum
    of past errors ``integral`` (rad)."""
    e = jnp.arctan2(jnp.sin(oc), jnp.cos(oc))
    p = (jnp.pi - jnp.abs(e)) / jnp.pi
    v = jnp.minimum(config.k1 * d * p, config.v_max)
    v = jnp.where((p > config.p_fast) & (d > config.k_r), config.v_max, v)
    integral = integral + e
    w = config.kp * jnp.sin(oc) + config.ki * integral
    stop = d < config.k_r
    v = jnp.clip(jnp.where(stop, 0.0, v), 0.0, config.v_max)
    w = jnp.clip(jnp.where(stop, 0.0, w), -config.w_max, config.w_max)
    return v, w, integral


def ipc_policy(config: IPCConfig = IPCConfig()) -> Policy:
    """IPC through the policy contract; the carry is the heading-error sum (float32 ())."""

    def init(key, params):
        return jnp.float32(0.0)

    def act(carry, obs, env_state, key):
        v, w, carry = ipc_twist(obs[0], obs[1], carry, config)
        return jnp.stack([v, w]).astype(jnp.float32), carry.astype(jnp.float32)

    return Policy(name="ipc", init=init, act=act)
