"""H-DQN (Kulkarni et al. 2016) and GDH-DQN (Zhou et al. 2024), one implementation.

Two layers of DQN on the multi-goal Mars world (``envs/mars/multigoal.py``):

* The **high level** (meta-controller) picks a short-term goal among the *known position
  nodes*: each task goal not yet visited, and the egocentric lattice of the 8 cells at
  offsets ``(+-s, 0), (0, +-s), (+-s, +-s)`` (``s = waypoint_spacing``) that the rover's
  window shows to be free. The paper does not define its nodes; a mapless rover knows only
  the goals it was given and the cells it has seen, so these are the nodes (REFERENCE.md 1).
  Its input is the occupancy and trail windows plus, per goal slot, the goal's offset from
  the rover (scaled by the map size) and its visited flag. Invalid nodes are masked out of
  both the greedy choice and the bootstrap max. It learns from the extrinsic return of its
  option, an SMDP target ``R + gamma^tau max_a' Q(s', a')`` (tau = steps the option took).
* The **low level** (controller) is a goal-conditioned DQN with the input of DQN-HER
  (windows + subgoal offset) and an intrinsic reward: 0 on reaching its subgoal, -1 per
  step, the env's -50 on a collision. It has ``option_steps`` steps for a task goal and
  ``waypoint_steps`` for a lattice node; the option then ends and the high level chooses
  again (from the new cell: this is what breaks the loops a memoryless flat policy falls
  into). Reaching the subgoal or a collision is terminal for the low level; running out of
  steps is a truncation and bootstraps.

Each layer explores epsilon-greedily on its own linear schedule (as Kulkarni et al. anneal
controller and meta-controller apart): the low level's over ``lo_exploration_fraction`` of
the run, the high level's over ``exploration_fraction``.

The number of high-level invocations is not fixed: the episode runs until every goal is
visited, so it adapts to the number of goals (``n_goals`` of the env).

Variants:

* ``hdqn``: both layers learn from their own transitions only (the original H-DQN).
* ``gdh``: hindsight in both layers. The low level relabels its subgoal with cells it
  actually reached later in the same option (HER 'future', k = 4). The high level gets
  HAC-style *hindsight actions*: a transition's action becomes the node whose cell the
  option actually ended on (a goal slot before a lattice node), so it learns as if the
  low level had been asked for what it did; and with probability ``k / (k + 1)`` its goal
  set is relabelled with one cell the rover reached at the end of a later option of the
  same episode (goal slot 0 = that cell, the others marked visited), with reward and
  termination recomputed for it.

Layout as ``dqn.py``: ``make_train`` returns pure ``init``/``train_chunk`` that the driver
vmaps over seeds and jits once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import jax
import jax.numpy as jnp
import optax
from flax import struct

from rovernav.agents.common import replay
from rovernav.agents.common.config import (
    ChunkedBudget,
    ConfigError,
    check_ranges,
    check_replay,
    check_widths,
)
from rovernav.agents.common.episodes import curve_counts, episode_stats
from rovernav.agents.common.networks import MLP, clipped_adam
from rovernav.envs.wrappers import AutoReset, VmapEnv

#: Options of the high level that ``future`` relabelling looks ahead over.
HI_HORIZON = 16
#: Large negative for masked Q-values (finite so that 0 * it stays 0).
MASKED = -1e9


@dataclass(frozen=True)
class HDQNConfig(ChunkedBudget):
    """Hyperparameters of both layers; defaults are the paper's where it gives them."""

    variant: Literal["hdqn", "gdh"] = "gdh"
    """``hdqn``: H-DQN; ``gdh``: GDH-DQN (hindsight in both layers)."""
    total_steps: int = 300_000
    """Environment steps per seed (over all parallel envs)."""
    num_envs: int = 16
    """Parallel environment copies per seed."""
    buffer_size: int = 100_000
    """Replay capacity of each layer in transitions (paper: 100,000)."""
    hi_buffer_size: int = 0
    """Replay capacity of the high level in options (0: ``buffer_size``, the paper's
    100,000 for both layers).

    An option spans several env steps, so 100,000 options hold some 450,000 env steps of
    H-DQN's history on 20x20 (6,250 per env): the random options of its first chunks stay
    in the high level's replay for most of a run. Measured on Mars 20x20 with 3 goals,
    H-DQN, 2 seeds, greedy success on 1,000 fresh scenes (``rovernav train
    rovernav/Mars-20x20-MultiGoal-v0 h-dqn --seeds 2 --steps N --set ...``): 400k steps,
    default 12.8 %, ``hi_buffer_size=20000`` 33.6 %, ``buffer_size=20000`` (both layers)
    70.5 %; 200k steps with ``exploration_fraction=0.2``, ``hi_buffer_size=10000`` 0.3 %,
    ``buffer_size=20000`` 35.8 %. The low level's replay matters more, and its size is the
    paper's, so the default stays."""
    batch_size: int = 128
    """Minibatch size of each layer (paper: 128)."""
    lr: float = 1e-3
    """Adam learning rate of each layer (paper: 0.001)."""
    gamma: float = 0.98
    """Discount per environment step (paper: 0.98)."""
    eps_start: float = 1.0
    """Initial exploration rate of both layers (paper: 1)."""
    eps_end: float = 0.0
    """Final exploration rate (paper: 0)."""
    exploration_fraction: float = 0.5
    """Fraction of the run over which epsilon decays linearly."""
    lo_exploration_fraction: float = 0.05
    """Fraction of the run over which the low level's epsilon decays (``eps_start`` ->
    ``eps_end``); the high level keeps ``exploration_fraction``.

    Kulkarni et al. anneal the controller's exploration apart from the meta-controller's. A
    random low-level action near an obstacle ends the episode in a collision, so with both
    layers on the high level's schedule almost every early episode ended within a few steps
    (99 % collisions in the first 60k steps) and the high level rarely saw a goal visited.
    Measured on Mars 10x10 with 3 goals, 2 seeds, greedy success on 1,000 fresh scenes
    (``rovernav train rovernav/Mars-10x10-MultiGoal-v0 AGENT --seeds 2 --steps N --set
    lo_exploration_fraction=X``), X = 0.5 / 0.1 / 0.05 / 0.02 / 0: GDH-DQN after 200k steps
    87.3 / 89.3 / 88.7 / 88.7 / 91.0 %, after 300k - / 91.2 / 91.7 / 91.2 / 90.2 %; H-DQN
    after 200k 11.9 / 29.2 / 9.3 / 20.9 / 12.5 %, after 300k - / - / 85.3 / 89.4 / 88.3 %.
    On 20x20 (300k) GDH-DQN 79.3 % at 0.05 and 78.1 % at 0.02."""
    learning_starts: int = 2_000
    """Environment steps collected before the first gradient step."""
    gradient_steps: int = 2
    """Low-level gradient steps per vector step."""
    hi_gradient_steps: int = 1
    """High-level gradient steps per vector step."""
    target_update_interval: int = 250
    """Gradient steps between hard target-network copies (each layer)."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the low-level Q-network."""
    hi_hidden: tuple[int, ...] = (128, 128)
    """Hidden widths of the high-level Q-network."""
    compute_dtype: Literal["float32", "bfloat16"] = "float32"
    """Precision of both networks' hidden-layer products (``networks.MLP``): ``bfloat16``
    is mixed precision (float32 parameters, optimizer and Q-value heads)."""
    max_grad_norm: float = 10.0
    """Global gradient-norm clip."""
    her_k: int = 4
    """Relabelled samples per real one in each layer (paper: 4:1); ``gdh`` only."""
    lo_collision_scale: float = 1.0
    """The low level's intrinsic reward for a collision, as a multiple of the env's
    (``reward_collision``, -50); the high level always learns from the env's own.
    GDH-DQN uses 1.2 (-60), H-DQN 1.0.

    At gamma 0.98 and -1 a step, a low level that never reaches its subgoal is worth
    -1 / (1 - 0.98) = -50, the collision's own reward: where the controller is far from its
    subgoal or stuck, a collision costs nothing more than wandering, and a small error in
    the Q-values makes it the greedy move. At -60 it is strictly worse. Measured 2026-12-23
    (AMD EPYC; ``rovernav train rovernav/Mars-SIZE-MultiGoal-v0 AGENT --seeds 10 --steps N
    --set lo_collision_scale=X``, the study's budgets; collisions per training episode over
    the second half of the run, greedy on 1,000 fresh scenes), X = 1.0 / 1.2: GDH-DQN on
    20x30 collisions 0.07 / 0.00 % (4 / 0 seeds with any), highest 84.0 / 82.3, average
    42.0 / 40.4, greedy success 66.2 / 65.6 %, greedy collisions 0.22 / 0.07 %; on 20x20
    0.09 / 0.00 % (6 / 0 seeds), highest 88.1 / 88.0, greedy 74.9 / 74.0 %, greedy
    collisions 0.86 / 0.04 %; on 10x10 (300k) 0.38 / 0.32 %, highest 98.8 / 99.1, greedy
    90.9 / 90.9 %, greedy collisions 0.20 / 0.43 %. H-DQN, whose controller learns
    without hindsight, on 20x30: two of its 10 seeds fell to 27.1 and 4.6 % greedy success,
    highest 73.4 -> 64.4 %, so it keeps 1.0. 2.0 (-100) costs GDH-DQN success (20x30, 4
    seeds: greedy 65.3 -> 59.7 %)."""
    waypoints: bool = False
    """Offer the lattice nodes as short-term goals too (off: the task goals only).

    Measured on Mars 10x10 with 3 goals, 200k steps, 2 seeds, greedy success on 1,000 fresh
    scenes: GDH-DQN 70.8 % with the lattice vs 87.0 % without; H-DQN 4.9 % with it vs
    0.1 % without (the latter at a (H + W) / 2 budget; its controller, without hindsight,
    learns only short hops). So GDH-DQN uses the goals alone and H-DQN the lattice too.
    (H-DQN's best measured form was 10.6 %: lattice, (H + W) / 2, ``retry_failed``.)"""
    retry_failed: bool = False
    """Let the high level pick again the node whose option just ran out of steps (off: that
    node is masked for one choice, so a low level stuck in a loop is sent elsewhere)."""
    waypoint_spacing: int = 2
    """Offset (cells) of the lattice nodes; at most the window radius."""
    option_steps: int = 0
    """Low-level step budget for a task goal (0: H + W, the single-goal episode limit).
    GDH-DQN on 10x10: H + W 87.0 %, (H + W) // 2 85.1 %, 5 steps 61.1 %."""
    waypoint_steps: int = 8
    """Low-level step budget for a lattice node (H-DQN; GDH-DQN offers none). At the
    default spacing of 2 a diagonal node is 4 moves away, so 8 is twice the longest hop:
    room for the low level to go around an obstacle cell on the way (it does not follow
    ``waypoint_spacing``; set both).

    Measured (H-DQN, the study's budgets: 300k steps on 10x10, 200k on 20x20 and 20x30;
    ``rovernav train rovernav/Mars-SIZE-MultiGoal-v0 h-dqn --seeds 10 --steps N --set
    waypoint_steps=X``, AMD EPYC, 2026-12-22), X = 6 (``reproduce gdh-dqn``'s run
    ``results/s32/gdh7``) / 8: highest training success 98.5 / 98.9, 81.3 / 81.8 and
    70.7 / 75.9 %; average 73.1 / 73.8, 35.4 / 34.4, 19.2 / 23.5 %; greedy success 92.8 /
    92.5, 67.8 / 66.9, 55.5 / 58.3 %. On 20x30 with 2 seeds, X = 4 / 6 / 8: highest
    76.5 / 67.5 / 79.0 %, greedy 62.6 / 55.1 / 63.8 %."""
    chunk_steps: int = 20_000
    """Environment steps per jitted chunk (one progress tick, metrics row, checkpoint)."""
    scene_bank: int = 16_384
    """Training scenes pre-generated per run (0: generate at every reset)."""

    def validate(self) -> None:
        check_ranges(
            self,
            positive=(
                "total_steps",
                "num_envs",
                "buffer_size",
                "batch_size",
                "target_update_interval",
                "chunk_steps",
                "waypoint_spacing",
                "waypoint_steps",
                "lr",
                "lo_collision_scale",
            ),
            nonnegative=(
                "gradient_steps",
                "hi_gradient_steps",
                "her_k",
                "hi_buffer_size",
                "scene_bank",
                "option_steps",
                "learning_starts",
            ),
            unit=("eps_start", "eps_end", "exploration_fraction", "lo_exploration_fraction"),
            discount=("gamma",),
        )
        check_replay(self)
        check_widths(self, "hidden", "hi_hidden")

    @property
    def steps_per_block(self) -> int:
        return self.num_envs


