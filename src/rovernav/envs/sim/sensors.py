"""Range sensors on a disc robot: the Khepera IV infrared ring and a general LiDAR.

Sensor rays start on the robot's rim (the sensors sit on the body's edge), point outwards
along their mounting angle, and return the exact distance to the first obstacle
(``geometry.fan_cast``; each sensor's rays are one fan from its rim point). Angles are
radians relative to the heading, counter-clockwise positive (left of the robot is +90
degrees).

Khepera IV infrared ring
    Eight sensors 45 degrees apart, in the order K-Team's library reports them and the
    paper's authors index them: back-left, left, front-left, front, front-right, right,
    back-right, back, i.e. at ``135, 90, 45, 0, -45, -90, -135, 180`` degrees. (The
    authors' Braitenberg code reads index 3 as the front sensor and 1 / 5 as the sides,
    which this order matches.) Range 0.2 m; a reading is ``(0.2 - r) / 0.2`` when an
    obstacle is at ``r < 0.2`` m from the sensor, else 0, so 1 means contact
    (REFERENCE.md section 3). Body radius 0.0704 m (140.8 mm diameter).

    A sensor reads one ray along its mounting angle by default (as Webots' and ARGoS'
    Khepera IV models do), or a beam: a cone of half-angle ``half_angle_deg`` about that
    angle, sampled by ``IR_BEAM_RAYS`` = 5 rays from the sensor's rim point spread evenly
    across it, ``r`` the nearest of their hits. A real reflective IR sensor has an emission
    and reception cone; a single ray reads nothing of a box whose edge lies a millimetre
    beside it and then the whole box, a jump in the reading as the robot turns by a
    fraction of a degree. The position-control study uses 20-degree beams
    (``KHEPERA_IV_IR_HALF_ANGLE_DEG``; ``docs/design-notes.md``, "IR beams").
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from rovernav.envs.sim.geometry import Scene, fan_cast

#: Mounting angles of the eight Khepera IV IR sensors (degrees from the heading, CCW).
KHEPERA_IV_IR_ANGLES_DEG = (135.0, 90.0, 45.0, 0.0, -45.0, -90.0, -135.0, 180.0)
#: Khepera IV body radius (m): the IR rays start here.
KHEPERA_IV_BODY_RADIUS = 0.0704
#: Khepera IV IR range (m) as modelled by the paper's environment.
KHEPERA_IV_IR_RANGE = 0.2
#: Half-angle (degrees) of the IR beams the position-control study uses (0 = one ray).
KHEPERA_IV_IR_HALF_ANGLE_DEG = 20.0
#: Rays that sample each IR beam, spread evenly from -half-angle to +half-angle.
IR_BEAM_RAYS = 5


def _rim_points(pose: jax.Array, angles: jax.Array, body_radius: float):
    """World directions ``(S,)`` of sensors mounted at ``angles`` on a disc robot at
    ``pose``, their unit axes ``(S, 2)`` and their points ``(S, 2)`` on its rim, where
    their rays start."""
    world = pose[2] + jnp.asarray(angles, jnp.float32)
    axes = jnp.stack([jnp.cos(world), jnp.sin(world)], axis=-1)
    return world, axes, pose[:2] + body_radius * axes


@jax.jit
def ring_ranges(
    scene: Scene,
    pose: jax.Array,
    angles: jax.Array,
    body_radius: float,
    max_range: float,
) -> jax.Array:
    """Distances (m) seen by sensors on the rim of a disc robot at ``pose`` (x, y, theta).

    ``angles``: ``(S,)`` mounting angles (rad, relative to the heading). Each ray starts
    ``body_radius`` from the centre along its angle. Returns float32 ``(S,)`` in
    ``[0, max_range]``.
    """
    _, axes, rim = _rim_points(pose, angles, body_radius)
    return fan_cast(scene, rim, axes[:, :1], axes[:, 1:], max_range)[:, 0]


@partial(jax.jit, static_argnames=("rays",))
def beam_ranges(
    scene: Scene,
    pose: jax.Array,
    angles: jax.Array,
    body_radius: float,
    max_range: float,
    half_angle_deg: float | jax.Array,
    rays: int = IR_BEAM_RAYS,
) -> jax.Array:
    """Distances (m) seen by beam sensors on the rim of a disc robot at ``pose``.

    Like ``ring_ranges``, but each sensor casts ``rays`` rays (static) from its rim point,
    spread evenly over ``[-half_angle_deg, +half_angle_deg]`` degrees (traced) about its
    mounting angle, and returns the nearest hit: float32 ``(S,)`` in ``[0, max_range]``.
    With ``half_angle_deg = 0`` every ray is the mounting ray (``ring_ranges``' value).
    A sensor's rays are one fan from its rim point (``geometry.fan_cast``), which works
    out the terms that depend on the rim point alone once per sensor instead of once per
    ray.

    Each ray's direction is still one cosine and one sine of its own angle, not the
    sensor's axis rotated by the spread (one cosine and sine of the heading for all 40
    rays: about twice the beam world's throughput): the rotation rounds differently, by
    up to 3.5e-6 m, and that alone moved 12 of the position study's 30 ordering lines
    (``docs/results.md``, session 41), so it would have changed every figure the study
    reports.
    """
    world, _, rim = _rim_points(pose, angles, body_radius)
    half = jnp.asarray(half_angle_deg, jnp.float32)
    spread = jnp.deg2rad(jnp.linspace(-half, half, rays, dtype=jnp.float32))
    directions = world[:, None] + spread[None, :]
    dx, dy = jnp.cos(directions), jnp.sin(directions)
    return fan_cast(scene, rim, dx, dy, max_range).min(axis=-1)


def ir_ranges(
    scene: Scene,
    pose: jax.Array,
    ir_range: float = KHEPERA_IV_IR_RANGE,
    body_radius: float = KHEPERA_IV_BODY_RADIUS,
    half_angle_deg: float = 0.0,
) -> jax.Array:
    """float32 ``(8,)``: distance (m) from each Khepera IV IR sensor to the nearest
    obstacle on its ray (``half_angle_deg`` 0) or in its beam (``beam_ranges``), ``ir_range``
    when nothing is in range. ``half_angle_deg`` is a Python float: it picks the program."""
    angles = jnp.deg2rad(jnp.asarray(KHEPERA_IV_IR_ANGLES_DEG, jnp.float32))
    if float(half_angle_deg) == 0.0:
        return ring_ranges(scene, pose, angles, body_radius, ir_range)
    return beam_ranges(scene, pose, angles, body_radius, ir_range, float(half_angle_deg))


def ir_readings(
    scene: Scene,
    pose: jax.Array,
    ir_range: float = KHEPERA_IV_IR_RANGE,
    body_radius: float = KHEPERA_IV_BODY_RADIUS,
    half_angle_deg: float = 0.0,
) -> jax.Array:
    """float32 ``(8,)`` in [0, 1]: ``(ir_range - r) / ir_range`` for an obstacle at
    ``r < ir_range`` m on a sensor's ray or in its beam (``ir_ranges``), 0 when none
    (1 = touching)."""
    r = ir_ranges(scene, pose, ir_range, body_radius, half_angle_deg)
    return jnp.where(r < ir_range, (ir_range - r) / ir_range, 0.0).astype(jnp.float32)


def lidar_angles(fov: float, n_beams: int) -> np.ndarray:
    """float32 ``(n_beams,)`` beam angles (rad, relative to the heading) spread evenly over
    ``fov`` rad centred on the heading (right to left). A full circle (``fov >= 2 pi``)
    leaves out the duplicate end beam."""
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    if n_beams == 1:
        return np.zeros(1, np.float32)
    full = fov >= 2.0 * np.pi - 1e-9
    return np.linspace(-fov / 2, fov / 2, n_beams, endpoint=not full).astype(np.float32)


@partial(jax.jit, static_argnames=("fov", "n_beams"))
def lidar_scan(
    scene: Scene,
    pose: jax.Array,
    fov: float,
    n_beams: int,
    max_range: float,
    body_radius: float = 0.0,
) -> jax.Array:
    """float32 ``(n_beams,)`` ranges (m) of an ``n_beams`` LiDAR over ``fov`` rad.

    ``fov`` and ``n_beams`` are static (they shape the output). ``body_radius`` > 0 puts
    the scanner's rays on the rim of a disc robot instead of its centre.
    """
    angles = jnp.asarray(lidar_angles(fov, n_beams))
    return ring_ranges(scene, pose, angles, body_radius, max_range)
