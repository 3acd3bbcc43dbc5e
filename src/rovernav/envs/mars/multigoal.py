"""Multi-goal Mars exploration: visit K goals in any order.

Description
    The single-goal world of ``env.py`` (same scenes, window, trail, moves and collision
    rule) with ``n_goals`` goal cells (default 3, the paper's multi-goal task). The episode
    succeeds only when every goal has been visited; goals may be visited in any order.

Action Space
    As ``MarsEnv``: ``Discrete(4)`` (or 8).

Observation Space
    A goal dict, so that goal-conditioned learners and SB3's HER work unchanged:

    * ``observation``: uint8 occupancy + trail windows, as ``MarsEnv``.
    * ``achieved_goal``: float32 ``(2,)``, the rover's cell.
    * ``desired_goal``: float32 ``(2,)``, the *next* goal in the task's list order that is
      not yet visited (the last goal once all are visited). A flat goal-conditioned agent
      (DQN-HER) follows this order; choosing the order is what the hierarchical agents'
      high level learns (``agents/hdqn.py``).
    * ``goals``: float32 ``(K, 2)``, every goal cell; ``visited``: uint8 ``(K,)``.

Rewards
    +10 on a step that visits a new goal (``reward_goal``), -1 on any other step, -50 on a
    collision (as ``MarsEnv``, which explains the -50): the task's own reward, what the
    hierarchical agents' high level learns from. ``compute_reward(achieved, desired)`` is
    the single-goal sparse reward, 0 on reaching (``reward_reach``, REFERENCE.md's HER
    convention), -1 otherwise, -50 on a collision: the form HER relabels with and the
    low level's intrinsic reward. A flat DQN-HER learns from it alone, so it does not see
    ``reward_goal``.

    Why a goal visit is worth +10 and not 0 (the paper does not give its multi-goal
    reward): with 0 it differs from a step by 1, and every state of a run that has not yet
    finished a whole tour is worth about ``-1 / (1 - gamma) = -50``, so a high level
    without hindsight learns nothing until it completes all K goals by chance. Measured
    (2 seeds, the study's budgets: 300k steps on 10x10, 200k on 20x20 and 20x30; greedy
    success on 1,000 fresh scenes; ``rovernav train rovernav/Mars-SIZE-MultiGoal-v0 AGENT
    --seeds 2 --steps N --env-set reward_goal=X``, AMD EPYC, 2026-12-21), X = 0 / 10:
    H-DQN 10x10 92.9 / 92.4 %, 20x20 30.3 / 65.1 %, 20x30 3.6 / 55.1 %; GDH-DQN, whose
    high level has hindsight, 91.0 / 91.5 %, 73.6 / 74.3 %, 65.5 / 67.3 %. On 20x20 X = 25
    and 50 gave H-DQN 67.9 and 67.0 % (with ``reward_reach`` = X as well; with both at 10,
    69.4 %; ``reward_reach=10`` alone 35.8 %). ``--env-set reward_goal=0`` gives the old
    task.

Starting State
    A uniform free cell; the K goals are distinct free cells whose BFS path length from the
    start is in ``[min_goal_dist, max_goal_dist]`` (so all lie in the start's connected free
    region). ``state.shortest`` is the length of the shortest tour start -> all goals (BFS
    between every pair, minimum over visiting orders), for SPL.

Episode End
    Terminated: all goals visited (success) or a collision. Truncated: ``max_steps`` steps,
    by default ``K * (H + W)``: the single-goal limit ``H + W`` scaled per goal.

Arguments
    ``height``, ``width``, ``n_goals`` (static, 1..8), ``window``, ``n_actions``, ``trail``.

Version History
    v0: first release.
"""

from __future__ import annotations

import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from rovernav.envs.core import Box, Dict
from rovernav.envs.mars.env import MarsEnv, window_bits
from rovernav.envs.mars.generator import (
    UNREACHED,
    SceneConfigError,
    bfs_distance,
    draw_until_valid,
    obstacle_field,
)


