"""Pictures and animations of Mars episodes (numpy only, no display needed)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rovernav.envs.media import write_frames, write_gif, write_png

__all__ = ["render_state", "write_frames", "write_gif", "write_png"]

SAND = np.array([222, 170, 120], np.uint8)
ROCK = np.array([92, 52, 36], np.uint8)
GOAL = np.array([40, 170, 70], np.uint8)
ROVER = np.array([30, 90, 220], np.uint8)
PATH = np.array([250, 230, 90], np.uint8)
WINDOW = np.array([255, 255, 255], np.uint8)
VISITED = np.array([150, 150, 150], np.uint8)
INK = np.array([0, 0, 0], np.uint8)

# 3x5 digits, row-major strings, for the visiting order drawn into goal cells.
_DIGITS = {
    1: "010110010010111",
    2: "111001111100111",
    3: "111001111001111",
    4: "101101111001001",
    5: "111100111001111",
    6: "111100111101111",
    7: "111001001001001",
    8: "111101111101111",
    9: "111101111001111",
}


def _draw_digit(big: np.ndarray, row: int, col: int, cell: int, digit: int) -> None:
    """Draw ``digit`` (1..9) centred in grid cell (row, col) of the upscaled picture."""
    if digit not in _DIGITS:
        return
    glyph = np.array([c == "1" for c in _DIGITS[digit]]).reshape(5, 3)
    s = max(1, cell // 8)
    g = np.kron(glyph, np.ones((s, s), bool))
    top = row * cell + (cell - g.shape[0]) // 2
    left = col * cell + (cell - g.shape[1]) // 2
    patch = big[top : top + g.shape[0], left : left + g.shape[1]]
    patch[g[: patch.shape[0], : patch.shape[1]]] = INK


def render_state(
    env,
    state,
    obstacles: np.ndarray,
    path: Sequence[Sequence[int]] | None = None,
    cell: int = 16,
    goals: np.ndarray | None = None,
    visited: np.ndarray | None = None,
    order: np.ndarray | None = None,
) -> np.ndarray:
    """RGB ``(H * cell, W * cell, 3)`` picture of one unbatched state.

    ``obstacles`` is the bool ``(H, W)`` map (``env.obstacles(state, params)``). Shows the
    map, the path taken so far (``path``: list of (row, col)), the rover, the goal (or
    ``goals``, with ``visited`` ones greyed) and the outline of the rover's local window.
    """
    r = env.r
    grid = np.asarray(obstacles, bool)
    img = np.where(grid[..., None], ROCK, SAND).astype(np.uint8)
    if path is not None:
        for row, col in path:
            img[int(row), int(col)] = PATH
    goal_list = np.asarray(state.goal).reshape(-1, 2) if goals is None else np.asarray(goals)
    for i, (row, col) in enumerate(goal_list):
        seen = visited is not None and bool(np.asarray(visited)[i])
        img[int(row), int(col)] = VISITED if seen else GOAL
    pr, pc = (int(v) for v in np.asarray(state.pos))
    img[pr, pc] = ROVER
    big = np.kron(img, np.ones((cell, cell, 1), np.uint8))
    # Local window outline (clipped to the map).
    top, left = (pr - r) * cell, (pc - r) * cell
    bottom, right = (pr + r + 1) * cell - 1, (pc + r + 1) * cell - 1
    h, w = big.shape[:2]
    t, b = max(top, 0), min(bottom, h - 1)
    lft, rgt = max(left, 0), min(right, w - 1)
    if top >= 0:
        big[t, lft : rgt + 1] = WINDOW
    if bottom < h:
        big[b, lft : rgt + 1] = WINDOW
    if left >= 0:
        big[t : b + 1, lft] = WINDOW
    if right < w:
        big[t : b + 1, rgt] = WINDOW
    # Grid lines.
    big[::cell, :, :] = (big[::cell, :, :] * 0.85).astype(np.uint8)
    big[:, ::cell, :] = (big[:, ::cell, :] * 0.85).astype(np.uint8)
    if order is not None:
        for (row, col), k in zip(goal_list, np.asarray(order), strict=True):
            if int(k) > 0:
                _draw_digit(big, int(row), int(col), cell, int(k))
    return big
