"""Static-shaped 2D scenes, exact ray casting and clearance queries.

A ``Scene`` holds every obstacle as fixed-size arrays: line segments (walls, and the edges
of polygons), circles and axis-aligned boxes, each with a boolean mask so that scenes with
different obstacle counts can be padded to one shape and vmapped (``pad_scene``,
``stack_scenes``). All lengths are metres, all angles radians (world frame, counter-
clockwise from +x).

Ray casting (``ray_cast``; ``fan_cast`` for fans of rays from shared origins) is closed
form (ray-segment, ray-circle and ray-slab intersection), so the returned distance is
exact to float precision and costs the same for every ray; there is no marching. A ray
that starts inside a circle or box returns 0: the sensor is touching or inside the
obstacle. A ray parallel to a segment misses it (a segment seen edge-on has
no width; the segments that meet it at its ends catch such rays).

The query functions are jitted (one compile per scene shape), so eager callers such as
layout checks do not pay op-by-op dispatch; inside another jit they simply inline.

Clearance is the signed distance from a point to the nearest obstacle: negative inside a
circle or box, the plain distance for segments (they have no inside). A polygon converted
to segments therefore has no inside either; a disc robot moving a few millimetres per step
cannot reach a polygon's interior without first overlapping an edge, which
``disc_collides`` reports.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

# Below this |cross(d, e)| a ray and a segment count as parallel, and below this |d_i| a ray
# counts as parallel to a box's slab: dividing by smaller numbers only amplifies rounding.
_EPS = 1e-9


@struct.dataclass
class Scene:
    """Obstacles of one 2D world as padded arrays (masks mark the real entries)."""

    segments: jax.Array  # float32 (N, 4): x0, y0, x1, y1 of each segment (m)
    segment_mask: jax.Array  # bool (N,): True for a real segment, False for padding
    circles: jax.Array  # float32 (M, 3): centre x, centre y, radius (m)
    circle_mask: jax.Array  # bool (M,): True for a real circle
    boxes: jax.Array  # float32 (K, 4): xmin, ymin, xmax, ymax (m)
    box_mask: jax.Array  # bool (K,): True for a real box

    @property
    def shape(self) -> tuple[int, int, int]:
        """Padded (segments, circles, boxes) counts: the static part of a scene."""
        return (
            int(self.segments.shape[-2]),
            int(self.circles.shape[-2]),
            int(self.boxes.shape[-2]),
        )


def polygon_segments(vertices: Sequence[Sequence[float]]) -> np.ndarray:
    """float32 ``(V, 4)``: the closed loop of edges of a polygon given by ``V >= 3`` vertices.

    Meant for convex polygons (the edges are all the scene needs; see the module note on
    insides).
    """
    v = np.asarray(vertices, np.float32)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise ValueError(f"a polygon needs >= 3 (x, y) vertices, got shape {v.shape}")
    return np.concatenate([v, np.roll(v, -1, axis=0)], axis=1)


def _rows(x, width: int, name: str) -> np.ndarray:
    a = np.asarray(x, np.float32).reshape(-1, width) if np.size(x) else np.zeros((0, width))
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a.astype(np.float32)


def _padded(a: np.ndarray, n: int | None) -> tuple[np.ndarray, np.ndarray]:
    # At least one row, so reductions over an axis never see an empty array.
    n = max(1, a.shape[0]) if n is None else n
    if n < a.shape[0]:
        raise ValueError(f"cannot pad {a.shape[0]} entries down to {n}")
    out = np.zeros((n, a.shape[1]), np.float32)
    out[: a.shape[0]] = a
    mask = np.zeros(n, bool)
    mask[: a.shape[0]] = True
    return out, mask


def make_scene(
    segments: Sequence[Sequence[float]] = (),
    circles: Sequence[Sequence[float]] = (),
    boxes: Sequence[Sequence[float]] = (),
    polygons: Sequence[Sequence[Sequence[float]]] = (),
    pad: tuple[int, int, int] | None = None,
) -> Scene:
    """A ``Scene`` from plain lists (metres).

    ``segments``: rows (x0, y0, x1, y1); ``circles``: rows (x, y, r) with r > 0; ``boxes``:
    rows (xmin, ymin, xmax, ymax) with min < max; ``polygons``: vertex lists, appended to the
    segments. ``pad`` = (segments, circles, boxes) pads to those counts (masked), for
    vmapping scenes of different sizes; otherwise each array has max(1, count) rows.
    """
    seg = _rows(segments, 4, "segments")
    if len(polygons):
        seg = np.concatenate([seg] + [polygon_segments(p) for p in polygons], axis=0)
    circ = _rows(circles, 3, "circles")
    box = _rows(boxes, 4, "boxes")
    if np.any(circ[:, 2] <= 0):
        raise ValueError(f"circle radii must be > 0, got {circ[:, 2].tolist()}")
    if np.any(box[:, 0] >= box[:, 2]) or np.any(box[:, 1] >= box[:, 3]):
        raise ValueError(f"boxes need xmin < xmax and ymin < ymax, got {box.tolist()}")
    ns, nc, nb = (None, None, None) if pad is None else pad
    seg, seg_m = _padded(seg, ns)
    circ, circ_m = _padded(circ, nc)
    box, box_m = _padded(box, nb)
    return Scene(
        segments=jnp.asarray(seg),
        segment_mask=jnp.asarray(seg_m),
        circles=jnp.asarray(circ),
        circle_mask=jnp.asarray(circ_m),
        boxes=jnp.asarray(box),
        box_mask=jnp.asarray(box_m),
    )


def pad_scene(scene: Scene, n_segments: int, n_circles: int, n_boxes: int) -> Scene:
    """``scene`` padded (with masked rows) to the given counts; refuses to shrink."""

    def pad(a, m, n, name):
        extra = n - a.shape[0]
        if extra < 0:
            raise ValueError(f"scene has {a.shape[0]} {name}, cannot pad to {n}")
        return jnp.pad(a, ((0, extra), (0, 0))), jnp.pad(m, (0, extra))

    seg, seg_m = pad(scene.segments, scene.segment_mask, n_segments, "segments")
    circ, circ_m = pad(scene.circles, scene.circle_mask, n_circles, "circles")
    box, box_m = pad(scene.boxes, scene.box_mask, n_boxes, "boxes")
    return Scene(seg, seg_m, circ, circ_m, box, box_m)


def stack_scenes(scenes: Sequence[Scene]) -> Scene:
    """One batched ``Scene`` (leading axis = scene) from scenes of any counts."""
    n = [max(s.shape[i] for s in scenes) for i in range(3)]
    padded = [pad_scene(s, *n) for s in scenes]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *padded)


# -- ray casting ----------------------------------------------------------------------------


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


# Every caster below takes ``F`` ray origins ``(F, 1)`` (px, py) and ``R`` unit directions
# from each ``(F, R, 1)`` (dx, dy), against the ``N`` elements of one kind in the last axis,
# and returns ``(F, R)``. A fan of rays from one point (a LiDAR, an IR beam) shares every
# term that depends on the origin alone (its offset to a segment's start and the cross
# product with the segment, its offset to a circle's centre and to a box's faces): those
# are computed once per origin, at ``(F, 1, N)``, not once per ray.


def _ray_segments(px, py, dx, dy, scene: Scene) -> jax.Array:
    s = scene.segments
    ax, ay = s[:, 0], s[:, 1]
    ex, ey = s[:, 2] - ax, s[:, 3] - ay
    wx, wy = (ax - px)[..., None, :], (ay - py)[..., None, :]
    cwe = _cross(wx, wy, ex, ey)  # origin-only: (F, 1, N)
    denom = _cross(dx, dy, ex, ey)
    ok = jnp.abs(denom) > _EPS
    safe = jnp.where(ok, denom, 1.0)
    t = cwe / safe
    u = _cross(wx, wy, dx, dy) / safe
    hit = ok & (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & scene.segment_mask
    return jnp.min(jnp.where(hit, t, jnp.inf), axis=-1)


def _ray_circles(px, py, dx, dy, scene: Scene) -> jax.Array:
    c = scene.circles
    ox, oy = px - c[:, 0], py - c[:, 1]
    cc = (ox * ox + oy * oy - c[:, 2] ** 2)[..., None, :]  # origin-only
    ox, oy = ox[..., None, :], oy[..., None, :]
    b = dx * ox + dy * oy
    disc = b * b - cc
    t_near = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    inside = cc <= 0.0
    hit = (inside | ((disc >= 0.0) & (t_near >= 0.0))) & scene.circle_mask
    return jnp.min(jnp.where(hit, jnp.where(inside, 0.0, t_near), jnp.inf), axis=-1)


def _slab(p, d, lo, hi):
    # Entry/exit parameters of the ray along one axis; a parallel ray is inside the slab
    # for every t or for none. ``p`` (F, 1) origins, ``d`` (F, R, 1) directions.
    par = jnp.abs(d) < _EPS
    inv = 1.0 / jnp.where(par, 1.0, d)
    t0, t1 = (lo - p)[..., None, :] * inv, (hi - p)[..., None, :] * inv
    inside = ((p >= lo) & (p <= hi))[..., None, :]
    near = jnp.where(par, jnp.where(inside, -jnp.inf, jnp.inf), jnp.minimum(t0, t1))
    far = jnp.where(par, jnp.where(inside, jnp.inf, -jnp.inf), jnp.maximum(t0, t1))
    return near, far


def _ray_boxes(px, py, dx, dy, scene: Scene) -> jax.Array:
    b = scene.boxes
    nx, fx = _slab(px, dx, b[:, 0], b[:, 2])
    ny, fy = _slab(py, dy, b[:, 1], b[:, 3])
    near, far = jnp.maximum(nx, ny), jnp.minimum(fx, fy)
    hit = (near <= far) & (far >= 0.0) & scene.box_mask
    return jnp.min(jnp.where(hit, jnp.maximum(near, 0.0), jnp.inf), axis=-1)


@jax.jit
def fan_cast(
    scene: Scene, origins: jax.Array, dx: jax.Array, dy: jax.Array, max_range: float
) -> jax.Array:
    """Exact distance (m) along fans of rays to the nearest obstacle, ``max_range`` if none.

    ``origins``: ``(..., 2)`` one start point (m) per fan; ``dx``, ``dy``: ``(..., R)`` the
    unit directions of the fan's ``R`` rays (world frame). Returns float32 ``(..., R)`` in
    ``[0, max_range]``. The terms that depend on a fan's origin alone are computed once
    per fan (see the casters above), so ``R`` rays from one point cost less than ``R``
    separate ``ray_cast`` rays, with the same float32 operations on every ray, hence the
    same distances to the bit.
    """
    origins = jnp.asarray(origins, jnp.float32)
    px, py = origins[..., 0, None], origins[..., 1, None]
    dx = jnp.asarray(dx, jnp.float32)[..., None]
    dy = jnp.asarray(dy, jnp.float32)[..., None]
    t = jnp.minimum(_ray_segments(px, py, dx, dy, scene), _ray_circles(px, py, dx, dy, scene))
    t = jnp.minimum(t, _ray_boxes(px, py, dx, dy, scene))
    return jnp.minimum(t, max_range).astype(jnp.float32)


@jax.jit
def ray_cast(scene: Scene, origins: jax.Array, angles: jax.Array, max_range: float) -> jax.Array:
    """Exact distance (m) along each ray to the nearest obstacle, ``max_range`` if none.

    ``origins``: ``(..., 2)`` ray starts (m); ``angles``: ``(...)`` world-frame directions
    (rad), same leading shape. Returns float32 ``(...)`` in ``[0, max_range]``: a fan of
    one ray per origin (``fan_cast``).
    """
    angles = jnp.asarray(angles, jnp.float32)[..., None]
    return fan_cast(scene, origins, jnp.cos(angles), jnp.sin(angles), max_range)[..., 0]


# -- clearance ------------------------------------------------------------------------------


@jax.jit
def element_clearances(scene: Scene, point: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Signed distance (m) from ``point`` ``(..., 2)`` to every segment, circle and box.

    Returns ``(segments (..., N), circles (..., M), boxes (..., K))``; padding rows are
    ``inf``. Negative inside a circle or box.
    """
    point = jnp.asarray(point, jnp.float32)
    px, py = point[..., 0, None], point[..., 1, None]

    s = scene.segments
    ex, ey = s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]
    ee = ex * ex + ey * ey
    h = ((px - s[:, 0]) * ex + (py - s[:, 1]) * ey) / jnp.where(ee > 0, ee, 1.0)
    h = jnp.clip(h, 0.0, 1.0)
    d_seg = jnp.hypot(px - s[:, 0] - h * ex, py - s[:, 1] - h * ey)

    c = scene.circles
    d_circ = jnp.hypot(px - c[:, 0], py - c[:, 1]) - c[:, 2]

    b = scene.boxes
    qx = jnp.abs(px - 0.5 * (b[:, 0] + b[:, 2])) - 0.5 * (b[:, 2] - b[:, 0])
    qy = jnp.abs(py - 0.5 * (b[:, 1] + b[:, 3])) - 0.5 * (b[:, 3] - b[:, 1])
    outside = jnp.hypot(jnp.maximum(qx, 0.0), jnp.maximum(qy, 0.0))
    d_box = outside + jnp.minimum(jnp.maximum(qx, qy), 0.0)

    return (
        jnp.where(scene.segment_mask, d_seg, jnp.inf),
        jnp.where(scene.circle_mask, d_circ, jnp.inf),
        jnp.where(scene.box_mask, d_box, jnp.inf),
    )


@jax.jit
def clearance(scene: Scene, point: jax.Array) -> jax.Array:
    """Signed distance (m) from ``point`` ``(..., 2)`` to the nearest obstacle (``inf`` if
    the scene is empty)."""
    d_seg, d_circ, d_box = element_clearances(scene, point)
    return jnp.minimum(jnp.minimum(d_seg.min(-1), d_circ.min(-1)), d_box.min(-1))


@jax.jit
def disc_collides(scene: Scene, centre: jax.Array, radius: float) -> jax.Array:
    """bool: a disc of ``radius`` (m) at ``centre`` ``(..., 2)`` overlaps an obstacle."""
    return clearance(scene, centre) < radius
