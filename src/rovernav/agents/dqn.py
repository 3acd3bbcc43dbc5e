"""DQN, DQN-SHAPE and DQN-HER (Zhou et al. 2024's single-goal baselines), in one file.

* DQN: online and target Q-networks, Huber TD loss, Adam, epsilon-greedy with a linear
  schedule 1 -> 0 (the paper's "exploration factor 1 to 0"), optional double-DQN targets.
  Termination (goal, collision) cuts the bootstrap; truncation (time limit) does not.
* DQN-SHAPE: the same learner on the potential-shaped reward
  ``r + gamma * phi(s') - phi(s)`` with ``phi = -shaping_scale * |goal - rover|_1``
  (Ng et al. 1999). phi is taken at the real next state, also after a collision: zeroing
  it at terminals would pay a collision ``+phi(s)`` and teach crashing far from the goal.
* DQN-HER: the same learner with hindsight relabelling, HER's 'future' strategy with
  ``her_k = 4`` relabelled per real sample (the paper's 4:1); reward *and* termination are
  recomputed for the new goal (a relabelled goal reached ends the episode there).

Layout follows PureJaxRL: ``make_train`` returns a pure ``init(key)`` and
``train_chunk(state) -> (state, metrics)`` (``lax.scan`` inside) that the driver vmaps over
seeds and jits once.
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
    held_env,
)
from rovernav.agents.common.episodes import curve_counts, episode_stats
from rovernav.agents.common.mirror import config_mirror, mirrored_apply
from rovernav.agents.common.networks import MLP, clipped_adam
from rovernav.envs.core import Dict, Discrete
from rovernav.envs.wrappers import AutoReset, VmapEnv


@dataclass(frozen=True)
class DQNConfig(ChunkedBudget):
    """DQN-family hyperparameters; defaults are the paper's where it gives them."""

    variant: Literal["dqn", "shape", "her"] = "dqn"
    """Which learner: plain DQN, DQN-SHAPE (potential shaping) or DQN-HER."""
    total_steps: int = 200_000
    """Environment steps per seed (over all parallel envs)."""
    num_envs: int = 16
    """Parallel environment copies per seed."""
    buffer_size: int = 100_000
    """Replay capacity in transitions (paper: 100,000)."""
    batch_size: int = 128
    """Minibatch size (paper: 128)."""
    lr: float = 1e-3
    """Adam learning rate (paper: 0.001)."""
    gamma: float = 0.98
    """Discount (paper: 0.98)."""
    eps_start: float = 1.0
    """Initial exploration rate (paper: 1)."""
    eps_end: float = 0.0
    """Final exploration rate (paper: 0)."""
    exploration_fraction: float = 0.5
    """Fraction of the run over which epsilon decays linearly."""
    learning_starts: int = 2_000
    """Environment steps collected before the first gradient step."""
    train_freq: int = 1
    """Vector steps (each ``num_envs`` env steps) between blocks of gradient steps."""
    gradient_steps: int = 2
    """Gradient steps per block."""
    target_update_interval: int = 250
    """Gradient steps between hard target-network copies."""
    double_dqn: bool = False
    """Use double-DQN targets (online argmax, target value)."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of the Q-network MLP."""
    compute_dtype: Literal["float32", "bfloat16"] = "float32"
    """Precision of the hidden layers' matrix products (``networks.MLP``): ``bfloat16`` is
    mixed precision (float32 parameters, optimizer and Q-value head)."""
    max_grad_norm: float = 10.0
    """Global gradient-norm clip."""
    mirror: bool = False
    """Make the Q-network symmetric under the env's reflection (``Env.mirror``;
    ``agents/common/mirror.py``): ``Q(s, .)`` averaged with the mirror image's Q-values,
    mirrored actions swapped. Needs a mirror-symmetric env (the Khepera envs without
    obstacles or with a symmetric layout)."""
    mirror_gate: bool = False
    """With ``mirror``: claim the symmetry only where the range sensors sense nothing
    (``Env.mirror_unsensed``; the plain network elsewhere), which an asymmetric obstacle
    layout accepts."""
    her_k: float = 4.0
    """HER relabelled samples per real one (paper's 4:1; a fraction k / (k + 1) of each
    batch gets a 'future' goal, so 0.5 relabels a third); only for variant 'her'."""
    shaping_scale: float = 1.0
    """Potential scale per cell of L1 goal distance; only for variant 'shape'."""
    chunk_steps: int = 20_000
    """Environment steps per jitted chunk (one progress tick, metrics row, checkpoint)."""
    scene_bank: int = 32_768
    """Training scenes pre-generated per run (0: generate at every reset)."""
    n_step: int = 1
    """Stored transitions of reward summed before the target bootstraps (``replay.n_step``,
    as DDPG's): ``y = r_t + ... + g^(n-1) r_{t+n-1} + g^n max_a Q'(s_{t+n}, a)``, cut
    short at the episode's end or the newest transition stored (a termination drops the
    bootstrap, a time limit keeps it); with ``action_repeat`` the steps are decisions and
    ``g = gamma ** action_repeat``. Uncorrected for the exploration in the later steps (as
    Rainbow). 1 is DQN's one-step target; only for variant 'dqn' (HER's relabelled goals
    and the shaping potentials would change each reward summed)."""
    action_repeat: int = 1
    """Env steps each chosen action is held for (``wrappers.ActionRepeat``), in training
    and in the greedy policy; it must divide the env's step limit. The discount per
    decision is then ``gamma ** action_repeat``; ``total_steps`` counts decisions times
    ``action_repeat`` (a hold cut short by the episode's end counts whole, so a few env
    steps fewer run: 0.3 % with random actions on the Khepera task held 8)."""

    def validate(self) -> None:
        check_ranges(
            self,
            positive=(
                "total_steps",
                "num_envs",
                "buffer_size",
                "batch_size",
                "train_freq",
                "target_update_interval",
                "chunk_steps",
                "lr",
                "action_repeat",
                "n_step",
            ),
            nonnegative=("gradient_steps", "her_k", "scene_bank", "learning_starts"),
            unit=("eps_start", "eps_end", "exploration_fraction"),
            discount=("gamma",),
            integer=("n_step",),
        )
        check_replay(self)
        check_widths(self, "hidden")
        if self.n_step > 1 and self.variant != "dqn":
            # HER's relabelled goals and the shaping potentials change every reward summed.
            raise ConfigError(f"n_step > 1 needs variant 'dqn', not {self.variant!r}")

    @property
    def steps_per_block(self) -> int:
        return self.num_envs * self.train_freq * self.action_repeat


