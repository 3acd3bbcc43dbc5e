"""A* with the full map: the prior-map upper bound for the Mars world.

The search runs backwards, from the goal towards the rover, with the consistent heuristic
(Manhattan for 4 moves, Chebyshev for 8). With a consistent heuristic every expanded cell
has its exact cost-to-goal ``g``, and so does the neighbour it was reached from; the rover
therefore follows the chain of expanded cells by stepping to the neighbour of least ``g``,
and the plan computed once per episode (``Policy.begin``) serves every step. On the
multi-goal worlds the plan is the shortest tour: BFS distance maps from every goal and the
visiting order of least total length, then down the map of the next goal in that order.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rovernav.evaluation.policy import Policy

INF = jnp.int32(1 << 20)


def astar_cost_to_go(obstacles: jax.Array, goal: jax.Array, source: jax.Array, moves: jax.Array):
    """int32 ``(H, W)``: ``g`` of A* from ``goal`` until ``source`` is expanded.

    Expanded cells hold their exact path length to ``goal``; others hold an upper bound or
    ``INF``. ``moves`` is ``(n, 2)`` of (drow, dcol).
    """
    h, w = obstacles.shape
    rows, cols = jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij")
    dr, dc = jnp.abs(rows - source[0]), jnp.abs(cols - source[1])
    diagonal = moves.shape[0] > 4
    heur = jnp.maximum(dr, dc) if diagonal else dr + dc
    g0 = jnp.full((h, w), INF, jnp.int32).at[goal[0], goal[1]].set(0)
    open0 = jnp.zeros((h, w), bool).at[goal[0], goal[1]].set(True)
    closed0 = jnp.zeros((h, w), bool)

    def cond(c):
        g, opn, closed = c
        return jnp.logical_and(opn.any(), ~closed[source[0], source[1]])

    def body(c):
        g, opn, closed = c
        f = jnp.where(opn, g + heur, INF * 2)
        idx = jnp.argmin(f.ravel())
        cur = jnp.stack([idx // w, idx % w])
        opn = opn.at[cur[0], cur[1]].set(False)
        closed = closed.at[cur[0], cur[1]].set(True)
        gc = g[cur[0], cur[1]]

        def relax(i, gc_state):
            g, opn = gc_state
            nb = cur + moves[i]
            inside = (nb[0] >= 0) & (nb[0] < h) & (nb[1] >= 0) & (nb[1] < w)
            r, q = jnp.clip(nb[0], 0, h - 1), jnp.clip(nb[1], 0, w - 1)
            better = inside & ~obstacles[r, q] & ~closed[r, q] & (gc + 1 < g[r, q])
            g = g.at[r, q].set(jnp.where(better, gc + 1, g[r, q]))
            opn = opn.at[r, q].set(opn[r, q] | better)
            return g, opn

        g, opn = jax.lax.fori_loop(0, moves.shape[0], relax, (g, opn))
        return g, opn, closed

    g, _, _ = jax.lax.while_loop(cond, body, (g0, open0, closed0))
    return g


def astar_policy(env, env_params) -> Policy:
    """A* over ``env.obstacles(state)``; reads the privileged env state by design.
    Raises ``ValueError`` for an env that is not a grid world (no ``moves``)."""
    moves = getattr(env, "moves", None)
    if moves is None:
        raise ValueError(
            f"controller 'astar' plans on the Mars grid envs (rovernav/Mars-*), "
            f"not {getattr(env, 'name', type(env).__name__)!r}"
        )

    if hasattr(env, "n_goals"):
        return _tour_policy(env, env_params, moves)

    def init(key, params):
        h, w = env.height, env.width
        return jnp.full((h, w), INF, jnp.int32)

    def begin(carry, obs, state):
        return astar_cost_to_go(env.obstacles(state, env_params), state.goal, state.pos, moves)

    def act(carry, obs, state, key):
        return _descend(carry, state.pos, moves), carry

    return Policy(name="astar", init=init, act=act, begin=begin)


def _descend(cost_to_go: jax.Array, pos: jax.Array, moves: jax.Array) -> jax.Array:
    """The move to the neighbour of least cost-to-go (cells off the map: never)."""
    h, w = cost_to_go.shape
    nb = pos[None, :] + moves
    inside = (nb[:, 0] >= 0) & (nb[:, 0] < h) & (nb[:, 1] >= 0) & (nb[:, 1] < w)
    r = jnp.clip(nb[:, 0], 0, h - 1)
    q = jnp.clip(nb[:, 1], 0, w - 1)
    cost = jnp.where(inside, cost_to_go[r, q], INF * 2)
    return jnp.argmin(cost).astype(jnp.int32)


def _tour_policy(env, env_params, moves) -> Policy:
    """The multi-goal worlds' full-map upper bound: at the start, BFS distance maps from
    every goal and the shortest tour's visiting order (the one the env's ``shortest``, the
    SPL reference, is the length of); then down the distance map of the next unvisited
    goal in that order."""
    from rovernav.envs.mars.generator import bfs_distance
    from rovernav.envs.mars.multigoal import best_tour

    k = env.n_goals

    def init(key, params):
        h, w = env.height, env.width
        return jnp.full((k, h, w), INF, jnp.int32), jnp.arange(k, dtype=jnp.int32)

    def begin(carry, obs, state):
        free = ~env.obstacles(state, env_params)
        # (K, H, W): distance to goal j, in the env's own moves
        maps = jax.vmap(lambda g: bfs_distance(free, g, env.diagonal))(state.goals)
        from_start = maps[:, state.pos[0], state.pos[1]][None]  # (1, K)
        between = maps[:, state.goals[:, 0], state.goals[:, 1]].T  # (K, K): goal i -> goal j
        _, order = best_tour(jnp.concatenate([from_start, between], axis=0))
        return maps, order

    def act(carry, obs, state, key):
        maps, order = carry
        nxt = order[jnp.argmin(state.visited[order])]  # first unvisited in tour order
        return _descend(maps[nxt], state.pos, moves), carry

    return Policy(name="astar", init=init, act=act, begin=begin)