@struct.dataclass
class MultiParams:
    density: float = 0.25  # fraction of cells that are obstacles, in [0, 1)
    min_goal_dist: int = 5  # minimum BFS path length start -> each goal (steps)
    max_goal_dist: int = 20  # maximum BFS path length start -> each goal (steps)
    max_steps: int = 60  # time limit (steps); K * (H + W) by default
    reward_step: float = -1.0  # reward of a step that neither collides nor visits a new goal
    reward_goal: float = 10.0  # reward of a step that visits a new goal (see Rewards)
    reward_collision: float = -50.0  # reward of a step into an obstacle or off the map
    reward_reach: float = 0.0  # compute_reward's reward for reaching a (relabelled) goal
    bank: Any = None  # MultiSceneBank or None: reset draws from it instead of generating


@struct.dataclass
class MultiSceneBank:
    bits: jax.Array  # uint32 (N, H, W): window bitmask of every cell
    start: jax.Array  # int32 (N, 2): start cells
    goals: jax.Array  # int32 (N, K, 2): goal cells
    shortest: jax.Array  # int32 (N,): shortest tour start -> every goal (steps)


@struct.dataclass
class MultiState:
    bits: jax.Array | None  # uint32 (H, W): window bitmask per cell; None with a bank
    scene: jax.Array  # int32 (): index into params.bank, -1 for a procedural scene
    pos: jax.Array  # int32 (2,): rover cell (row, col)
    goals: jax.Array  # int32 (K, 2): goal cells
    visited: jax.Array  # bool (K,): goal already visited
    order: jax.Array  # int32 (K,): 1-based visiting order of each goal, 0 = not yet
    start: jax.Array  # int32 (2,): start cell
    t: jax.Array  # int32 (): steps taken this episode
    trail: jax.Array  # uint32 (): trail-window bitmask
    shortest: jax.Array  # int32 (): shortest tour length (steps), for SPL


def shortest_tour(dist_from: jax.Array) -> jax.Array:
    """Shortest path start -> all K goals in any order.

    ``dist_from`` is int32 ``(K + 1, K)``: row 0 the BFS distances start -> goal j, row
    ``i + 1`` goal i -> goal j. The orders are enumerated statically (K <= 8 keeps it small
    enough for K = 3's six orders to be free).
    """
    return best_tour(dist_from)[0]