AGENTS = {
    "h-dqn": HDQNConfig(variant="hdqn", waypoints=True),
    "gdh-dqn": HDQNConfig(variant="gdh", lo_collision_scale=1.2),
}


@struct.dataclass
class Learner:
    params: Any  # online Q-network parameters
    target: Any  # target Q-network parameters
    opt_state: Any  # optax state
    updates: jax.Array  # int32 (): gradient steps done


@struct.dataclass
class HiReplay:
    """Per-copy time-ordered ring of options: column ``c`` holds copy ``c``'s options in
    the order they ended, so 'future' relabelling can look down the column."""

    data: Any  # pytree, leaves (capacity, num_envs, ...)
    head: jax.Array  # int32 (num_envs,): next row to write per column
    size: jax.Array  # int32 (num_envs,): rows written per column, at most capacity


@struct.dataclass
class Options:
    """The running option of every env copy."""

    action: jax.Array  # int32 (n,): high-level action (node index) of the running option
    sub: jax.Array  # int32 (n, 2): its subgoal cell
    left: jax.Array  # int32 (n,): low-level steps left
    tau: jax.Array  # int32 (n,): steps taken so far
    ret: jax.Array  # float32 (n,): discounted extrinsic return so far
    start_obs: Any  # obs dict (n, ...) where the option began
    need_new: jax.Array  # bool (n,): the high level must choose before the next step
    failed: jax.Array  # int32 (n,): node whose option just ran out of steps, -1 if none


