"""Single-goal Mars exploration grid world.

Description
    A rover on an ``H x W`` grid with dense irregular obstacle clusters must reach a goal
    cell. It has no prior map: it sees only a local occupancy window around itself and the
    goal's offset, as in Zhou et al. (Aerospace 2024). A fresh scene is drawn at every reset.

Action Space
    ``Discrete(4)``: 0 up (row - 1), 1 right (col + 1), 2 down (row + 1), 3 left (col - 1).
    With ``n_actions=8`` the four diagonals follow: 4 up-right, 5 down-right, 6 down-left,
    7 up-left.

Observation Space
    A goal dict (the form HER needs):

    * ``observation``: uint8 ``(2 * window * window,)``: the occupancy window centred on
      the rover (row-major, 1 = obstacle, out-of-map cells count as obstacles), then the
      trail window (1 = a cell of the window the rover has stood on since it came into
      view; cells that leave the window are forgotten). uint8, not float32: a quarter of
      the bytes per step; networks cast it.

      The trail is the rover's own odometry, not a prior map. Without it the policy is a
      memoryless map from (window, goal offset) to action and loops in concave obstacle
      pockets: DQN-HER plateaued at 88 % training / 86 % greedy success on 10x10 with the
      occupancy window alone (timeouts were the whole remainder), whatever the network
      width (128 or 256) or budget (200k or 300k steps).
    * ``achieved_goal``: float32 ``(2,)``, the rover's cell (row, col), in ``[0, (H-1, W-1)]``.
    * ``desired_goal``: float32 ``(2,)``, the goal cell (row, col).

    ``rovernav.envs.wrappers.FlattenGoal`` turns it into one vector (``goal_input``, which
    learners use too): ``[window, d / (H, W), clip(d, -r, r) / r]`` with ``d = goal -
    rover`` in cells and ``r`` the window's radius. The goal offset comes twice: scaled by
    the map size (REFERENCE.md's choice; the far goal's direction) and clipped to the window
    and scaled by its radius (a goal in sight, cell by cell). With the map-size scale alone
    a goal one cell away moved the network's input by 1 / H (0.05 on 20x20), beside 0/1
    window bits, and DQN without hindsight barely learned to use it: plain DQN on 10x10
    with goals 1-3 steps away, 2 seeds, 100,000 steps, reached 80.5 % of them with SPL
    0.675; with the window-scaled offset as well 99.9 % with SPL 0.999 (docs/results.md).

Rewards
    Sparse, the HER convention: 0 on reaching the goal, -1 on every other step, and -50 on
    a collision (``params.reward_*``). ``info["reward_terms"]`` carries the terms.

    Why -50 and not REFERENCE.md's -1: with -1 per step, a -1 collision ends the episode
    cheaper than any path, and DQN learned exactly that (100 % collisions). The return of
    a full timeout, -(H + W), is not enough either: learners bootstrap through the time
    limit and do not see the clock, so to them wandering costs -1 / (1 - gamma) = -50 at the
    paper's gamma 0.98, and plain DQN still learned to crash (100 % collisions on 10x10 with
    -20). -50 makes a collision as bad as never arriving.

Starting State
    A uniform free cell; the goal is a free cell whose BFS path length from the start is in
    ``[min_goal_dist, max_goal_dist]`` (see ``generator.py``).

Episode End
    Terminated: the rover reaches the goal (success) or tries to enter an obstacle or leave
    the map (collision; the rover does not move). Truncated: ``max_steps`` steps (default
    ``H + W``, the paper's "exploration steps per round") without either.
    ``info`` carries ``is_success``, ``is_collision``, ``is_timeout``.

Arguments
    ``height``, ``width``: map size (static). ``window``: side of the local view, 3 or 5
    (static, default 5; each cell's window is precomputed as a 32-bit mask). ``trail``:
    trail window on or off (static, default on). ``n_actions``: 4 or 8 (static).
    Runtime values are in ``MarsParams``.

Version History
    v0: first release.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from rovernav.envs.core import Box, Dict, Discrete, Env, coerce_overrides
from rovernav.envs.mars.generator import (
    SceneConfigError,
    bfs_distance,
    generate_scene,
    validate_scene_config,
)

MOVES = np.array(
    [[-1, 0], [0, 1], [1, 0], [0, -1], [-1, 1], [1, 1], [1, -1], [-1, -1]], dtype=np.int32
)


@struct.dataclass
class MarsParams:
    density: float = 0.25  # fraction of cells that are obstacles, in [0, 1)
    min_goal_dist: int = 5  # minimum BFS path length start -> goal (steps)
    max_goal_dist: int = 20  # maximum BFS path length start -> goal (steps)
    max_steps: int = 20  # time limit (steps); the paper's L + W
    reward_step: float = -1.0  # reward of a step that neither collides nor reaches the goal
    reward_goal: float = 0.0  # reward of the step that reaches the goal
    reward_collision: float = -50.0  # reward of a step into an obstacle or off the map
    bank: Any = None  # SceneBank or None: reset draws from it instead of generating


@struct.dataclass
class SceneBank:
    """Pre-generated scenes; ``reset`` then costs one random index instead of a BFS.

    Procedural generation (sort + BFS wavefront) runs at a few thousand scenes/s per core,
    far below the step rate, and under ``vmap`` an auto-reset computes a reset for every copy
    on every step. A bank of ~10^4-10^5 scenes keeps training diverse and resets cheap;
    evaluation uses fresh procedural scenes.
    """

    bits: jax.Array  # uint32 (N, H, W): window bitmask of every cell (see ``window_bits``)
    start: jax.Array  # int32 (N, 2): start cells
    goal: jax.Array  # int32 (N, 2): goal cells
    shortest: jax.Array  # int32 (N,): BFS path length start -> goal


@struct.dataclass
class MarsState:
    bits: jax.Array | None  # uint32 (H, W): window bitmask per cell; None with a bank
    scene: jax.Array  # int32 (): index into params.bank, -1 for a procedural scene
    pos: jax.Array  # int32 (2,): rover cell (row, col)
    goal: jax.Array  # int32 (2,): goal cell (row, col)
    start: jax.Array  # int32 (2,): start cell (row, col)
    t: jax.Array  # int32 (): steps taken this episode
    trail: jax.Array  # uint32 (): trail-window bitmask, same bit layout as the window
    shortest: jax.Array  # int32 (): BFS path length start -> goal (for SPL)


def window_bits(obstacles: jax.Array, window: int) -> jax.Array:
    """uint32 ``(H, W)``: bit ``i * window + j`` of cell (r, c) is the obstacle flag of
    cell ``(r - window//2 + i, c - window//2 + j)`` (out of map = 1).

    The step then reads one word per copy, for both the collision test and the
    observation, instead of gathering ``window**2`` cells: the difference between ~6 and
    ~10 million steps/s on two cores.
    """
    h, w = obstacles.shape
    r = window // 2
    padded = jnp.pad(obstacles, r, constant_values=True).astype(jnp.uint32)
    bits = jnp.zeros((h, w), jnp.uint32)
    for i in range(window):
        for j in range(window):
            bits = bits | (padded[i : i + h, j : j + w] << jnp.uint32(i * window + j))
    return bits


class MarsEnv(Env[MarsState, MarsParams]):
    """Mapless single-goal navigation on a grid with dense irregular obstacles."""

    #: ``step`` uses no randomness (``AutoReset`` may reuse its key for the reset).
    stochastic_step = False

    def __init__(
        self,
        height: int = 10,
        width: int = 10,
        window: int = 5,
        n_actions: int = 4,
        trail: bool = True,
    ):
        if window not in (3, 5):
            raise SceneConfigError(f"window must be 3 or 5, got {window}")
        if n_actions not in (4, 8):
            raise SceneConfigError(f"n_actions must be 4 or 8, got {n_actions}")
        validate_scene_config(height, width, 0.0, 1, height + width)
        self.height = int(height)
        self.width = int(width)
        self.window = int(window)
        self.n_actions = int(n_actions)
        # Path lengths (goal distances, ``shortest`` for SPL) count the env's own moves.
        self.diagonal = self.n_actions == 8
        self.r = self.window // 2
        self.trail = bool(trail)
        self.name = f"Mars-{height}x{width}"
        moves = MOVES[: self.n_actions]
        self._moves = jnp.asarray(moves)
        # Bit of the window that holds the cell each move enters.
        self._move_bit = jnp.asarray(
            (moves[:, 0] + self.r) * self.window + moves[:, 1] + self.r, jnp.uint32
        )
        self._bit_idx = jnp.arange(self.window * self.window, dtype=jnp.uint32)
        self._center_bit = jnp.uint32(self.r * self.window + self.r)
        # The trail lives in the rover's frame: a move by (dr, dc) shifts the flat bitmask by
        # dr * window + dc; ``_keep`` drops the bits that would wrap across a row edge.
        w = self.window
        shift = moves[:, 0] * w + moves[:, 1]
        keep = []
        for dr, dc in moves:
            m = 0
            for i in range(w):
                for j in range(w):
                    si, sj = i + dr, j + dc  # cell (i, j) after the move was (si, sj) before
                    if 0 <= si < w and 0 <= sj < w:
                        m |= 1 << (i * w + j)
            keep.append(m)
        self._shift = jnp.asarray(shift, jnp.int32)
        self._keep = jnp.asarray(np.array(keep, np.uint32))
        self._scale = jnp.asarray([height, width], jnp.float32)

    @property
    def moves(self) -> jax.Array:
        """int32 ``(n_actions, 2)``: (drow, dcol) of each action."""
        return self._moves

    # -- parameters -------------------------------------------------------------------
    @property
    def default_params(self) -> MarsParams:
        steps = self.height + self.width
        return MarsParams(
            min_goal_dist=max(1, min(steps // 4, self.height + self.width - 2)),
            max_goal_dist=steps,
            max_steps=steps,
        )

    def make_params(self, **overrides: Any) -> MarsParams:
        """Default params with ``overrides``, validated (raises ``SceneConfigError``)."""
        base = self.default_params
        typed = coerce_overrides(base, overrides, SceneConfigError, env=self)
        params = base.replace(**typed)
        self.validate(params)
        return params

    def validate(self, params: MarsParams) -> None:
        validate_scene_config(
            self.height,
            self.width,
            float(params.density),
            int(params.min_goal_dist),
            int(params.max_goal_dist),
            self.diagonal,
        )
        if int(params.max_steps) < 1:
            raise SceneConfigError(f"max_steps must be >= 1, got {params.max_steps}")

    # -- spaces -----------------------------------------------------------------------
    def observation_space(self, params: MarsParams) -> Dict:
        hi = np.array([self.height - 1, self.width - 1], np.float32)
        return Dict(
            {
                "observation": Box(0, 1, (self.obs_size,), jnp.uint8),
                "achieved_goal": Box(0.0, hi, (2,), jnp.float32),
                "desired_goal": Box(0.0, hi, (2,), jnp.float32),
            }
        )

    def action_space(self, params: MarsParams) -> Discrete:
        return Discrete(self.n_actions)

    def max_episode_steps(self, params: MarsParams) -> int:
        return int(params.max_steps)

    # -- scenes -----------------------------------------------------------------------
    def generate(self, key: jax.Array, params: MarsParams) -> SceneBank:
        """One procedural scene (unbatched ``SceneBank`` fields)."""
        obst, start, goal, plen = generate_scene(
            key,
            self.height,
            self.width,
            params.density,
            params.min_goal_dist,
            params.max_goal_dist,
            diagonal=self.diagonal,
        )
        return SceneBank(bits=window_bits(obst, self.window), start=start, goal=goal, shortest=plen)

    def make_bank(self, key: jax.Array, size: int, params: MarsParams, chunk: int = 4096):
        """Generate ``size`` scenes with ``params`` (procedurally, in chunks)."""
        gen = jax.jit(jax.vmap(self.generate, in_axes=(0, None)))
        params = params.replace(bank=None)
        parts = []
        for i, first in enumerate(range(0, size, chunk)):
            n = min(chunk, size - first)
            keys = jax.random.split(jax.random.fold_in(key, i), chunk)
            parts.append(jax.tree.map(lambda x, n=n: x[:n], gen(keys, params)))
        return jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)

    def check_hand_map(self, obstacles, cells) -> jax.Array:
        """bool ``(H, W)`` map, after checking its shape and that every ``(name, cell)``
        lies on the map and on a free cell (raises ``SceneConfigError`` naming it)."""
        obst = jnp.asarray(obstacles, bool)
        if obst.shape != (self.height, self.width):
            raise SceneConfigError(
                f"map shape {obst.shape} does not match the env's {(self.height, self.width)}"
            )
        for name, cell in cells:
            if not (0 <= int(cell[0]) < self.height and 0 <= int(cell[1]) < self.width):
                raise SceneConfigError(f"{name} {tuple(int(v) for v in cell)} is off the map")
            if bool(obst[cell[0], cell[1]]):
                raise SceneConfigError(f"{name} {tuple(int(v) for v in cell)} is an obstacle")
        return obst

    def state_from_map(self, obstacles, start, goal) -> MarsState:
        """The start state of a hand-made scene (bool ``(H, W)`` map, (row, col) cells)."""
        start = jnp.asarray(start, jnp.int32)
        goal = jnp.asarray(goal, jnp.int32)
        obst = self.check_hand_map(obstacles, [("start", start), ("goal", goal)])
        dist = bfs_distance(~obst, start, self.diagonal)
        return MarsState(
            bits=window_bits(obst, self.window),
            scene=jnp.int32(-1),
            pos=start,
            goal=goal,
            start=start,
            t=jnp.int32(0),
            trail=jnp.uint32(0),
            shortest=dist[goal[0], goal[1]],
        )

    # -- dynamics ---------------------------------------------------------------------
    def reset_env(self, key: jax.Array, params: MarsParams) -> tuple[dict, MarsState]:
        if params.bank is None:
            scene = self.generate(key, params)
            bits, i = scene.bits, jnp.int32(-1)
        else:
            # Only the index is kept: copying the map into the state on every auto-reset
            # would cost more than the step itself.
            i = jax.random.randint(key, (), 0, params.bank.shortest.shape[0])
            scene = jax.tree.map(lambda x: x[i], params.bank.replace(bits=None))
            bits = None
        state = MarsState(
            bits=bits,
            scene=i,
            pos=scene.start,
            goal=scene.goal,
            start=scene.start,
            t=jnp.int32(0),
            trail=jnp.uint32(0),
            shortest=scene.shortest,
        )
        return self.get_obs(state, params), state

    def _cell_bits(self, state: MarsState, params: MarsParams) -> jax.Array:
        if state.bits is not None:
            return state.bits[state.pos[0], state.pos[1]]
        return params.bank.bits[state.scene, state.pos[0], state.pos[1]]

    def _move(self, state, action: jax.Array, params):
        """The rover's move: ``(blocked, pos, trail)`` after ``action`` (no goal logic).

        Shared with the multi-goal env; a blocked move leaves the rover and trail as they are.
        """
        here = self._cell_bits(state, params)
        blocked = ((here >> self._move_bit[action]) & 1) == 1
        pos = jnp.where(blocked, state.pos, state.pos + self._moves[action])
        trail = state.trail
        if self.trail:
            marked = state.trail | (jnp.uint32(1) << self._center_bit)
            sh = self._shift[action]
            moved = jnp.where(
                sh >= 0,
                jnp.right_shift(marked, jnp.abs(sh).astype(jnp.uint32)),
                jnp.left_shift(marked, jnp.abs(sh).astype(jnp.uint32)),
            )
            trail = jnp.where(blocked, state.trail, moved & self._keep[action])
        return blocked, pos, trail

    def step_env(self, key: jax.Array, state: MarsState, action: jax.Array, params: MarsParams):
        blocked, pos, trail = self._move(state, action, params)
        success = jnp.logical_and(~blocked, jnp.all(pos == state.goal))
        t = state.t + 1
        terminated = jnp.logical_or(success, blocked)
        truncated = jnp.logical_and(~terminated, t >= params.max_steps)
        reward = jnp.where(
            success,
            params.reward_goal,
            jnp.where(blocked, params.reward_collision, params.reward_step),
        ).astype(jnp.float32)
        state = state.replace(pos=pos, t=t, trail=trail)
        info = {
            "is_success": success,
            "is_collision": blocked,
            "is_timeout": truncated,
            "reward_terms": {"sparse": reward},
        }
        return self.get_obs(state, params), state, reward, terminated, truncated, info

    @property
    def obs_size(self) -> int:
        """Length of ``observation``: occupancy window, then trail window (if any)."""
        return self.window * self.window * (2 if self.trail else 1)

    def get_obs(self, state: MarsState, params: MarsParams) -> dict:
        win = (self._cell_bits(state, params) >> self._bit_idx) & 1
        if self.trail:
            win = jnp.concatenate([win, (state.trail >> self._bit_idx) & 1])
        return {
            "observation": win.astype(jnp.uint8),
            "achieved_goal": state.pos.astype(jnp.float32),
            "desired_goal": state.goal.astype(jnp.float32),
        }

    def obstacles(self, state: MarsState, params: MarsParams) -> jax.Array:
        """bool ``(H, W)`` obstacle map of ``state``'s scene."""
        bits = state.bits if state.bits is not None else params.bank.bits[state.scene]
        return ((bits >> self._center_bit) & 1) == 1

    # -- goal interface (HER) ---------------------------------------------------------
    @property
    def goal_input_size(self) -> int:
        """Length of ``goal_input``: the windows, then the goal offset at two scales."""
        return self.obs_size + 4

    def goal_input(self, obs: dict) -> jax.Array:
        """The flat float32 network input ``[window, d / (H, W), clip(d, -r, r) / r]``,
        ``d = desired - achieved`` in cells, ``r`` the window radius (module docstring)."""
        d = obs["desired_goal"] - obs["achieved_goal"]
        near = jnp.clip(d, -self.r, self.r) / max(self.r, 1)
        win = obs["observation"].astype(jnp.float32)
        return jnp.concatenate([win, d / self._scale, near], axis=-1)

    def compute_reward(self, achieved_goal, desired_goal, collision=None, params=None):
        """Vectorised sparse reward for (achieved, desired) pairs, last axis = (row, col)."""
        params = self.default_params if params is None else params
        success = self.goal_reached(achieved_goal, desired_goal)
        r = jnp.where(success, self.reach_reward(params), params.reward_step)
        if collision is not None:
            r = jnp.where(jnp.asarray(collision), params.reward_collision, r)
        return r.astype(jnp.float32)

    def reach_reward(self, params):
        """``compute_reward``'s reward for reaching the goal: the episode's own goal reward."""
        return params.reward_goal

    def goal_reached(self, achieved_goal, desired_goal) -> jax.Array:
        return jnp.all(jnp.asarray(achieved_goal) == jnp.asarray(desired_goal), axis=-1)

    # -- rendering --------------------------------------------------------------------
    def render(self, state: MarsState, params: MarsParams | None = None) -> np.ndarray:
        return self.render_path(state, params, None)

    def render_path(self, state: MarsState, params: MarsParams | None, path) -> np.ndarray:
        """``render`` with the path so far drawn (list of (row, col))."""
        from rovernav.envs.mars.viewer import render_state

        params = self.default_params if params is None else params
        return render_state(self, state, np.asarray(self.obstacles(state, params)), path=path)
