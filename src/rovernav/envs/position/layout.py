"""Obstacle layouts of the Khepera IV arena and the checks that keep them solvable.

The paper's obstacle scene is not public (REFERENCE.md section 3), so rovernav chooses
``DEFAULT_LAYOUT``: four obstacles about 0.45 m from the start, three of them across the
paths to TP1-TP3, so that those targets need a detour but none needs more than a
reactive controller can find (the Braitenberg compositions reach all of them; see
tests/controllers/test_position_controllers.py).

``check_scene`` refuses a scene (``LayoutError``, a ``ValueError``) when an obstacle comes
closer than ``body_radius + min_gap`` to the start, to any point of the training circle or
to any test target, naming the obstacle and the point, or when a test target or the
training circle cannot be reached from the start by a disc robot (a 1 cm configuration-
space grid, flood-filled from the start).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from rovernav.envs.sim.geometry import Scene, element_clearances, make_scene


class PositionConfigError(ValueError):
    """A bad position-control parameter (unknown key, wrong type or value)."""


class LayoutError(PositionConfigError):
    """An obstacle layout that overlaps the start or a target, or cuts a target off."""


@dataclass(frozen=True)
class Layout:
    """Obstacles of the arena (metres), besides its walls."""

    #: (x, y, r) rows.
    circles: tuple[tuple[float, float, float], ...] = ()
    #: (xmin, ymin, xmax, ymax) rows.
    boxes: tuple[tuple[float, float, float, float], ...] = ()
    #: Convex polygons, each a tuple of (x, y) vertices; they become segments.
    polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    #: Free line segments (x0, y0, x1, y1).
    segments: tuple[tuple[float, float, float, float], ...] = ()
    name: str = "custom"


#: rovernav's obstacle arena: four obstacles about 0.45 m from the start (bearing, distance
#: of the centre): a circle r 0.08 at 175 deg across TP1 (178), a 0.12 m box at 110 deg
#: / 0.42 m across TP2 (135, for a controller that turns while it drives), a 0.14 m box
#: at 45 deg / 0.43 m across TP3 and a circle r 0.08 at 270 deg. Why these places: every gap
#: between obstacles is >= 0.3 m (twice the robot's 0.14 m width, so a reactive
#: controller that sees both sides still passes), and every obstacle ends >= 0.27 m
#: (0.2 m IR range + the body radius) inside the 0.8 m training circle, so no target
#: sits in IR view of an obstacle; a first try with 3 cm gaps trapped IPC-Braitenberg.
#: Plain Villela and IPC collide on the way to TP1-TP3 and 270 deg; both Braitenberg
#: compositions reach every test target and every 5-degree point of the training circle
#: from heading 0.
DEFAULT_LAYOUT = Layout(
    circles=((-0.448, 0.039, 0.08), (0.0, -0.45, 0.08)),
    boxes=((0.234, 0.234, 0.374, 0.374), (-0.204, 0.335, -0.084, 0.455)),
    name="default",
)


def wall_segments(half: float) -> list[tuple[float, float, float, float]]:
    """The four walls of a square of half side ``half`` (m) centred on the origin."""
    h = float(half)
    return [(-h, -h, h, -h), (h, -h, h, h), (h, h, -h, h), (-h, h, -h, -h)]


def layout_scene(layout: Layout | None, wall_half: float | None) -> Scene:
    """The ``Scene`` of a layout plus the arena walls (``wall_half=None``: no walls)."""
    layout = Layout() if layout is None else layout
    walls = [] if wall_half is None else wall_segments(wall_half)
    return make_scene(
        segments=walls + [tuple(s) for s in layout.segments],
        circles=layout.circles,
        boxes=layout.boxes,
        polygons=layout.polygons,
    )


def _rows(a, mask) -> np.ndarray:
    return np.asarray(a, np.float64)[np.asarray(mask, bool)]


def _same_rows(a: np.ndarray, b: np.ndarray, tol: float = 1e-6, ends: bool = False) -> bool:
    """The same multiset of rows, each to ``tol``; ``ends``: rows are segments, equal with
    their two end points in either order."""
    if a.shape != b.shape:
        return False
    left = list(range(len(b)))
    for row in a:
        alts = [row, np.concatenate([row[2:], row[:2]])] if ends else [row]
        hit = next((j for j in left if any(np.all(np.abs(b[j] - r) <= tol) for r in alts)), None)
        if hit is None:
            return False
        left.remove(hit)
    return True


def _flip(a: np.ndarray, cols: list[int], c: float) -> np.ndarray:
    """``a`` with its columns ``cols`` reflected about the coordinate ``c``."""
    a = a.copy()
    a[:, cols] = 2.0 * c - a[:, cols]
    return a


def mirror_axes(scene: Scene, centre: tuple[float, float]) -> tuple[str, ...]:
    """The lines through ``centre`` the scene is its own mirror image about: ``"x"`` the
    horizontal one (y -> 2 cy - y), ``"y"`` the vertical one (x -> 2 cx - x). Walls,
    circles, boxes and segments all count."""
    seg = _rows(scene.segments, scene.segment_mask)
    cir = _rows(scene.circles, scene.circle_mask)
    box = _rows(scene.boxes, scene.box_mask)
    axes = []
    for axis, c in (("x", float(centre[1])), ("y", float(centre[0]))):
        k = 1 if axis == "x" else 0  # the coordinate that flips
        fbox = _flip(box, [k, k + 2], c)
        fbox[:, [k, k + 2]] = fbox[:, [k + 2, k]]  # min and max trade places
        if (
            _same_rows(_flip(cir, [k], c), cir)
            and _same_rows(fbox, box)
            and _same_rows(_flip(seg, [k, k + 2], c), seg, ends=True)
        ):
            axes.append(axis)
    return tuple(axes)


def _describe(scene: Scene, kind: int, i: int, n_walls: int) -> str:
    if kind == 0:
        x0, y0, x1, y1 = (float(v) for v in np.asarray(scene.segments[i]))
        what = f"wall {i}" if i < n_walls else f"segment {i - n_walls}"
        return f"{what} ({x0:.3f}, {y0:.3f})-({x1:.3f}, {y1:.3f})"
    if kind == 1:
        x, y, r = (float(v) for v in np.asarray(scene.circles[i]))
        return f"circle {i} (centre ({x:.3f}, {y:.3f}), r {r:.3f})"
    x0, y0, x1, y1 = (float(v) for v in np.asarray(scene.boxes[i]))
    return f"box {i} ([{x0:.3f}, {x1:.3f}] x [{y0:.3f}, {y1:.3f}])"


def _nearest(scene: Scene, points: np.ndarray):
    """Per point: clearance (m), obstacle kind (0 seg, 1 circle, 2 box) and index."""
    parts = [np.asarray(a, np.float64) for a in element_clearances(scene, jnp.asarray(points))]
    per_kind = np.stack([p.min(-1) for p in parts], axis=-1)
    kind = per_kind.argmin(-1)
    index = np.stack([p.argmin(-1) for p in parts], axis=-1)
    rows = np.arange(points.shape[0])
    return per_kind[rows, kind], kind, index[rows, kind]


def _flood(free: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    # 4-connected flood fill by repeated dilation (numpy only; a few hundred passes on a
    # 240 x 240 grid).
    reach = np.zeros_like(free)
    reach[seed] = free[seed]
    while True:
        grow = reach.copy()
        grow[1:] |= reach[:-1]
        grow[:-1] |= reach[1:]
        grow[:, 1:] |= reach[:, :-1]
        grow[:, :-1] |= reach[:, 1:]
        grow &= free
        if (grow == reach).all():
            return reach
        reach = grow


def check_scene(
    scene: Scene,
    start: Sequence[float],
    train_radius: float,
    test_points: np.ndarray,
    body_radius: float,
    bound: float,
    min_gap: float = 0.02,
    resolution: float = 0.01,
    n_walls: int = 0,
    ir_gap: float = 0.006,
) -> None:
    """Raise ``LayoutError`` unless the start, the training circle (centred on the start)
    and every test target (points, m) are at least ``body_radius + min_gap`` (m) from every
    obstacle, inside the ``bound`` square, and connected to the start for a disc robot of
    ``body_radius`` that keeps ``ir_gap`` (m, where the IR failure threshold fires) off
    every obstacle.

    ``n_walls``: how many leading segments of the scene are arena walls (for messages).
    """
    need = body_radius + min_gap
    start = np.asarray(start, np.float64).reshape(2)
    bearings = np.deg2rad(np.arange(0.0, 360.0, 0.5))
    ring = start + train_radius * np.stack([np.cos(bearings), np.sin(bearings)], -1)
    test_points = np.asarray(test_points, np.float64).reshape(-1, 2)
    named = [("the start", start[None])]

    def label(k, p):
        deg = np.rad2deg(np.arctan2(p[1] - start[1], p[0] - start[0])) % 360.0
        return f"test target {k} at bearing {deg:.0f} deg ({p[0]:.3f}, {p[1]:.3f})"

    labels = [label(k, p) for k, p in enumerate(test_points)]
    named += [(lab, p[None]) for lab, p in zip(labels, test_points, strict=True)]
    named += [(f"the training circle (r {train_radius:.3f} m)", ring)]
    for what, pts in named:
        if np.any(np.abs(pts) > bound - body_radius):
            raise LayoutError(
                f"{what} lies outside the arena: it must be within {bound - body_radius:.3f} m "
                f"of the centre on each axis (bound {bound} m minus the robot radius)"
            )
        c, kind, idx = _nearest(scene, pts)
        worst = int(np.argmin(c))
        if c[worst] < need:
            at = ""
            if pts.shape[0] > 1:
                at = f" at bearing {np.rad2deg(bearings[worst]):.1f} deg"
            raise LayoutError(
                f"obstacle {_describe(scene, int(kind[worst]), int(idx[worst]), n_walls)} overlaps "
                f"{what}{at}: clearance {c[worst]:.3f} m < robot radius {body_radius} m + "
                f"gap {min_gap} m"
            )
    # Reachability on a configuration-space grid: a cell is free when the robot centred
    # there keeps its rim ``ir_gap`` off every obstacle (conservative: the IR test only
    # looks along eight rays).
    n = int(np.ceil(2 * bound / resolution)) + 1
    axis = np.linspace(-bound, bound, n)
    gx, gy = np.meshgrid(axis, axis, indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], -1)
    c, _, _ = _nearest(scene, grid)
    free = (c >= body_radius + ir_gap).reshape(n, n)

    def cell(p):
        return tuple(int(v) for v in np.clip(np.round((p + bound) / resolution), 0, n - 1))

    reach = _flood(free, cell(start))
    for lab, p in zip(labels, test_points, strict=True):
        if not reach[cell(p)]:
            raise LayoutError(f"{lab} is cut off from the start")
    cut = [b for b, p in zip(bearings, ring, strict=True) if not reach[cell(p)]]
    if cut:
        raise LayoutError(
            f"the training circle (r {train_radius:.3f} m) is cut off from the start at "
            f"bearing {np.rad2deg(cut[0]):.1f} deg"
        )
