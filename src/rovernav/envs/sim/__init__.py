"""Shared 2D simulation: scene geometry, robot kinematics and range sensors.

Everything here is a pure JAX function of arrays with static shapes, so worlds built on it
(position control, collision avoidance, racing) jit, vmap and scan without Python loops.
"""

from rovernav.envs.sim.geometry import (
    Scene,
    clearance,
    disc_collides,
    element_clearances,
    fan_cast,
    make_scene,
    pad_scene,
    polygon_segments,
    ray_cast,
    stack_scenes,
)
from rovernav.envs.sim.kinematics import (
    DiffDriveParams,
    integrate_pose,
    saturate_twist,
    step_diff_drive,
    twist_from_wheels,
    wheels_from_twist,
    wrap_angle,
)
from rovernav.envs.sim.sensors import (
    IR_BEAM_RAYS,
    KHEPERA_IV_BODY_RADIUS,
    KHEPERA_IV_IR_ANGLES_DEG,
    KHEPERA_IV_IR_HALF_ANGLE_DEG,
    KHEPERA_IV_IR_RANGE,
    beam_ranges,
    ir_ranges,
    ir_readings,
    lidar_angles,
    lidar_scan,
    ring_ranges,
)

__all__ = [
    "KHEPERA_IV_BODY_RADIUS",
    "KHEPERA_IV_IR_ANGLES_DEG",
    "IR_BEAM_RAYS",
    "KHEPERA_IV_IR_HALF_ANGLE_DEG",
    "KHEPERA_IV_IR_RANGE",
    "DiffDriveParams",
    "Scene",
    "clearance",
    "disc_collides",
    "element_clearances",
    "fan_cast",
    "integrate_pose",
    "ir_ranges",
    "ir_readings",
    "lidar_angles",
    "lidar_scan",
    "make_scene",
    "pad_scene",
    "polygon_segments",
    "ray_cast",
    "beam_ranges",
    "ring_ranges",
    "saturate_twist",
    "stack_scenes",
    "step_diff_drive",
    "twist_from_wheels",
    "wheels_from_twist",
    "wrap_angle",
]
