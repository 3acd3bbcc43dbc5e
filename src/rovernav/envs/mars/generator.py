"""Scene generator for the Mars grid world.

The paper says only "many dense, irregular obstacles", so rovernav chooses (REFERENCE.md 1):

* Obstacles: white noise smoothed by ``blur_passes`` 3x3 box filters is a spatially
  correlated random field; cells above its ``1 - density`` quantile are obstacles. This gives
  clusters of irregular shape and the requested density *exactly* (up to rounding), which a
  random-walk grower only gives on average. Out-of-map counts as obstacle everywhere else.
* Start: a uniform free cell. Goal: a uniform free cell whose BFS (4-connected) path length
  from the start lies in ``[min_goal_dist, max_goal_dist]``; so start and goal are always in
  one connected free region and the scene is solvable within the time limit.
* If a draw has no such goal, the whole scene is drawn again (bounded ``lax.while_loop``).

Everything is pure JAX so that ``reset`` stays jit- and vmap-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: BFS distance of unreachable cells.
UNREACHED = jnp.int32(1 << 20)


class SceneConfigError(ValueError):
    """A scene configuration that cannot produce a valid start and goal."""


def _box_blur(x: jax.Array) -> jax.Array:
    p = jnp.pad(x, 1, mode="edge")
    h, w = x.shape
    acc = jnp.zeros_like(x)
    for dy in range(3):
        for dx in range(3):
            acc = acc + p[dy : dy + h, dx : dx + w]
    return acc / 9.0


def obstacle_field(key: jax.Array, height: int, width: int, density: jax.Array, blur_passes: int):
    """Boolean ``(height, width)`` obstacle map with ``round(density * H * W)`` obstacles."""
    field = jax.random.uniform(key, (height, width))
    for _ in range(blur_passes):
        field = _box_blur(field)
    # Tiny noise breaks ties so the obstacle count is exact.
    field = field + 1e-6 * jax.random.uniform(jax.random.fold_in(key, 1), (height, width))
    n = height * width
    n_obst = jnp.clip(jnp.round(density * n).astype(jnp.int32), 0, n - 2)
    order = jnp.sort(field.ravel())[::-1]
    # Threshold at the n_obst-th largest value; n_obst == 0 gives an empty map.
    thresh = jnp.where(n_obst > 0, order[jnp.maximum(n_obst - 1, 0)], jnp.inf)
    return field >= thresh


def bfs_distance(free: jax.Array, source: jax.Array, diagonal: bool = False) -> jax.Array:
    """BFS path length from ``source`` (row, col) over ``free`` cells: 4-connected, or
    8-connected with ``diagonal`` (static; the env's 8 moves, which check only the cell
    moved into, so a diagonal step may pass between two obstacles).

    Wavefront relaxation until nothing changes; unreachable and obstacle cells get
    ``UNREACHED``.
    """
    h, w = free.shape
    dist0 = jnp.full((h, w), UNREACHED, jnp.int32).at[source[0], source[1]].set(0)

    def relax(dist):
        p = jnp.pad(dist, 1, constant_values=UNREACHED)
        nb = jnp.minimum(
            jnp.minimum(p[:-2, 1:-1], p[2:, 1:-1]), jnp.minimum(p[1:-1, :-2], p[1:-1, 2:])
        )
        if diagonal:
            nb = jnp.minimum(
                nb,
                jnp.minimum(
                    jnp.minimum(p[:-2, :-2], p[:-2, 2:]), jnp.minimum(p[2:, :-2], p[2:, 2:])
                ),
            )
        return jnp.where(free, jnp.minimum(dist, nb + 1), UNREACHED).at[source[0], source[1]].set(0)

    def cond(c):
        return c[1]

    def body(c):
        d, _ = c
        nd = relax(d)
        return nd, jnp.any(nd != d)

    dist, _ = jax.lax.while_loop(cond, body, (dist0, jnp.bool_(True)))
    return dist


def _choice_from_mask(key: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniform cell (row, col) among ``mask``; second value says whether any existed."""
    h, w = mask.shape
    g = jax.random.gumbel(key, (h * w,))
    idx = jnp.argmax(jnp.where(mask.ravel(), g, -jnp.inf))
    return jnp.stack([idx // w, idx % w]).astype(jnp.int32), mask.any()


def draw_until_valid(attempt, key: jax.Array, max_tries: int):
    """``attempt(k)``'s outputs, whose last is a bool ``found``: the first draw with
    ``found`` among at most ``max_tries`` (``lax.while_loop``), else the last one drawn.

    The first draw uses the first half of ``split(key)``, each later one a key split off
    the second half. The loop starts from zero placeholders of ``attempt``'s shapes
    (``eval_shape``), so ``attempt`` is traced and compiled once, not once before the loop
    and again in its body: every program that generates scenes compiles faster."""
    k0, k = jax.random.split(key)
    blank = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(attempt, k0))

    def cond(c):
        tries, _, *out = c
        return jnp.logical_and(~out[-1], tries < max_tries)

    def body(c):
        tries, k, *_ = c
        k_next, sub = jax.random.split(k)
        first = tries == 0
        sub = jnp.where(first, k0, sub)
        k_next = jnp.where(first, k, k_next)
        return (tries + 1, k_next, *attempt(sub))

    _, _, *out = jax.lax.while_loop(cond, body, (jnp.int32(0), k, *blank))
    return tuple(out)


def generate_scene(
    key: jax.Array,
    height: int,
    width: int,
    density: jax.Array,
    min_goal_dist: jax.Array,
    max_goal_dist: jax.Array,
    blur_passes: int = 1,
    max_tries: int = 64,
    diagonal: bool = False,
):
    """Draw ``(obstacles, start, goal, shortest_path_len)``.

    ``obstacles`` is bool ``(H, W)``; ``start``/``goal`` are int32 ``(2,)`` (row, col);
    ``shortest_path_len`` is the BFS path length from start to goal (steps; 8-connected
    with ``diagonal``, for the env's 8 moves).
    """

    def attempt(k):
        k1, k2, k3 = jax.random.split(k, 3)
        obst = obstacle_field(k1, height, width, density, blur_passes)
        free = ~obst
        start, _ = _choice_from_mask(k2, free)
        dist = bfs_distance(free, start, diagonal)
        ok_goal = (dist >= min_goal_dist) & (dist <= max_goal_dist) & free
        goal, found = _choice_from_mask(k3, ok_goal)
        return obst, start, goal, dist[goal[0], goal[1]], found

    obst, start, goal, plen, found = draw_until_valid(attempt, key, max_tries)
    # After max_tries failures (only for absurd settings, which validation refuses) fall
    # back to an empty map so that the state stays valid.
    empty = jnp.zeros_like(obst)
    obst = jnp.where(found, obst, empty)
    return obst, start, goal, plen


def validate_scene_config(
    height: int,
    width: int,
    density: float,
    min_goal_dist: int,
    max_goal_dist: int,
    diagonal: bool = False,
):
    """Raise ``SceneConfigError`` naming the problem for settings that cannot work
    (``diagonal``: distances in 8 moves, as ``bfs_distance``)."""
    if height < 2 or width < 2:
        raise SceneConfigError(
            f"map {height}x{width} is too small: need at least 2x2 cells for a start and a goal"
        )
    if not (0.0 <= float(density) < 1.0):
        raise SceneConfigError(f"density must be in [0, 1), got {density}")
    free_cells = height * width - round(float(density) * height * width)
    if free_cells < 2:
        raise SceneConfigError(
            f"density {density} leaves {free_cells} free cell(s) on a {height}x{width} map: "
            "need at least 2 for a start and a goal"
        )
    if min_goal_dist < 1:
        raise SceneConfigError(f"min_goal_dist must be >= 1, got {min_goal_dist}")
    longest = max(height, width) - 1 if diagonal else height + width - 2
    if min_goal_dist > longest:
        raise SceneConfigError(
            f"map {height}x{width} is too small for a start-goal distance of {min_goal_dist}"
            f" (the longest straight path is {longest})"
        )
    if min_goal_dist > max_goal_dist:
        raise SceneConfigError(
            f"min_goal_dist {min_goal_dist} exceeds max_goal_dist {max_goal_dist}"
        )
