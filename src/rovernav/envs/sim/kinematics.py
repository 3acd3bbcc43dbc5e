"""Differential-drive kinematics with exact integration over one control period.

A pose is float32 ``(3,)``: x (m), y (m), heading theta (rad, wrapped to [-pi, pi)). A twist
is the linear speed v (m/s, along the heading) and the angular speed w (rad/s, counter-
clockwise positive). Wheel speeds are angular (rad/s): ``v_wheel = wheel_radius * omega``.

The defaults are the Khepera IV of the position-control paper's environment (REFERENCE.md
section 3): wheel radius 1/48 m, axle 0.1 m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class DiffDriveParams:
    wheel_radius: float = 1.0 / 48.0  # m
    axle_length: float = 0.1  # m, distance between the two wheels' contact points
    # rad/s, |omega| limit of each wheel. 9.6 rad/s is a 0.2 m/s rim speed, the real
    # Khepera IV's usable top speed; it never binds inside the paper's v_max = 0.05 m/s,
    # w_max = pi/4 rad/s (at most 4.29 rad/s per wheel).
    wheel_speed_max: float = 9.6


def wrap_angle(a: jax.Array) -> jax.Array:
    """Angle(s) wrapped to [-pi, pi) (rad)."""
    return (a + jnp.pi) % (2.0 * jnp.pi) - jnp.pi


def wheels_from_twist(
    v: jax.Array, w: jax.Array, params: DiffDriveParams
) -> tuple[jax.Array, jax.Array]:
    """(left, right) wheel speeds (rad/s) for twist (v m/s, w rad/s), saturated.

    When a wheel would exceed ``wheel_speed_max`` both wheels are scaled by the same factor:
    that keeps the commanded curvature w / v (the path's shape) and only slows down along
    it, where clipping each wheel alone would bend the path.
    """
    half = 0.5 * params.axle_length
    left = (v - w * half) / params.wheel_radius
    right = (v + w * half) / params.wheel_radius
    peak = jnp.maximum(jnp.abs(left), jnp.abs(right))
    scale = jnp.minimum(1.0, params.wheel_speed_max / jnp.maximum(peak, 1e-12))
    return left * scale, right * scale


def twist_from_wheels(
    left: jax.Array, right: jax.Array, params: DiffDriveParams
) -> tuple[jax.Array, jax.Array]:
    """Twist (v m/s, w rad/s) of wheel speeds (rad/s)."""
    v = 0.5 * params.wheel_radius * (left + right)
    w = params.wheel_radius * (right - left) / params.axle_length
    return v, w


def saturate_twist(
    v: jax.Array, w: jax.Array, params: DiffDriveParams
) -> tuple[jax.Array, jax.Array]:
    """The twist the wheels actually deliver for a commanded one (see ``wheels_from_twist``)."""
    return twist_from_wheels(*wheels_from_twist(v, w, params), params)


@jax.jit
def integrate_pose(pose: jax.Array, v: jax.Array, w: jax.Array, dt: float) -> jax.Array:
    """Pose after holding twist (v, w) for ``dt`` seconds, exactly.

    A constant twist drives a circular arc of radius v / w (a straight line when w = 0).
    Its chord has length ``v dt sinc(w dt / 2)`` in direction ``theta + w dt / 2``; written
    with ``sinc`` the same formula is the arc for w != 0 and the straight line for w -> 0,
    with no division by w and no branch.
    """
    x, y, theta = pose[0], pose[1], pose[2]
    half = 0.5 * w * dt
    # jnp.sinc is the normalised sinc, sin(pi x) / (pi x), and is exact (1) at 0.
    chord = v * dt * jnp.sinc(half / jnp.pi)
    mid = theta + half
    return jnp.stack(
        [x + chord * jnp.cos(mid), y + chord * jnp.sin(mid), wrap_angle(theta + w * dt)]
    ).astype(jnp.float32)


@jax.jit
def step_diff_drive(
    pose: jax.Array, v: jax.Array, w: jax.Array, dt: float, params: DiffDriveParams
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One control period: saturate the commanded twist at the wheels, then integrate.

    Returns ``(new_pose, v_applied, w_applied)``: the pose after ``dt`` s and the twist the
    wheels delivered (m/s, rad/s).
    """
    v_a, w_a = saturate_twist(jnp.asarray(v, jnp.float32), jnp.asarray(w, jnp.float32), params)
    return integrate_pose(jnp.asarray(pose, jnp.float32), v_a, w_a, dt), v_a, w_a