@struct.dataclass
class HDQNState:
    lo: Learner  # controller
    hi: Learner  # meta-controller
    lo_buffer: replay.ReplayState  # low-level transitions, (capacity_t, num_envs, ...)
    hi_buffer: HiReplay  # option transitions
    opt: Options  # running options
    env_state: Any  # batched env state (num_envs,)
    obs: Any  # batched observation (num_envs, ...)
    ep_len: jax.Array  # int32 (num_envs,)
    key: jax.Array  # PRNG key
    block: jax.Array  # int32 (): vector steps done

    @property
    def params(self) -> dict:
        """Both layers' online parameters: what evaluation and the policy need."""
        return {"lo": self.lo.params, "hi": self.hi.params}


class HDQN:
    """Built by ``make_train``; holds the pure functions of one configured run."""

    def __init__(self, config: HDQNConfig, env, env_params):
        config.validate()
        if not hasattr(env, "n_goals"):
            raise ConfigError(
                f"{config.variant} needs a multi-goal Mars env (e.g. "
                "rovernav/Mars-10x10-MultiGoal-v0)"
            )
        if config.variant == "gdh" and getattr(env, "custom_reward", False):
            # The high level's relabelled options get returns rebuilt from the env's reward
            # parameters, not the custom reward.
            raise ConfigError(
                "gdh-dqn recomputes the env's own rewards for relabelled options, so it does "
                "not take a custom reward (--reward); h-dqn does (its high level learns from it)"
            )
        if config.waypoint_spacing > env.r:
            raise ConfigError(
                f"waypoint_spacing {config.waypoint_spacing} exceeds the window radius {env.r}"
            )
        self.cfg = config
        self.env = env
        self.env_params = env_params
        # The low level's rewards: the env's, with its collision scaled (lo_collision_scale).
        self.lo_params = env_params.replace(
            reward_collision=env_params.reward_collision * config.lo_collision_scale
        )
        self.k_goals = env.n_goals
        s = config.waypoint_spacing
        offs = [(-s, 0), (0, s), (s, 0), (0, -s), (-s, s), (s, s), (s, -s), (-s, -s)]
        offs = offs if config.waypoints else []
        self.offsets = jnp.asarray(offs, jnp.int32).reshape(-1, 2)
        w, r = env.window, env.r
        self.offset_bits = jnp.asarray([(dr + r) * w + dc + r for dr, dc in offs], jnp.int32)
        self.n_hi = self.k_goals + len(offs)
        self.n_lo = env.action_space(env_params).n
        self.lo_net = MLP(tuple(config.hidden), self.n_lo, config.compute_dtype)
        self.hi_net = MLP(tuple(config.hi_hidden), self.n_hi, config.compute_dtype)
        self.tx = clipped_adam(config.lr, config.max_grad_norm)
        self.venv = VmapEnv(AutoReset(env), config.num_envs)
        self.goal_steps = config.option_steps or (env.height + env.width)
        self.lo_horizon = max(self.goal_steps, config.waypoint_steps)
        self.capacity_t = max(2, config.buffer_size // config.num_envs)
        hi_size = config.hi_buffer_size or config.buffer_size
        self.hi_capacity = max(2, hi_size // config.num_envs)
        total = config.num_chunks * config.blocks_per_chunk
        self.eps = optax.linear_schedule(
            config.eps_start, config.eps_end, max(1, int(config.exploration_fraction * total))
        )
        self.lo_eps = optax.linear_schedule(
            config.eps_start, config.eps_end, max(1, int(config.lo_exploration_fraction * total))
        )
        self.learn_after = config.learn_after_blocks
        self._scale = jnp.asarray([env.height, env.width], jnp.float32)

    # -- nodes and inputs -----------------------------------------------------------
    def nodes(self, obs) -> tuple[jax.Array, jax.Array]:
        """int32 ``(..., n_hi, 2)`` node cells and bool ``(..., n_hi)`` validity.

        Goal slots first (valid while unvisited), then the lattice nodes (valid when the
        window shows them free; out-of-map cells show as obstacles)."""
        pos = obs["achieved_goal"].astype(jnp.int32)
        goals = obs["goals"].astype(jnp.int32)
        way = pos[..., None, :] + self.offsets
        occ = jnp.take(obs["observation"], self.offset_bits, axis=-1)
        cells = jnp.concatenate([goals, way], axis=-2)
        valid = jnp.concatenate([obs["visited"] == 0, occ == 0], axis=-1)
        return cells, valid

    def hi_input(self, obs) -> jax.Array:
        rel = (obs["goals"] - obs["achieved_goal"][..., None, :]) / self._scale
        per_goal = jnp.concatenate([rel, obs["visited"][..., None].astype(jnp.float32)], -1)
        flat = per_goal.reshape(*per_goal.shape[:-2], -1)
        return jnp.concatenate([obs["observation"].astype(jnp.float32), flat], axis=-1)

    def lo_obs(self, obs, sub) -> dict:
        """The low level's goal dict: the subgoal as ``desired_goal``."""
        return {
            "observation": obs["observation"],
            "achieved_goal": obs["achieved_goal"],
            "desired_goal": sub.astype(jnp.float32),
        }

    def lo_q(self, params, lo_obs):
        return self.lo_net.apply(params, self.env.goal_input(lo_obs))

    def hi_q(self, params, obs, valid):
        return jnp.where(valid, self.hi_net.apply(params, self.hi_input(obs)), MASKED)

    def budget(self, action) -> jax.Array:
        return jnp.where(action < self.k_goals, self.goal_steps, self.cfg.waypoint_steps)

    # -- init -----------------------------------------------------------------------
    def _learner(self, net, key, x) -> Learner:
        params = net.init(key, x)
        return Learner(params, params, self.tx.init(params), jnp.int32(0))

    def init(self, key: jax.Array) -> HDQNState:
        k_lo, k_hi, k_env, k_state = jax.random.split(key, 4)
        n = self.cfg.num_envs
        obs, env_state = self.venv.reset(k_env, self.env_params)
        one = jax.tree.map(lambda x: x[0], obs)
        zi, zf, zb = jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.float32), jnp.zeros(n, bool)
        lo_obs = self.lo_obs(obs, obs["achieved_goal"].astype(jnp.int32))
        lo_example = {
            "obs": lo_obs,
            "action": zi,
            "terminated": zb,
            "done": zb,
            "collision": zb,
            "next_obs": lo_obs,
        }
        hi_example = self._hi_transition(obs, zi, zf, zi, obs, zb, zb, zb)
        hi_data = jax.tree.map(
            lambda x: jnp.zeros((self.hi_capacity, *x.shape), x.dtype), hi_example
        )
        opts = Options(
            action=zi,
            sub=obs["achieved_goal"].astype(jnp.int32),
            left=zi,
            tau=zi,
            ret=zf,
            start_obs=obs,
            need_new=jnp.ones(n, bool),
            failed=jnp.full(n, -1, jnp.int32),
        )
        return HDQNState(
            lo=self._learner(
                self.lo_net, k_lo, self.env.goal_input(self.lo_obs(one, one["achieved_goal"]))
            ),
            hi=self._learner(self.hi_net, k_hi, self.hi_input(one)),
            lo_buffer=replay.init(lo_example, self.capacity_t),
            hi_buffer=HiReplay(hi_data, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32)),
            opt=opts,
            env_state=env_state,
            obs=obs,
            ep_len=zi,
            key=k_state,
            block=jnp.int32(0),
        )

    @staticmethod
    def _hi_transition(obs, action, ret, tau, next_obs, terminated, collision, ep_done):
        return {
            "obs": obs,
            "action": action,
            "ret": ret,
            "tau": tau,
            "next_obs": next_obs,
            "terminated": terminated,
            "collision": collision,
            "done": ep_done,
        }

    # -- acting ---------------------------------------------------------------------
    def mask_failed(self, valid, failed):
        """Drop the node that just failed, unless it is the only valid one."""
        if self.cfg.retry_failed:
            return valid
        drop = jnp.arange(self.n_hi) == failed[..., None]
        masked = valid & ~drop
        return jnp.where(masked.any(-1, keepdims=True), masked, valid)

    def _choose(self, params, obs, key, eps, failed):
        """Epsilon-greedy node choice among the valid nodes, per copy."""
        cells, valid = self.nodes(obs)
        valid = self.mask_failed(valid, failed)
        q = self.hi_q(params, obs, valid)
        greedy = jnp.argmax(q, axis=-1)
        k1, k2 = jax.random.split(key)
        g = jax.random.gumbel(k1, valid.shape)
        rand = jnp.argmax(jnp.where(valid, g, -jnp.inf), axis=-1)
        explore = jax.random.uniform(k2, greedy.shape) < eps
        a = jnp.where(explore, rand, greedy).astype(jnp.int32)
        sub = jnp.take_along_axis(cells, a[..., None, None], axis=-2)[..., 0, :]
        return a, sub

    def _env_step(self, ts: HDQNState, eps, lo_eps):
        cfg = self.cfg
        n = cfg.num_envs
        key, k_hi, k_act, k_rand, k_env = jax.random.split(ts.key, 5)
        o = ts.opt
        # 1. New options where the last one ended.
        a_new, sub_new = self._choose(ts.hi.params, ts.obs, k_hi, eps, o.failed)
        nn_ = o.need_new
        keep = lambda new, old: jax.tree.map(
            lambda a, b: jnp.where(nn_.reshape(-1, *([1] * (a.ndim - 1))), a, b), new, old
        )
        o = Options(
            action=jnp.where(nn_, a_new, o.action),
            sub=jnp.where(nn_[:, None], sub_new, o.sub),
            left=jnp.where(nn_, self.budget(a_new), o.left),
            tau=jnp.where(nn_, 0, o.tau),
            ret=jnp.where(nn_, 0.0, o.ret),
            start_obs=keep(ts.obs, o.start_obs),
            need_new=jnp.zeros(n, bool),
            failed=o.failed,
        )
        # 2. Low-level action.
        lo_obs = self.lo_obs(ts.obs, o.sub)
        greedy = jnp.argmax(self.lo_q(ts.lo.params, lo_obs), axis=-1).astype(jnp.int32)
        rand = jax.random.randint(k_rand, (n,), 0, self.n_lo)
        action = jnp.where(jax.random.uniform(k_act, (n,)) < lo_eps, rand, greedy)
        # 3. Env step.
        obs, env_state, reward, term, trunc, info = self.venv.step(
            k_env, ts.env_state, action, self.env_params
        )
        done = term | trunc
        final = info["final_obs"]
        collision = info["is_collision"]
        reached = jnp.all(final["achieved_goal"].astype(jnp.int32) == o.sub, -1) & ~collision
        left = o.left - 1
        opt_end = reached | (left <= 0) | done
        lo_next = self.lo_obs(final, o.sub)
        lo_tr = {
            "obs": lo_obs,
            "action": action,
            "terminated": reached | collision,
            "done": opt_end,
            "collision": collision,
            "next_obs": lo_next,
        }
        # 4. Option bookkeeping; finished options go to the high-level replay.
        ret = o.ret + (cfg.gamma ** o.tau.astype(jnp.float32)) * reward
        tau = o.tau + 1
        hi_tr = self._hi_transition(o.start_obs, o.action, ret, tau, final, term, collision, done)
        hi_buf = self._hi_add(ts.hi_buffer, hi_tr, opt_end)
        ran_out = opt_end & ~reached & ~done
        failed = jnp.where(ran_out, o.action, jnp.where(opt_end, -1, o.failed))
        o = o.replace(left=left, tau=tau, ret=ret, need_new=opt_end, failed=failed)
        ep_len = ts.ep_len + 1
        stats = episode_stats(done, trunc, info["is_success"], collision, ep_len)
        stats["options"] = opt_end.sum()
        ts = ts.replace(
            lo_buffer=replay.add(ts.lo_buffer, lo_tr),
            hi_buffer=hi_buf,
            opt=o,
            env_state=env_state,
            obs=obs,
            ep_len=jnp.where(done, 0, ep_len),
            key=key,
        )
        return ts, stats

    def _hi_add(self, buf: HiReplay, tr, mask) -> HiReplay:
        cols = jnp.arange(mask.shape[0])
        rows = buf.head

        def write(d, x):
            old = d[rows, cols]
            m = mask.reshape(-1, *([1] * (x.ndim - 1)))
            return d.at[rows, cols].set(jnp.where(m, x, old))

        data = jax.tree.map(write, buf.data, tr)
        head = jnp.where(mask, (buf.head + 1) % self.hi_capacity, buf.head)
        size = jnp.where(mask, jnp.minimum(buf.size + 1, self.hi_capacity), buf.size)
        return HiReplay(data, head, size)

    # -- learning -------------------------------------------------------------------
    def _step_learner(self, learner: Learner, loss_fn, batch):
        loss, grads = jax.value_and_grad(loss_fn)(learner.params, learner.target, *batch)
        upd, opt_state = self.tx.update(grads, learner.opt_state, learner.params)
        params = optax.apply_updates(learner.params, upd)
        updates = learner.updates + 1
        sync = updates % self.cfg.target_update_interval == 0
        target = jax.tree.map(lambda t, p: jnp.where(sync, p, t), learner.target, params)
        return Learner(params, target, opt_state, updates), loss

    def lo_batch(self, buf: replay.ReplayState, key):
        """Low-level minibatch; ``gdh`` relabels subgoals with HER 'future' over options."""
        cfg = self.cfg
        k_idx, k_her = jax.random.split(key)
        rows, cols = replay.sample_indices(buf, k_idx, cfg.batch_size)
        b = replay.gather(buf, rows, cols)
        obs, nobs = b["obs"], b["next_obs"]
        g = obs["desired_goal"]
        if cfg.variant == "gdh" and cfg.her_k > 0:
            goals, relabel = replay.her_goals(
                buf, k_her, rows, cols, self.lo_horizon, cfg.her_k / (cfg.her_k + 1)
            )
            g = jnp.where(relabel[:, None], goals, g)
        obs = {**obs, "desired_goal": g}
        nobs = {**nobs, "desired_goal": g}
        reached = self.env.goal_reached(nobs["achieved_goal"], g) & ~b["collision"]
        reward = self.env.compute_reward(nobs["achieved_goal"], g, b["collision"], self.lo_params)
        return obs, b["action"], reward, reached | b["collision"], nobs

    def lo_loss(self, params, target, obs, action, reward, term, nobs):
        q_next = self.lo_q(target, nobs).max(axis=-1)
        y = reward + self.cfg.gamma * (1.0 - term.astype(jnp.float32)) * q_next
        q = jnp.take_along_axis(self.lo_q(params, obs), action[:, None], axis=-1)[:, 0]
        return optax.huber_loss(q, jax.lax.stop_gradient(y)).mean()

    def hi_sample(self, buf: HiReplay, key):
        """Indices ``(rows, cols)`` uniform over every stored option: a column with
        probability proportional to its options (never an empty one while any column has
        one), then a row of it uniformly."""
        k1, k2 = jax.random.split(key)
        b = self.cfg.batch_size
        filled = buf.size > 0
        logits = jnp.where(filled, jnp.log(jnp.maximum(buf.size, 1).astype(jnp.float32)), -jnp.inf)
        logits = jnp.where(filled.any(), logits, 0.0)
        cols = jax.random.categorical(k1, logits, shape=(b,))
        size = jnp.maximum(buf.size[cols], 1)
        oldest = (buf.head[cols] - buf.size[cols]) % self.hi_capacity
        rel = jnp.floor(jax.random.uniform(k2, (b,)) * size).astype(jnp.int32)
        return (oldest + rel) % self.hi_capacity, cols

    def hi_future_cells(self, buf: HiReplay, key, rows, cols):
        """End cell of a uniformly chosen option at or after each sample, same episode."""
        cap = self.hi_capacity
        head, size = buf.head[cols], buf.size[cols]  # this buffer keeps one per column
        _, end = replay.episode_window(buf.data["done"], rows, cols, head, size, HI_HORIZON)
        off = jnp.floor(jax.random.uniform(key, rows.shape) * (end + 1)).astype(jnp.int32)
        ach = buf.data["next_obs"]["achieved_goal"]
        return replay.take(ach, (rows + off) % cap, cols)

    def relabel_hi(self, b, cell, relabel, action):
        """The option transitions ``b`` with their goal set replaced where ``relabel``.

        ``cell`` is the end cell of this option or of a later one in the same episode;
        ``action`` the hindsight action on the stored goal set (``hindsight_action``).
        Returns ``obs, ret, term, nobs, action``: reward and termination recomputed (-1
        per step, the env's ``reward_goal``, +10 by default, on the step that visits a
        goal, -50 on a collision) and the action re-indexed where the relabelled goal set
        moves it.

        * The option ended on ``cell`` (or its action is a lattice node): the goal set is
          ``cell`` alone (slot 0; the other slots visited), reached if it ended there.
        * Otherwise the option's action indexes goal slot ``i``, whose cell ``x`` it went
          for: the goal set becomes ``{x, cell}``, ``x`` kept in slot ``i`` (visited at
          the end iff the option ended on it) and ``cell`` in slot 0 (slot 1 when
          ``i = 0``), so the transition is one of a task the rover did carry out: visit
          ``x`` now and ``cell`` later (not terminal unless it collided). With one goal
          slot there is no room for both and the goal set stays as stored. Putting
          ``cell`` in every slot instead would leave the action on a slot that now means
          ``cell`` (a wrong label) or on a masked slot (a wasted sample): 9 % and 21 % of
          high-level samples in episodes of three options.
        """
        cfg = self.cfg
        k = self.k_goals
        obs, nobs = b["obs"], b["next_obs"]
        end = nobs["achieved_goal"]
        slot = jnp.clip(action, 0, k - 1)
        x = jnp.take_along_axis(obs["goals"], slot[:, None, None], axis=1)[:, 0]
        ended_on_cell = jnp.all(end == cell, -1)
        pair = (action < k) & ~ended_on_cell
        if k < 2:
            relabel = relabel & ~pair
            pair = jnp.zeros_like(pair)
        other = jnp.where(slot == 0, 1, 0)
        ids = jnp.arange(k)[None, :]
        in_x = pair[:, None] & (ids == slot[:, None])
        in_cell = jnp.where(pair[:, None], ids == other[:, None], ids == 0)
        reached_x = jnp.all(end == x, -1) & ~b["collision"]
        reached = jnp.where(pair, reached_x, ended_on_cell & ~b["collision"])
        goals = jnp.where(in_x[..., None], x[:, None, :], cell[:, None, :])
        goals = jnp.broadcast_to(goals, obs["goals"].shape)
        vis0 = jnp.where(in_x | in_cell, 0, 1).astype(jnp.uint8)
        vis1 = jnp.where(in_x, reached[:, None], vis0).astype(jnp.uint8)
        vis1 = jnp.where(~pair[:, None] & in_cell, reached[:, None], vis1).astype(jnp.uint8)
        m = relabel[:, None]
        m3 = relabel[:, None, None]
        obs = {
            **obs,
            "goals": jnp.where(m3, goals, obs["goals"]),
            "visited": jnp.where(m, vis0, obs["visited"]),
        }
        nobs = {
            **nobs,
            "goals": jnp.where(m3, goals, nobs["goals"]),
            "visited": jnp.where(m, vis1, nobs["visited"]),
        }
        tau = b["tau"].astype(jnp.float32)
        p = self.env_params
        last = cfg.gamma ** (tau - 1.0)
        steps = jnp.where(cfg.gamma < 1.0, (1.0 - cfg.gamma**tau) / (1.0 - cfg.gamma + 1e-12), tau)
        ret = p.reward_step * steps
        ret = ret + jnp.where(reached, last * (p.reward_goal - p.reward_step), 0.0)
        ret = ret + jnp.where(b["collision"], last * (p.reward_collision - p.reward_step), 0.0)
        ret = jnp.where(relabel, ret, b["ret"])
        done = b["collision"] | (reached & ~pair)
        term = jnp.where(relabel, done, b["terminated"])
        moved = self.hindsight_action(obs, action, end)
        action = jnp.where(relabel & ~pair, moved, action).astype(jnp.int32)
        return obs, ret, term, nobs, action

    def hindsight_action(self, obs, action, end_cell):
        """The node the option actually ended on (first goal slot, then lattice node), or
        the chosen action where it ended on none."""
        cells, valid = self.nodes(obs)
        match = jnp.all(cells == end_cell[:, None, :].astype(jnp.int32), -1) & valid
        return jnp.where(match.any(-1), jnp.argmax(match, -1), action).astype(jnp.int32)

    def hi_batch(self, buf: HiReplay, key):
        cfg = self.cfg
        k_idx, k_fut, k_mask = jax.random.split(key, 3)
        rows, cols = self.hi_sample(buf, k_idx)
        b = jax.tree.map(lambda d: replay.take(d, rows, cols), buf.data)
        obs, nobs, ret, term, action = (
            b["obs"],
            b["next_obs"],
            b["ret"],
            b["terminated"],
            b["action"],
        )
        if cfg.variant == "gdh":
            action = self.hindsight_action(obs, action, nobs["achieved_goal"])
            if cfg.her_k > 0:
                cell = self.hi_future_cells(buf, k_fut, rows, cols)
                relabel = jax.random.uniform(k_mask, rows.shape) < cfg.her_k / (cfg.her_k + 1)
                obs, ret, term, nobs, action = self.relabel_hi(b, cell, relabel, action)
        disc = cfg.gamma ** b["tau"].astype(jnp.float32)
        return obs, action, ret, disc, term, nobs

    def hi_loss(self, params, target, obs, action, ret, disc, term, nobs):
        _, valid_next = self.nodes(nobs)
        q_next = self.hi_q(target, nobs, valid_next).max(axis=-1)
        q_next = jnp.where(term | ~valid_next.any(-1), 0.0, q_next)
        y = ret + disc * q_next
        q = jnp.take_along_axis(
            self.hi_net.apply(params, self.hi_input(obs)), action[:, None], axis=-1
        )[:, 0]
        return optax.huber_loss(q, jax.lax.stop_gradient(y)).mean()

    def _block(self, ts: HDQNState, _):
        cfg = self.cfg
        eps = self.eps(ts.block)
        ts, stats = self._env_step(ts, eps, self.lo_eps(ts.block))
        learn = ts.block >= self.learn_after
        key, k_lo, k_hi = jax.random.split(ts.key, 3)

        def lo_step(learner, k):
            new, loss = self._step_learner(learner, self.lo_loss, self.lo_batch(ts.lo_buffer, k))
            return jax.tree.map(lambda a, b: jnp.where(learn, a, b), new, learner), loss

        def hi_step(learner, k):
            new, loss = self._step_learner(learner, self.hi_loss, self.hi_batch(ts.hi_buffer, k))
            return jax.tree.map(lambda a, b: jnp.where(learn, a, b), new, learner), loss

        lo, hi = ts.lo, ts.hi
        lo_loss = hi_loss = jnp.float32(jnp.nan)
        if cfg.gradient_steps:
            lo, losses = jax.lax.scan(lo_step, lo, jax.random.split(k_lo, cfg.gradient_steps))
            lo_loss = jnp.where(learn, losses.mean(), jnp.nan)
        if cfg.hi_gradient_steps:
            hi, losses = jax.lax.scan(hi_step, hi, jax.random.split(k_hi, cfg.hi_gradient_steps))
            hi_loss = jnp.where(learn, losses.mean(), jnp.nan)
        stats["loss"] = lo_loss
        stats["hi_loss"] = hi_loss
        stats["epsilon"] = eps
        return ts.replace(lo=lo, hi=hi, key=key, block=ts.block + 1), stats

    def train_chunk(self, ts: HDQNState):
        ts, stats = jax.lax.scan(self._block, ts, None, self.cfg.blocks_per_chunk)
        out = {k: v.sum() for k, v in stats.items() if k not in ("loss", "hi_loss", "epsilon")}
        out["loss"] = jnp.nanmean(stats["loss"])
        out["hi_loss"] = jnp.nanmean(stats["hi_loss"])
        out["epsilon"] = stats["epsilon"][-1]
        out["env_steps"] = (ts.block * self.cfg.num_envs).astype(jnp.int32)
        out["curve"] = curve_counts(stats)
        return ts, out

    # -- the learned policy through the common contract ------------------------------
    def policy(self):
        from rovernav.evaluation.policy import Policy

        def init(key, params):
            return {
                "params": params,
                "sub": jnp.zeros(2, jnp.int32),
                "left": jnp.int32(0),
                "action": jnp.int32(-1),
            }

        def act(carry, obs, env_state, key):
            params = carry["params"]
            pos = obs["achieved_goal"].astype(jnp.int32)
            reached = jnp.all(pos == carry["sub"])
            new = (carry["left"] <= 0) | reached
            failed = jnp.where(reached, -1, carry["action"])
            cells, valid = self.nodes(obs)
            valid = self.mask_failed(valid, failed)
            a = jnp.argmax(self.hi_q(params["hi"], obs, valid)).astype(jnp.int32)
            a = jnp.where(new, a, carry["action"])
            sub = jnp.where(new, cells[a], carry["sub"])
            left = jnp.where(new, self.budget(a), carry["left"])
            q = self.lo_q(params["lo"], self.lo_obs(obs, sub))
            action = jnp.argmax(q).astype(jnp.int32)
            return action, {"params": params, "sub": sub, "left": left - 1, "action": a}

        return Policy(name=self.cfg.variant, init=init, act=act)


def make_train(config: HDQNConfig, env, env_params) -> HDQN:
    """The configured two-layer learner; ``.init``/``.train_chunk`` are pure, vmappable."""
    return HDQN(config, env, env_params)


__all__ = ["AGENTS", "HDQN", "HDQNConfig", "HDQNState", "make_train"]
