"""Villela's position controller for a differential-drive robot (REFERENCE.md section 3).

Turn towards the target in proportion to the sine of the bearing error, drive at full
speed until the robot is within ``k_r`` of the target, then slow down linearly, and stop
inside ``stop_distance``:

    w = w_max sin(Oc)
    v = v_max            if d > k_r
        d v_max / k_r    otherwise
    v = w = 0            if d < stop_distance

It reads only the observation (d = obs[0], Oc = obs[1]) and outputs the continuous action
(v m/s, w rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from rovernav.evaluation.policy import Policy


@dataclass(frozen=True)
class VillelaConfig:
    v_max: float = 0.05  # m/s, top linear speed
    w_max: float = math.pi / 4  # rad/s, top angular speed
    k_r: float = 0.05  # m, radius inside which v falls linearly to 0
    stop_distance: float = 0.02  # m, stop inside this distance


def villela_twist(
    d: jax.Array, oc: jax.Array, config: VillelaConfig
) -> tuple[jax.Array, jax.Array]:
    """Twist (v m/s, w rad/s) for distance ``d`` (m) and bearing error ``oc`` (rad)."""
    w = config.w_max * jnp.sin(oc)
    v = jnp.where(d > config.k_r, config.v_max, d * config.v_max / config.k_r)
    stop = d < config.stop_distance
    return jnp.where(stop, 0.0, v), jnp.where(stop, 0.0, w)


def villela_policy(config: VillelaConfig = VillelaConfig()) -> Policy:
    """Villela's controller through the policy contract (stateless: the carry is ``()``)."""

    def init(key, params):
        return ()

    def act(carry, obs, env_state, key):
        v, w = villela_twist(obs[0], obs[1], config)
        return jnp.stack([v, w]).astype(jnp.float32), carry

    return Policy(name="villela", init=init, act=act)