#: The agent names the CLI knows and the config they start from.
AGENTS = {
    "dqn": DQNConfig(variant="dqn"),
    "dqn-shape": DQNConfig(variant="shape"),
    "dqn-her": DQNConfig(variant="her"),
}


@struct.dataclass
class DQNState:
    params: Any  # online Q-network parameters
    target_params: Any  # target Q-network parameters
    opt_state: Any  # optax state
    buffer: replay.ReplayState  # replay, (capacity_t, num_envs, ...) leaves
    env_state: Any  # batched env state (num_envs,)
    obs: Any  # batched current observation (num_envs, ...)
    ep_len: jax.Array  # int32 (num_envs,): steps in each running episode
    key: jax.Array  # PRNG key
    block: jax.Array  # int32 (): blocks done (block = train_freq vector steps)
    updates: jax.Array  # int32 (): gradient steps done


class DQN:
    """Built by ``make_train``; holds the pure functions of one configured run."""

    def __init__(self, config: DQNConfig, env, env_params):
        config.validate()
        self.cfg = config
        self.env = env
        self.env_params = env_params
        obs_space = env.observation_space(env_params)
        self.goal_env = isinstance(obs_space, Dict)
        if config.variant in ("her", "shape") and not self.goal_env:
            raise ConfigError(f"variant {config.variant!r} needs a goal-conditioned env")
        if config.variant == "her" and config.action_repeat > 1:
            # A relabelled goal's reward is recomputed for one env step, not for the held
            # sub-steps a stored transition spans.
            raise ConfigError("variant 'her' needs action_repeat = 1")
        if config.variant == "her" and getattr(env, "custom_reward", False):
            # Relabelled goals get the env's goal reward (compute_reward), not the custom one.
            raise ConfigError(
                "dqn-her recomputes the env's own goal reward for relabelled goals, so it "
                "does not take a custom reward (--reward); dqn and dqn-shape do"
            )
        space = env.action_space(env_params)
        if not isinstance(space, Discrete):
            raise ConfigError(
                f"DQN needs a discrete action space; {getattr(env, 'name', env)!r} has "
                f"{type(space).__name__} (use an id without 'Continuous', or ddpg)"
            )
        self.n_actions = space.n
        self.mirror = config_mirror(env, env_params, config.mirror, config.mirror_gate)
        if self.mirror is not None and self.goal_env:  # a Mirror permutes a flat vector
            raise ConfigError("mirror=true needs an env with flat (Box) observations")
        self.net = MLP(tuple(config.hidden), self.n_actions, config.compute_dtype)
        self.tx = clipped_adam(config.lr, config.max_grad_norm)
        held, self.gamma = held_env(env, env_params, config.action_repeat, config.gamma)
        self.venv = VmapEnv(AutoReset(held), config.num_envs)
        self.horizon = held.max_episode_steps(env_params)
        self.capacity_t = max(2, config.buffer_size // config.num_envs)
        total_blocks = config.num_chunks * config.blocks_per_chunk
        decay_blocks = max(1, int(config.exploration_fraction * total_blocks))
        self.eps = optax.linear_schedule(config.eps_start, config.eps_end, decay_blocks)
        self.learn_after_blocks = config.learn_after_blocks

    # -- network input ------------------------------------------------------------
    def net_input(self, obs):
        if self.goal_env:
            return self.env.goal_input(obs)
        return jnp.asarray(obs, jnp.float32)

    def q_values(self, params, obs):
        net = lambda z: self.net.apply(params, z)  # noqa: E731
        return mirrored_apply(self.mirror, net, self.net_input, obs, out="q_row")

    def greedy_action(self, params, obs):
        return jnp.argmax(self.q_values(params, obs), axis=-1).astype(jnp.int32)

    # -- init ---------------------------------------------------------------------
    def init(self, key: jax.Array) -> DQNState:
        k_net, k_env, k_state = jax.random.split(key, 3)
        obs, env_state = self.venv.reset(k_env, self.env_params)
        params = self.net.init(k_net, self.net_input(jax.tree.map(lambda x: x[0], obs)))
        example = self._transition(
            obs,
            jnp.zeros(self.cfg.num_envs, jnp.int32),
            jnp.zeros(self.cfg.num_envs, jnp.float32),
            jnp.zeros(self.cfg.num_envs, bool),
            jnp.zeros(self.cfg.num_envs, bool),
            jnp.zeros(self.cfg.num_envs, bool),
            obs,
        )
        return DQNState(
            params=params,
            target_params=params,
            opt_state=self.tx.init(params),
            buffer=replay.init(example, self.capacity_t),
            env_state=env_state,
            obs=obs,
            ep_len=jnp.zeros(self.cfg.num_envs, jnp.int32),
            key=k_state,
            block=jnp.int32(0),
            updates=jnp.int32(0),
        )

    @staticmethod
    def _transition(obs, action, reward, terminated, done, collision, next_obs):
        return {
            "obs": obs,
            "action": action,
            "reward": reward,
            "terminated": terminated,
            "done": done,
            "collision": collision,
            "next_obs": next_obs,
        }

    # -- acting -------------------------------------------------------------------
    def _env_step(self, ts: DQNState, eps: jax.Array):
        key, k_act, k_rand, k_env = jax.random.split(ts.key, 4)
        n = self.cfg.num_envs
        greedy = self.greedy_action(ts.params, ts.obs)
        rand = jax.random.randint(k_rand, (n,), 0, self.n_actions)
        explore = jax.random.uniform(k_act, (n,)) < eps
        action = jnp.where(explore, rand, greedy)
        obs, env_state, reward, term, trunc, info = self.venv.step(
            k_env, ts.env_state, action, self.env_params
        )
        done = jnp.logical_or(term, trunc)
        collision = info.get("is_collision", jnp.zeros(n, bool))
        tr = self._transition(ts.obs, action, reward, term, done, collision, info["final_obs"])
        ep_len = ts.ep_len + info.get("substeps", 1)  # env steps (held actions: several)
        success = info.get("is_success", jnp.zeros(n, bool))
        stats = episode_stats(done, trunc, success, collision, ep_len)
        ts = ts.replace(
            buffer=replay.add(ts.buffer, tr),
            env_state=env_state,
            obs=obs,
            ep_len=jnp.where(done, 0, ep_len),
            key=key,
        )
        return ts, stats

    # -- learning -----------------------------------------------------------------
    def _batch(self, buf: replay.ReplayState, key: jax.Array):
        cfg = self.cfg
        k_idx, k_her = jax.random.split(key)
        rows, cols = replay.sample_indices(buf, k_idx, cfg.batch_size)
        b = replay.gather(buf, rows, cols)
        obs, nobs = b["obs"], b["next_obs"]
        reward, term = b["reward"], b["terminated"]
        if cfg.n_step > 1:  # variant 'dqn' only (validate)
            reward, discount, last = replay.n_step(buf, rows, cols, cfg.n_step, self.gamma)
            nobs = jax.tree.map(lambda d: replay.take(d, last, cols), buf.data["next_obs"])
            return obs, b["action"], reward, discount, nobs
        if cfg.variant == "her":
            goals, relabel = replay.her_goals(
                buf, k_her, rows, cols, self.horizon, cfg.her_k / (cfg.her_k + 1)
            )
            g = jnp.where(relabel[:, None], goals, obs["desired_goal"])
            obs = {**obs, "desired_goal": g}
            nobs = {**nobs, "desired_goal": g}
            reached = self.env.goal_reached(nobs["achieved_goal"], g) & ~b["collision"]
            reward = self.env.compute_reward(
                nobs["achieved_goal"], g, b["collision"], self.env_params
            )
            term = reached | b["collision"]
        elif cfg.variant == "shape":
            reward = reward + self.shaping(obs, nobs)
        return obs, b["action"], reward, self.gamma * (1.0 - term.astype(jnp.float32)), nobs

    def shaping(self, obs, nobs) -> jax.Array:
        """Potential-based shaping term ``gamma * phi(s') - phi(s)``."""

        def phi(o):
            d = jnp.abs(o["desired_goal"] - o["achieved_goal"]).sum(-1)
            return -self.cfg.shaping_scale * d

        return self.gamma * phi(nobs) - phi(obs)

    def loss(self, params, target_params, obs, action, reward, discount, nobs):
        """Huber loss of the TD error; ``discount`` is the bootstrap's weight per sample
        (``gamma`` or 0 at a termination; ``gamma^n`` with n-step targets)."""
        cfg = self.cfg
        q_next_t = self.q_values(target_params, nobs)
        if cfg.double_dqn:
            a_star = jnp.argmax(self.q_values(params, nobs), axis=-1)
            q_next = jnp.take_along_axis(q_next_t, a_star[:, None], axis=-1)[:, 0]
        else:
            q_next = q_next_t.max(axis=-1)
        target = reward + discount * q_next
        q = jnp.take_along_axis(self.q_values(params, obs), action[:, None], axis=-1)[:, 0]
        return optax.huber_loss(q, jax.lax.stop_gradient(target)).mean()

    def _update(self, learner, buffer: replay.ReplayState, key: jax.Array):
        """One gradient step on ``learner = (params, target_params, opt_state, updates)``."""
        params, target_params, opt_state, updates = learner
        batch = self._batch(buffer, key)
        loss, grads = jax.value_and_grad(self.loss)(params, target_params, *batch)
        upd, opt_state = self.tx.update(grads, opt_state, params)
        params = optax.apply_updates(params, upd)
        updates = updates + 1
        sync = updates % self.cfg.target_update_interval == 0
        target = jax.tree.map(lambda t, p: jnp.where(sync, p, t), target_params, params)
        return (params, target, opt_state, updates), loss

    # -- one block / one chunk ----------------------------------------------------
    def _block(self, ts: DQNState, _):
        cfg = self.cfg
        eps = self.eps(ts.block)
        if cfg.train_freq == 1:
            ts, stats = self._env_step(ts, eps)
        else:
            ts, stats = jax.lax.scan(lambda s, _: self._env_step(s, eps), ts, None, cfg.train_freq)
            stats = jax.tree.map(lambda x: x.sum(), stats)
        learn = ts.block >= self.learn_after_blocks

        # The inner loop carries only the learner; the buffer is read-only here, and a
        # large array in a loop carry can be copied at the loop's boundaries.
        def grad_step(learner, k):
            new, loss = self._update(learner, ts.buffer, k)
            new = jax.tree.map(lambda a, b: jnp.where(learn, a, b), new, learner)
            return new, loss

        if cfg.gradient_steps > 0:
            key, sub = jax.random.split(ts.key)
            learner = (ts.params, ts.target_params, ts.opt_state, ts.updates)
            keys = jax.random.split(sub, cfg.gradient_steps)
            if cfg.gradient_steps == 1:
                learner, losses = grad_step(learner, keys[0])
            else:
                learner, losses = jax.lax.scan(grad_step, learner, keys)
            p, t, o, u = learner
            ts = ts.replace(key=key, params=p, target_params=t, opt_state=o, updates=u)
            loss = jnp.where(learn, jnp.mean(losses), jnp.nan)
        else:
            loss = jnp.float32(jnp.nan)
        stats["loss"] = loss
        stats["epsilon"] = eps
        return ts.replace(block=ts.block + 1), stats

    def train_chunk(self, ts: DQNState):
        """Run ``blocks_per_chunk`` blocks; metrics summed (counts) or averaged (loss)."""
        ts, stats = jax.lax.scan(self._block, ts, None, self.cfg.blocks_per_chunk)
        out = {k: v.sum() for k, v in stats.items() if k not in ("loss", "epsilon")}
        out["loss"] = jnp.nanmean(stats["loss"])
        out["epsilon"] = stats["epsilon"][-1]
        out["env_steps"] = (ts.block * self.cfg.steps_per_block).astype(jnp.int32)
        # Per-block counts: the driver rebuilds the per-episode training curve from them.
        out["curve"] = curve_counts(stats)
        return ts, out

    # -- the learned policy through the common contract ---------------------------
    def policy(self):
        from rovernav.evaluation.policy import held_policy

        example = jnp.int32(0)
        name = f"dqn-{self.cfg.variant}"
        return held_policy(name, self.greedy_action, self.cfg.action_repeat, example)


def make_train(config: DQNConfig, env, env_params) -> DQN:
    """The configured learner; ``.init``/``.train_chunk`` are pure and vmappable."""
    return DQN(config, env, env_params)
