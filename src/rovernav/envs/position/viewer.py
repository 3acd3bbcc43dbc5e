"""Top-down pictures and animations of the Khepera IV arena (matplotlib, no display).

``render_state`` draws one state: floor, allowed square, walls, obstacles, targets (reached
ones greyed), the robot disc with its heading, its IR rays (coloured by reading) and
optionally the path so far. ``plot_paths`` draws several paths (say, every method's) on one
arena with a legend. ``episode_frames`` turns a recorded episode into frames for
``write_gif``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rovernav.envs.media import write_gif as _write_gif
from rovernav.envs.media import write_png
from rovernav.envs.sim.sensors import KHEPERA_IV_IR_ANGLES_DEG

FLOOR = "#f4f1ea"
OBSTACLE = "#6b4f3a"
WALL = "#333333"
TARGET = "#2a9d4a"
DONE = "#9a9a9a"
ROBOT = "#1f5fbf"


def _figure(size_px: int, title: bool = False):
    # A bare Figure with its own Agg canvas: no pyplot global state, safe in workers.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.91 if title else 0.96))
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return fig, ax


def _to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3]).astype(np.uint8)


def draw_arena(ax, env, params) -> None:
    """Floor, the allowed ``bound`` square (dashed), walls and obstacles of ``params.scene``."""
    from matplotlib.patches import Circle, Rectangle

    scene = params.scene
    bound = float(params.bound)
    half = env.wall_half if env.wall_half is not None else bound
    lim = max(half, bound) + 0.05
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.add_patch(Rectangle((-1.0, -1.0), 2.0, 2.0, color=FLOOR, zorder=0))
    ax.add_patch(
        Rectangle((-bound, -bound), 2 * bound, 2 * bound, fill=False, ls="--", lw=0.8, ec="#999999")
    )
    for row, ok in zip(np.asarray(scene.segments), np.asarray(scene.segment_mask), strict=True):
        if ok:
            ax.plot([row[0], row[2]], [row[1], row[3]], color=WALL, lw=2.5, zorder=2)
    for row, ok in zip(np.asarray(scene.circles), np.asarray(scene.circle_mask), strict=True):
        if ok:
            ax.add_patch(Circle((row[0], row[1]), row[2], color=OBSTACLE, zorder=2))
    for row, ok in zip(np.asarray(scene.boxes), np.asarray(scene.box_mask), strict=True):
        if ok:
            w, h = row[2] - row[0], row[3] - row[1]
            ax.add_patch(Rectangle((row[0], row[1]), w, h, color=OBSTACLE, zorder=2))


def draw_targets(ax, targets: np.ndarray, current: int | None, tolerance: float) -> None:
    """Targets with their reach circles; those before ``current`` are greyed."""
    from matplotlib.patches import Circle

    for i, (x, y) in enumerate(np.asarray(targets).reshape(-1, 2)):
        done = current is not None and i < current
        colour = DONE if done else TARGET
        ax.add_patch(Circle((x, y), tolerance, fill=False, ec=colour, lw=1.2, zorder=3))
        ax.plot([x], [y], marker="x", color=colour, ms=6, zorder=3)
        if np.asarray(targets).reshape(-1, 2).shape[0] > 1:
            ax.annotate(f"TP{i + 1}", (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)


def draw_robot(ax, pose: np.ndarray, ir: np.ndarray | None, params) -> None:
    """The robot disc, a heading line and the eight IR beams (red = close): each a wedge
    of the beam's half-angle out to the range read, with its axis drawn."""
    from matplotlib.patches import Circle, Wedge

    x, y, th = (float(v) for v in np.asarray(pose))
    r = float(params.body_radius)
    ax.add_patch(Circle((x, y), r, color=ROBOT, alpha=0.85, zorder=4))
    ax.plot([x, x + r * np.cos(th)], [y, y + r * np.sin(th)], color="white", lw=1.5, zorder=5)
    if ir is None:
        return
    rng = float(params.ir_range)
    half = float(params.ir_half_angle)
    for ang, reading in zip(np.deg2rad(KHEPERA_IV_IR_ANGLES_DEG), np.asarray(ir), strict=True):
        a = th + ang
        dist = rng * (1.0 - float(reading)) if reading > 0 else rng
        x0, y0 = x + r * np.cos(a), y + r * np.sin(a)
        colour = (min(1.0, 0.3 + reading), 0.2, 0.2) if reading > 0 else (0.6, 0.6, 0.6)
        ax.plot([x0, x0 + dist * np.cos(a)], [y0, y0 + dist * np.sin(a)], color=colour, lw=0.8)
        if half > 0:
            deg = float(np.rad2deg(a))
            ax.add_patch(Wedge((x0, y0), dist, deg - half, deg + half, color=colour, alpha=0.2))


def render_state(env, state, params, path: np.ndarray | None = None, size: int = 400) -> np.ndarray:
    """uint8 ``(size, size, 3)`` picture of one unbatched state; ``path`` ``(T, 2)`` (m)."""
    fig, ax = _figure(size)
    draw_arena(ax, env, params)
    draw_targets(ax, state.targets, int(state.target_index), float(params.goal_tolerance))
    if path is not None and len(path):
        p = np.asarray(path).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], color=ROBOT, lw=1.0, alpha=0.7, zorder=3)
    draw_robot(ax, state.pose, state.ir, params)
    return _to_array(fig)


def plot_paths(
    env,
    params,
    paths: Sequence[np.ndarray],
    labels: Sequence[str],
    targets: np.ndarray | None = None,
    title: str | None = None,
    file: str | Path | None = None,
    size: int = 600,
) -> np.ndarray:
    """Every path ``(T_i, 2)`` (m) on one arena, one colour and legend entry each.

    Returns the picture as uint8 ``(size, size, 3)`` and writes it to ``file`` (PNG) if
    given.
    """
    if len(paths) != len(labels):
        raise ValueError(f"{len(paths)} paths but {len(labels)} labels")
    fig, ax = _figure(size, title=bool(title))
    draw_arena(ax, env, params)
    if targets is not None:
        draw_targets(ax, targets, None, float(params.goal_tolerance))
    for path, label in zip(paths, labels, strict=True):
        p = np.asarray(path).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], lw=1.4, label=label, zorder=3)
        ax.plot(p[-1:, 0], p[-1:, 1], marker="o", ms=3, color=ax.lines[-1].get_color())
    ax.plot([float(params.start_x)], [float(params.start_y)], marker="s", color="k", ms=4)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    if title:
        ax.set_title(title, fontsize=9)
    img = _to_array(fig)
    if file is not None:
        write_png(img, file)
    return img


def episode_frames(env, params, first_state, states, every: int = 10, size: int = 320):
    """Frames of a recorded episode (``states``: leading axis = time), one per ``every``
    steps, each with the path so far."""
    import jax

    poses = np.asarray(states.pose)
    steps = poses.shape[0]
    frames = [render_state(env, first_state, params, None, size)]
    for t in range(every - 1, steps, every):
        s = jax.tree.map(lambda x, t=t: np.asarray(x)[t], states)
        path = np.concatenate([np.asarray(first_state.pose)[None, :2], poses[: t + 1, :2]])
        frames.append(render_state(env, s, params, path, size))
    return frames


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write ``frames`` as a looping GIF (10 frames/s: two per second of robot time)."""
    return _write_gif(frames, path, fps)