def best_tour(dist_from: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(length, order)`` of the shortest tour: int32 ``()`` and the goals' indices in
    visiting order, int32 ``(K,)`` (``dist_from`` as in ``shortest_tour``)."""
    k = dist_from.shape[1]
    perms = np.array(list(itertools.permutations(range(k))), np.int32)  # (P, K)
    first = dist_from[0, perms[:, 0]]
    rest = dist_from[perms[:, :-1] + 1, perms[:, 1:]].sum(axis=1) if k > 1 else 0
    lengths = first + rest
    best = jnp.argmin(lengths)
    return lengths[best], jnp.asarray(perms)[best]


class MarsMultiEnv(MarsEnv):
    """Mapless navigation that must visit every one of ``n_goals`` goals."""

    stochastic_step = False

    def __init__(
        self,
        height: int = 10,
        width: int = 10,
        n_goals: int = 3,
        window: int = 5,
        n_actions: int = 4,
        trail: bool = True,
    ):
        if not 1 <= int(n_goals) <= 8:
            raise SceneConfigError(f"n_goals must be in 1..8, got {n_goals}")
        super().__init__(height, width, window=window, n_actions=n_actions, trail=trail)
        self.n_goals = int(n_goals)
        self.name = f"Mars-{height}x{width}-{n_goals}goals"

    @property
    def default_params(self) -> MultiParams:
        steps = self.height + self.width
        return MultiParams(
            min_goal_dist=max(1, min(steps // 4, steps - 2)),
            max_goal_dist=steps,
            max_steps=self.n_goals * steps,
        )

    def validate(self, params) -> None:
        super().validate(params)
        n = self.height * self.width
        free = n - round(float(params.density) * n)
        if free < self.n_goals + 1:
            raise SceneConfigError(
                f"density {params.density} leaves {free} free cells on a "
                f"{self.height}x{self.width} map: need {self.n_goals + 1} for a start and "
                f"{self.n_goals} goals"
            )

    def reach_reward(self, params):
        """``compute_reward``'s reward for reaching a (relabelled) goal: ``reward_reach``
        (0), not the task's ``reward_goal``; what HER relabels with and the hierarchical
        agents' low level learns from (Rewards)."""
        return params.reward_reach

    def observation_space(self, params) -> Dict:
        hi = np.array([self.height - 1, self.width - 1], np.float32)
        k = self.n_goals
        return Dict(
            {
                "observation": Box(0, 1, (self.obs_size,), jnp.uint8),
                "achieved_goal": Box(0.0, hi, (2,), jnp.float32),
                "desired_goal": Box(0.0, hi, (2,), jnp.float32),
                "goals": Box(0.0, np.broadcast_to(hi, (k, 2)).copy(), (k, 2), jnp.float32),
                "visited": Box(0, 1, (k,), jnp.uint8),
            }
        )

    # -- scenes -----------------------------------------------------------------------
    def generate(self, key: jax.Array, params) -> MultiSceneBank:
        """One procedural scene: obstacles, start, K goals, shortest tour."""
        k_goals = self.n_goals
        h, w = self.height, self.width

        def attempt(key):
            k1, k2, k3 = jax.random.split(key, 3)
            obst = obstacle_field(k1, h, w, params.density, 1)
            free = ~obst
            g = jax.random.gumbel(k2, (h * w,))
            start_idx = jnp.argmax(jnp.where(free.ravel(), g, -jnp.inf))
            start = jnp.stack([start_idx // w, start_idx % w]).astype(jnp.int32)
            dist = bfs_distance(free, start, self.diagonal)
            ok = (dist >= params.min_goal_dist) & (dist <= params.max_goal_dist) & free
            # K distinct cells: the top-K of Gumbel noise over the allowed cells.
            score = jnp.where(ok.ravel(), jax.random.gumbel(k3, (h * w,)), -jnp.inf)
            _, idx = jax.lax.top_k(score, k_goals)
            goals = jnp.stack([idx // w, idx % w], axis=-1).astype(jnp.int32)
            found = ok.sum() >= k_goals
            return obst, start, goals, found

        obst, start, goals, found = draw_until_valid(attempt, key, 64)
        obst = jnp.where(found, obst, jnp.zeros_like(obst))
        free = ~obst
        sources = jnp.concatenate([start[None], goals], axis=0)  # (K + 1, 2)
        d = jax.vmap(lambda s: bfs_distance(free, s, self.diagonal))(sources)  # (K + 1, H, W)
        dist_from = d[:, goals[:, 0], goals[:, 1]]  # (K + 1, K)
        tour = jnp.minimum(shortest_tour(dist_from), UNREACHED)
        return MultiSceneBank(
            bits=window_bits(obst, self.window), start=start, goals=goals, shortest=tour
        )

    def state_from_map(self, obstacles, start, goals) -> MultiState:
        """Start state of a hand-made scene (bool ``(H, W)`` map, ``goals`` (K, 2))."""
        start = jnp.asarray(start, jnp.int32)
        goals = jnp.asarray(goals, jnp.int32).reshape(-1, 2)
        if goals.shape[0] != self.n_goals:
            raise SceneConfigError(f"need {self.n_goals} goals, got {goals.shape[0]}")
        named = [("start", start)] + [(f"goal {i}", g) for i, g in enumerate(goals)]
        obst = self.check_hand_map(obstacles, named)
        free = ~obst
        sources = jnp.concatenate([start[None], goals], axis=0)
        d = jax.vmap(lambda s: bfs_distance(free, s, self.diagonal))(sources)
        tour = shortest_tour(d[:, goals[:, 0], goals[:, 1]])
        return self._new_state(window_bits(obst, self.window), jnp.int32(-1), start, goals, tour)

    def _new_state(self, bits, scene, start, goals, shortest) -> MultiState:
        k = self.n_goals
        return MultiState(
            bits=bits,
            scene=scene,
            pos=start,
            goals=goals,
            visited=jnp.zeros(k, bool),
            order=jnp.zeros(k, jnp.int32),
            start=start,
            t=jnp.int32(0),
            trail=jnp.uint32(0),
            shortest=jnp.asarray(shortest, jnp.int32),
        )

    # -- dynamics ---------------------------------------------------------------------
    def reset_env(self, key: jax.Array, params) -> tuple[dict, MultiState]:
        if params.bank is None:
            sc = self.generate(key, params)
            state = self._new_state(sc.bits, jnp.int32(-1), sc.start, sc.goals, sc.shortest)
        else:
            i = jax.random.randint(key, (), 0, params.bank.shortest.shape[0])
            b = params.bank
            state = self._new_state(None, i, b.start[i], b.goals[i], b.shortest[i])
        return self.get_obs(state, params), state

    def step_env(self, key: jax.Array, state: MultiState, action: jax.Array, params):
        blocked, pos, trail = self._move(state, action, params)
        at_goal = jnp.all(state.goals == pos[None, :], axis=-1) & ~blocked
        new = at_goal & ~state.visited
        visited = state.visited | new
        n_before = state.visited.sum().astype(jnp.int32)
        order = jnp.where(new, n_before + 1, state.order)
        success = jnp.all(visited) & ~blocked
        t = state.t + 1
        terminated = success | blocked
        truncated = ~terminated & (t >= params.max_steps)
        reward = jnp.where(
            blocked,
            params.reward_collision,
            jnp.where(new.any(), params.reward_goal, params.reward_step),
        ).astype(jnp.float32)
        state = state.replace(pos=pos, t=t, trail=trail, visited=visited, order=order)
        info = {
            "is_success": success,
            "is_collision": blocked,
            "is_timeout": truncated,
            "goals_visited": visited.sum().astype(jnp.int32),
            "reward_terms": {"sparse": reward},
        }
        return self.get_obs(state, params), state, reward, terminated, truncated, info

    def current_goal(self, state: MultiState) -> jax.Array:
        """int32 ``(2,)``: the first unvisited goal in list order (the last if all are)."""
        idx = jnp.where(jnp.all(state.visited), self.n_goals - 1, jnp.argmin(state.visited))
        return state.goals[idx]

    def get_obs(self, state: MultiState, params) -> dict:
        win = (self._cell_bits(state, params) >> self._bit_idx) & 1
        if self.trail:
            win = jnp.concatenate([win, (state.trail >> self._bit_idx) & 1])
        return {
            "observation": win.astype(jnp.uint8),
            "achieved_goal": state.pos.astype(jnp.float32),
            "desired_goal": self.current_goal(state).astype(jnp.float32),
            "goals": state.goals.astype(jnp.float32),
            "visited": state.visited.astype(jnp.uint8),
        }

    # -- rendering --------------------------------------------------------------------
    def render_path(self, state: MultiState, params, path) -> np.ndarray:
        """Picture with every goal (visited ones grey, numbered in the order visited)."""
        from rovernav.envs.mars.viewer import render_state

        params = self.default_params if params is None else params
        return render_state(
            self,
            state,
            np.asarray(self.obstacles(state, params)),
            path=path,
            goals=np.asarray(state.goals),
            visited=np.asarray(state.visited),
            order=np.asarray(state.order),
        )
