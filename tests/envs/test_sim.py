"""Shared 2D simulation: kinematics, ray casting, clearance and sensors by hand."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.envs.sim import (
    KHEPERA_IV_BODY_RADIUS,
    DiffDriveParams,
    beam_ranges,
    clearance,
    disc_collides,
    fan_cast,
    integrate_pose,
    ir_ranges,
    ir_readings,
    lidar_angles,
    lidar_scan,
    make_scene,
    pad_scene,
    polygon_segments,
    ray_cast,
    saturate_twist,
    stack_scenes,
    step_diff_drive,
    twist_from_wheels,
    wheels_from_twist,
)

DRIVE = DiffDriveParams()
R = KHEPERA_IV_BODY_RADIUS


# -- kinematics -----------------------------------------------------------------------------


def test_straight_line_matches_closed_form():
    pose = jnp.array([0.1, -0.2, 0.3])
    new = integrate_pose(pose, 0.05, 0.0, 0.05)
    np.testing.assert_allclose(
        new, [0.1 + 0.0025 * math.cos(0.3), -0.2 + 0.0025 * math.sin(0.3), 0.3], atol=1e-7
    )
    # A vanishing w is the straight line, with no NaN from v / w.
    tiny = integrate_pose(pose, 0.05, 1e-12, 0.05)
    assert np.all(np.isfinite(tiny))
    np.testing.assert_allclose(tiny, new, atol=1e-7)


@pytest.mark.parametrize("w", [math.pi / 4, -math.pi / 4])
def test_constant_turn_matches_the_arc(w):
    # 40 steps of 50 ms at w = +-pi/4 turn the robot by +-pi/2 on a circle of radius v / |w|:
    # from the origin facing +x it ends at (R, +-R) facing +-y.
    v, dt = 0.05, 0.05
    radius = v / abs(w)
    pose = jnp.zeros(3)
    for _ in range(40):
        pose, _, _ = step_diff_drive(pose, v, w, dt, DRIVE)
    np.testing.assert_allclose(
        pose, [radius, math.copysign(radius, w), math.copysign(math.pi / 2, w)], atol=2e-5
    )
    # Every intermediate pose lies on that circle (exact integration, no drift).
    centre = np.array([0.0, math.copysign(radius, w)])
    one = integrate_pose(jnp.zeros(3), v, w, 0.7)
    assert np.linalg.norm(np.asarray(one[:2]) - centre) == pytest.approx(radius, abs=1e-6)


def test_turn_in_place_and_heading_wraps():
    pose = jnp.array([0.3, 0.4, 3.0])
    new = integrate_pose(pose, 0.0, 1.0, 0.5)
    np.testing.assert_allclose(new[:2], [0.3, 0.4], atol=1e-7)
    assert float(new[2]) == pytest.approx(3.5 - 2 * math.pi, abs=1e-6)


def test_wheel_speeds_by_hand():
    # v = 0.05 m/s, w = -pi/4 rad/s: the authors' discrete "turn" action, wheels
    # (4.285, 0.515) rad/s with r = 1/48 m and L = 0.1 m.
    left, right = wheels_from_twist(0.05, -math.pi / 4, DRIVE)
    assert float(left) == pytest.approx((0.05 + math.pi / 4 * 0.05) * 48, rel=1e-6)
    assert float(left) == pytest.approx(4.285, abs=1e-3)
    assert float(right) == pytest.approx(0.515, abs=1e-3)
    v, w = twist_from_wheels(left, right, DRIVE)
    assert float(v) == pytest.approx(0.05) and float(w) == pytest.approx(-math.pi / 4)


def test_saturation_scales_both_wheels():
    # 0.5 m/s straight needs 24 rad/s per wheel; the 9.6 rad/s limit gives 0.2 m/s.
    v, w = saturate_twist(0.5, 0.0, DRIVE)
    assert float(v) == pytest.approx(0.2) and float(w) == 0.0
    # A saturated arc keeps its curvature w / v.
    v, w = saturate_twist(0.3, 2.0, DRIVE)
    assert float(v) < 0.3 and float(w / v) == pytest.approx(2.0 / 0.3, rel=1e-5)
    left, right = wheels_from_twist(0.3, 2.0, DRIVE)
    assert max(abs(float(left)), abs(float(right))) == pytest.approx(9.6, rel=1e-6)
    # Below the limit nothing changes.
    v, w = saturate_twist(0.05, math.pi / 4, DRIVE)
    assert float(v) == pytest.approx(0.05) and float(w) == pytest.approx(math.pi / 4)


# -- ray casting ----------------------------------------------------------------------------


def _cast(scene, origin, angle, max_range=5.0):
    return float(ray_cast(scene, jnp.asarray([origin]), jnp.asarray([angle]), max_range)[0])


def test_rays_against_a_box():
    s = make_scene(boxes=[[1.0, -1.0, 2.0, 1.0]])
    assert _cast(s, (0, 0), 0.0) == pytest.approx(1.0)
    assert _cast(s, (0, 0), math.atan2(0.5, 1.0)) == pytest.approx(math.sqrt(1.25), rel=1e-6)
    assert _cast(s, (0, 0), math.pi) == 5.0  # behind: miss
    assert _cast(s, (0, 0), math.pi / 2) == 5.0  # parallel to the face, outside the slab
    assert _cast(s, (0, 1.5), 0.0) == 5.0  # passes above
    assert _cast(s, (1.5, 0), 0.3) == 0.0  # starts inside
    assert _cast(s, (3.0, 0.5), math.pi) == pytest.approx(1.0)  # from the far side


def test_rays_against_a_circle():
    s = make_scene(circles=[[3.0, 0.0, 1.0]])
    assert _cast(s, (0, 0), 0.0) == pytest.approx(2.0)
    assert _cast(s, (0, 0.5), 0.0) == pytest.approx(3.0 - math.sqrt(0.75), rel=1e-6)
    # The ray at 0.5 rad passes 3 sin(0.5) = 1.44 m from the centre: a miss.
    assert _cast(s, (0, 0), 0.5) == 5.0
    assert _cast(s, (5.0, 0), 0.0) == 5.0  # circle behind
    assert _cast(s, (3.2, 0.1), 2.0) == 0.0  # starts inside


def test_rays_against_a_segment():
    s = make_scene(segments=[[1.0, -1.0, 1.0, 1.0]])
    assert _cast(s, (0, 0), 0.0) == pytest.approx(1.0)
    assert _cast(s, (0, 0), math.pi / 4) == pytest.approx(math.sqrt(2.0), rel=1e-6)  # end point
    assert _cast(s, (0, 0), math.pi / 2) == 5.0  # parallel
    assert _cast(s, (0, 2.0), 0.0) == 5.0  # beyond the end
    assert _cast(s, (2.0, 0), 0.0) == 5.0  # behind
    assert _cast(s, (2.0, 0), math.pi) == pytest.approx(1.0)  # from the other side


def test_ray_range_limit_and_nearest_hit():
    s = make_scene(segments=[[0.1, -1, 0.1, 1], [0.3, -1, 0.3, 1]], circles=[[0.5, 0, 0.05]])
    assert _cast(s, (0, 0), 0.0, 0.2) == pytest.approx(0.1)  # inside range: exact
    assert _cast(s, (0.15, 0), 0.0, 0.2) == pytest.approx(0.15)  # the nearer of two
    assert _cast(s, (0.31, 0), 0.0, 0.1) == pytest.approx(0.1)  # circle at 0.14: capped
    assert _cast(s, (0.31, 0), 0.0, 0.2) == pytest.approx(0.14, rel=1e-5)


def test_a_fan_of_rays_from_two_origins_by_hand():
    # Origins (0, 0) and (0, 0.5); each casts three rays, at 0, 45 and -90 degrees, into a
    # wall x = 1 (|y| <= 1), a circle r 0.25 at (0, -1) and a box 0.2 m on a side at
    # (0.4-0.6, 0.4-0.6). From (0, 0): ahead the wall at 1; at 45 deg the box's corner
    # region: the ray y = x enters the box at x = 0.4, 0.4 sqrt 2 = 0.5657 m; down the
    # circle's top at y = -0.75, 0.75 m. From (0, 0.5): ahead the box's left face x = 0.4
    # (y = 0.5 is inside 0.4-0.6), 0.4 m; at 45 deg the line y = x + 0.5 passes above the
    # box (y = 0.9 at x = 0.4) and above the wall's end (y = 1.5 at x = 1): nothing, the
    # range 3; down the circle's top again, 1.25 m.
    scene = make_scene(
        segments=[[1.0, -1.0, 1.0, 1.0]], circles=[[0.0, -1.0, 0.25]], boxes=[[0.4, 0.4, 0.6, 0.6]]
    )
    a = np.deg2rad([0.0, 45.0, -90.0])
    origins = jnp.array([[0.0, 0.0], [0.0, 0.5]])
    dx = jnp.asarray(np.tile(np.cos(a), (2, 1)), jnp.float32)
    dy = jnp.asarray(np.tile(np.sin(a), (2, 1)), jnp.float32)
    got = np.asarray(fan_cast(scene, origins, dx, dy, 3.0))
    want = [[1.0, 0.4 * math.sqrt(2.0), 0.75], [0.4, 3.0, 1.25]]
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # The same rays one at a time through ray_cast.
    each = ray_cast(scene, jnp.repeat(origins, 3, axis=0), jnp.asarray(np.tile(a, 2)), 3.0)
    np.testing.assert_allclose(np.asarray(each).reshape(2, 3), got, rtol=1e-6)


def test_beams_equal_their_rays_cast_one_by_one():
    # beam_ranges casts each sensor's rays as one fan (fan_cast, which shares the terms of
    # the rim point); casting each ray on its own (ray_cast, angles in float64) must agree
    # to float32 rounding, at random poses in a scene of every kind of obstacle.
    scene = make_scene(
        segments=[[-1.2, -1.2, 1.2, -1.2], [1.2, -1.2, 1.2, 1.2]],
        circles=[[0.3, 0.2, 0.08]],
        boxes=[[-0.5, 0.1, -0.3, 0.3]],
    )
    rng = np.random.default_rng(0)
    poses = rng.uniform([-1.1, -1.1, -np.pi], [1.1, 1.1, np.pi], (512, 3)).astype(np.float32)
    angles = np.deg2rad(np.asarray([135.0, 90.0, 45.0, 0.0, -45.0, -90.0, -135.0, 180.0]))
    spread = np.deg2rad(np.linspace(-20.0, 20.0, 5))
    got = jax.vmap(lambda p: beam_ranges(scene, p, angles, R, 0.2, 20.0))(jnp.asarray(poses))
    rel = angles[:, None] + spread[None, :]
    th = poses[:, 2, None, None] + rel[None]  # (P, 8, 5) float64
    rim = poses[:, None, :2] + R * np.stack(
        [np.cos(poses[:, 2, None] + angles), np.sin(poses[:, 2, None] + angles)], -1
    )
    origins = np.broadcast_to(rim[:, :, None, :], th.shape + (2,))
    one_by_one = ray_cast(scene, jnp.asarray(origins), jnp.asarray(th, jnp.float32), 0.2)
    want = np.asarray(one_by_one).min(-1)
    assert (want < 0.2).mean() > 0.05  # the poses do see obstacles
    np.testing.assert_allclose(np.asarray(got), want, atol=2e-6)


def test_polygons_become_segments():
    square = [(1, -1), (2, -1), (2, 1), (1, 1)]
    np.testing.assert_array_equal(polygon_segments(square)[-1], [1, 1, 1, -1])
    s = make_scene(polygons=[square])
    assert _cast(s, (0, 0), 0.0) == pytest.approx(1.0)
    assert float(clearance(s, jnp.array([0.0, 0.0]))) == pytest.approx(1.0)


def test_padding_masks_and_vmap():
    a = make_scene(circles=[[1.0, 0.0, 0.2]])
    b = make_scene(boxes=[[0.5, -0.1, 0.6, 0.1]], segments=[[2, -1, 2, 1]])
    padded = pad_scene(a, 3, 4, 2)
    assert padded.shape == (3, 4, 2)
    assert _cast(padded, (0, 0), 0.0) == pytest.approx(0.8)
    # A masked row is ignored even when it lies on the ray.
    hidden = padded.replace(boxes=padded.boxes.at[1].set(jnp.array([0.1, -1, 0.2, 1])))
    assert _cast(hidden, (0, 0), 0.0) == pytest.approx(0.8)
    both = stack_scenes([a, b])
    assert both.segments.shape == (2, 1, 4) and both.boxes.shape == (2, 1, 4)
    dist = jax.vmap(lambda s: ray_cast(s, jnp.zeros((1, 2)), jnp.zeros(1), 5.0)[0])(both)
    np.testing.assert_allclose(dist, [0.8, 0.5], rtol=1e-6)
    with pytest.raises(ValueError, match="cannot pad"):
        pad_scene(b, 0, 1, 1)


def test_scene_validation():
    with pytest.raises(ValueError, match="radii"):
        make_scene(circles=[[0, 0, -1]])
    with pytest.raises(ValueError, match="xmin < xmax"):
        make_scene(boxes=[[1, 0, 0, 1]])
    with pytest.raises(ValueError, match="finite"):
        make_scene(segments=[[0, 0, np.nan, 1]])
    with pytest.raises(ValueError, match="vertices"):
        polygon_segments([(0, 0), (1, 1)])


# -- clearance ------------------------------------------------------------------------------


def test_clearance_and_disc_collision():
    s = make_scene(
        segments=[[0, 2, 1, 2]], circles=[[-2.0, 0.0, 0.5]], boxes=[[1.0, -0.5, 2.0, 0.5]]
    )
    pts = jnp.array([[0.0, 0.0], [1.5, 0.0], [-2.0, 0.2], [0.5, 2.5], [0.5, 1.9], [2.5, 1.0]])
    np.testing.assert_allclose(
        clearance(s, pts), [1.0, -0.5, -0.3, 0.5, 0.1, math.sqrt(0.5)], atol=1e-6
    )
    assert not bool(disc_collides(s, jnp.array([0.0, 0.0]), 0.99))
    assert bool(disc_collides(s, jnp.array([0.0, 0.0]), 1.01))
    assert float(clearance(make_scene(), jnp.zeros(2))) == np.inf


# -- sensors --------------------------------------------------------------------------------


def test_ir_ring_on_a_hand_placed_wall():
    wall = make_scene(segments=[[0.15, -1.0, 0.15, 1.0]])
    facing = jnp.array([0.0, 0.0, 0.0])
    # One ray per sensor (the default). Front sensor: ray from the rim (0.0704, 0) to
    # x = 0.15 -> 0.0796 m, reading (0.2 - 0.0796) / 0.2 = 0.602. Front-left/right at
    # +-45 deg: from the rim at x = 0.0704 cos 45 = 0.0498, (0.15 - 0.0498) / cos 45 =
    # 0.1417 m -> 0.2915.
    r = np.asarray(ir_ranges(wall, facing))
    np.testing.assert_allclose(r[3], 0.15 - R, atol=1e-6)
    np.testing.assert_allclose(r[[2, 4]], (0.15 - R * math.sqrt(0.5)) / math.sqrt(0.5), atol=1e-6)
    np.testing.assert_allclose(r[[0, 1, 5, 6, 7]], 0.2)
    s = np.asarray(ir_readings(wall, facing))
    np.testing.assert_allclose(s[3], (0.2 - (0.15 - R)) / 0.2, atol=1e-6)
    assert s[3] == pytest.approx(0.602, abs=1e-3) and s[2] == pytest.approx(0.2915, abs=1e-3)
    np.testing.assert_array_equal(s[[0, 1, 5, 6, 7]], 0.0)
    # Beams of +-20 deg (the position study's): the front's nearest ray is still the one
    # along the wall's normal; the front-left/right ones' nearest is 25 deg off the
    # normal, (0.15 - 0.0498) / cos 25 = 0.1106 m -> 0.4471; the sides' nearest ray (70
    # deg off the normal) meets the wall 0.15 / cos 70 = 0.44 m out, beyond the range.
    r = np.asarray(ir_ranges(wall, facing, half_angle_deg=20.0))
    np.testing.assert_allclose(r[3], 0.15 - R, atol=1e-6)
    near = (0.15 - R * math.sqrt(0.5)) / math.cos(math.radians(25.0))
    np.testing.assert_allclose(r[[2, 4]], near, atol=1e-6)
    np.testing.assert_allclose(r[[0, 1, 5, 6, 7]], 0.2)
    assert float(ir_readings(wall, facing, 0.2, R, 20.0)[2]) == pytest.approx(0.4471, abs=1e-3)
    # Facing +y, the wall is on the right: sensor 5 (right) reads what the front did.
    s = np.asarray(ir_readings(wall, jnp.array([0.0, 0.0, math.pi / 2])))
    assert s[5] == pytest.approx(0.602, abs=1e-3) and s[3] == 0.0
    # Out of range: nothing.
    far = make_scene(segments=[[0.3, -1.0, 0.3, 1.0]])
    assert float(ir_readings(far, facing).max()) == 0.0


def test_ir_beam_sees_a_box_beside_the_sensor_axis():
    # A 2 cm box above the front sensor's axis, x 0.14-0.16, y 0.03-0.05: the ray along
    # the axis (y = 0) passes under it; the beam's +20 deg ray from the rim (0.0704, 0)
    # meets its bottom face y = 0.03 at x = 0.0704 + 0.03 / tan 20 = 0.1528 (inside
    # 0.14-0.16), 0.03 / sin 20 = 0.0877 m out -> reading 0.5615. The +10 deg ray passes
    # under it (y = 0.0158 at x = 0.16), the front-left beam (25-65 deg from (0.0498,
    # 0.0498)) over it.
    box = make_scene(boxes=[[0.14, 0.03, 0.16, 0.05]])
    facing = jnp.array([0.0, 0.0, 0.0])
    assert float(ir_readings(box, facing).max()) == 0.0
    r = np.asarray(ir_ranges(box, facing, half_angle_deg=20.0))
    np.testing.assert_allclose(r[3], 0.03 / math.sin(math.radians(20.0)), atol=1e-6)
    np.testing.assert_allclose(np.delete(r, 3), 0.2)
    assert float(ir_readings(box, facing, half_angle_deg=20.0)[3]) == pytest.approx(
        0.5615, abs=1e-3
    )
    # Half-angle 10 deg: the beam's rays at 0, +-5, +-10 deg all pass under it.
    assert float(ir_readings(box, facing, half_angle_deg=10.0).max()) == 0.0


def test_lidar_in_a_square_room():
    room = make_scene(polygons=[[(-1, -1), (1, -1), (1, 1), (-1, 1)]])
    np.testing.assert_allclose(np.rad2deg(lidar_angles(math.pi, 5)), [-90, -45, 0, 45, 90])
    scan = lidar_scan(room, jnp.zeros(3), math.pi, 5, 4.0)
    np.testing.assert_allclose(scan, [1, math.sqrt(2), 1, math.sqrt(2), 1], rtol=1e-6)
    full = lidar_angles(2 * math.pi, 4)
    np.testing.assert_allclose(np.rad2deg(full), [-180, -90, 0, 90])
    scan = lidar_scan(room, jnp.array([0.5, 0.0, 0.0]), 2 * math.pi, 4, 1.0, body_radius=0.1)
    np.testing.assert_allclose(scan, [1.0, 0.9, 0.4, 0.9], rtol=1e-6)
