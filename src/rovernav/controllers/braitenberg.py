"""Braitenberg obstacle avoidance layered on a position controller (REFERENCE.md section 3).

The base controller (Villela or IPC) gives a twist (v, w); its wheel speeds (m/s at the
rim) are ``v -+ w L / 2``. Every IR reading ``r_i`` in [0, 1] then adds ``v_max k_i r_i``
to the left wheel and subtracts it from the right one, and w is clipped to +-w_max:

    w = clip(w_base - 2 v_max sum_i k_i r_i / L, -w_max, w_max),   v = v_base

A positive weight turns the robot clockwise (to its right), so a sensor on the left has a
positive weight and its mirror a negative one. Two weight sets, as in the authors'
controller: while the front sensor (index 3) sees something, the front rule steers right
with weights 5, 3, 2 on front-left, front and front-right (a symmetric rule could stall
head-on); otherwise the side rule pushes away from the nearer side with +-6 on left/right
and +-4 on front-left/front-right. Back sensors carry no weight. The weights are equal and
opposite on the two wheels, so v is the base controller's.

One departure from the authors' controller (their ``Villela-Braitenberg.ipynb``): there a
side-rule sensor adds nothing once its obstacle is nearer than 0.05 m (a reading above
0.75), so the push stops just when the robot is closest. rovernav's default keeps every
reading (``side_min_range = 0``); ``side_min_range = 0.05`` is the authors' rule. Our
obstacle layout (theirs is not public) was drawn with the default; with the authors' rule
Villela-Braitenberg and IPC-Braitenberg both collide on the four test targets with an
obstacle in the way (178, 135, 45 and 270 degrees) and reach the other four in the same
times (`docs/design-notes.md`).

Sensor order (``sim.sensors``): 0 back-left, 1 left, 2 front-left, 3 front, 4 front-right,
5 right, 6 back-right, 7 back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from rovernav.envs.sim.sensors import KHEPERA_IV_IR_RANGE
from rovernav.evaluation.policy import Policy


@dataclass(frozen=True)
class BraitenbergConfig:
    v_max: float = 0.05  # m/s, scale of every sensor term
    w_max: float = math.pi / 4  # rad/s, clip of the final w
    axle_length: float = 0.1  # m, wheel separation L
    #: Left-wheel weight per sensor while the front sensor sees something (right = -).
    front_weights: tuple[float, ...] = (0.0, 0.0, 5.0, 3.0, 2.0, 0.0, 0.0, 0.0)
    #: Left-wheel weight per sensor otherwise (right = -).
    side_weights: tuple[float, ...] = (0.0, 6.0, 4.0, 0.0, -4.0, -6.0, 0.0, 0.0)
    front_sensor: int = 3  # index of the sensor that switches to the front rule
    #: Side-rule sensors whose obstacle is nearer than this (m) add nothing (authors: 0.05).
    side_min_range: float = 0.0
    ir_range: float = KHEPERA_IV_IR_RANGE  # m: reading r = (ir_range - range) / ir_range

    def __post_init__(self):
        for name in ("front_weights", "side_weights"):
            if len(getattr(self, name)) != 8:
                raise ValueError(f"{name} needs 8 weights (one per IR sensor)")


def braitenberg_twist(
    v: jax.Array, w: jax.Array, ir: jax.Array, config: BraitenbergConfig
) -> tuple[jax.Array, jax.Array]:
    """The base twist (v m/s, w rad/s) corrected by IR readings ``ir`` ``(8,)``."""
    front = ir[config.front_sensor] > 0.0
    k = jnp.where(
        front,
        jnp.asarray(config.front_weights, jnp.float32),
        jnp.asarray(config.side_weights, jnp.float32),
    )
    if config.side_min_range > 0:
        # The authors' gate: range > side_min_range, i.e. r < 1 - side_min_range / ir_range.
        near = ir >= 1.0 - config.side_min_range / config.ir_range
        k = jnp.where(~front & near, 0.0, k)
    push = config.v_max * jnp.dot(k, ir)  # m/s added to the left wheel, taken off the right
    w = w - 2.0 * push / config.axle_length
    return v, jnp.clip(w, -config.w_max, config.w_max)


def braitenberg_policy(base: Policy, config: BraitenbergConfig = BraitenbergConfig()) -> Policy:
    """``base`` (a policy whose action is (v, w)) with Braitenberg avoidance on top; reads
    the IR readings obs[4:12]. The carry is the base policy's."""

    def act(carry, obs, env_state, key):
        action, carry = base.act(carry, obs, env_state, key)
        v, w = braitenberg_twist(action[0], action[1], obs[4:12], config)
        return jnp.stack([v, w]).astype(jnp.float32), carry

    return Policy(name=f"{base.name}-braitenberg", init=base.init, act=act, begin=base.begin)
