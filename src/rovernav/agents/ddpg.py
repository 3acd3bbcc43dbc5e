"""DDPG (Lillicrap et al., ICLR 2016) for continuous-action envs, in one file.

The algorithm as Quiroga et al. (Appl. Sci. 2022) use it for Khepera IV position control
(their Algorithm 2):

* a deterministic **actor** ``mu(s)`` and a **critic** ``Q(s, a)``, each with a **target**
  copy that follows it by soft updates ``theta' <- tau theta + (1 - tau) theta'`` after
  every gradient step;
* the critic regresses on ``y = r + gamma (1 - terminated) Q'(s', mu'(s'))`` (mean squared
  error); termination (goal, failure) cuts the bootstrap, truncation (time limit) does
  not: its ``s'`` is the real final observation (``info["final_obs"]``); with
  ``n_step = n > 1`` the target sums ``n`` rewards first (see "n-step targets" below);
* the actor climbs ``Q(s, mu(s))`` (the deterministic policy gradient), through the
  critic just updated;
* exploration adds Ornstein-Uhlenbeck (default) or Gaussian noise to the actor's action;
  the OU process restarts at zero with every episode;
* uniform replay (``agents/common/replay.py``).

Actions. The actor works in a normalised box ``u in [-1, 1]^n`` and the env sees
``low + (u + 1) (high - low) / 2`` with the bounds read from the env's action space. Each
output unit is squashed by a sigmoid or a tanh: for the Khepera, ``v = v_max sigmoid(z)``
in ``[0, v_max]`` and ``w = w_max tanh(z)`` in ``[-w_max, w_max]``, the paper's actor.
Noise is added in the normalised box (a fraction of each half-range) and clipped to it, so
one sigma suits v (0.05 m/s) and w (0.79 rad/s) alike. The critic also sees ``u``.

Observations are scaled to ``[-1, 1]`` with the observation space's bounds
(``normalize_obs``) where they are finite: the Khepera's previous speed lives in
[0, 0.05] m/s beside a bearing in [-pi, pi], and raw inputs that far apart in scale slow
the first layer's learning. The authors fed raw observations; this is rovernav's choice.

Mirror symmetry (``mirror=True``, off by default; on in ``rovernav reproduce
position-control``'s free arena). The free Khepera task is the same task mirrored left to
right (``PositionEnv.mirror``), and with the option the actor is equivariant and the critic
invariant under that reflection (``agents/common/mirror.py``), so a target dead ahead
with nothing sensed on one side only gets ``w = 0`` exactly. Why: the plain actor learns a
steady bearing offset. Measured on ``results/pc15``'s free-arena DDPG (the study's
settings, 10 seeds): on the straight-ahead test target every seed drives at full speed,
yet the runs take 18.15-19.80 s (IPC: 18.05 s) because seven seeds hold the target 25-30
degrees off the heading all the way and drive a curve; a bearing error changes the
per-step reward by a hair (the same small action gap as DQN's, see
``experiments/position_control.py``), so the critic does not correct it. With the option
(4 seeds, 0-3, the study's settings): free arena 32 of 32 test targets at 19.09 s per
target against 19.78 s without. The obstacle arena (``DEFAULT_LAYOUT``) is not
mirror-symmetric and refuses the option: with two of its obstacles centred on test-target
lines through the start, a mirror-symmetric actor facing one sees a mirror-symmetric
observation and must drive straight at it (measured before that refusal, 4 seeds: 15 of
32 targets reached either way, mostly stopped in front of an obstacle).

Sensor-gated mirror symmetry (``mirror_gate=True`` with ``mirror=True``; on in the study's
obstacle arena). Where all eight IR sensors read 0 the networks are the symmetric averages
above, elsewhere the plain networks (``Env.mirror_unsensed``, ``Mirror.gate``), so the
heading comes right in the open and the robot is free to pick a side once it senses an
obstacle. It is a prior, not a symmetry of that arena: what lies beyond the 0.2 m range is
not mirrored, but the observation does not show it either. Measured with the study's other
obstacle-arena settings (n = 4), test targets: 8 seeds (0-7) 51 of 64 reached against 52 of
64 plain (greedy success on training targets 81.1 % against 87.5 %); per target, on seeds
0-3, the two unobstructed ones straight ahead and at 315 degrees 18.10 and 18.23 s against
18.90 and 19.19 s plain and DQN's 18.25 and 18.40 s (its study settings); ``results/pc18``
(10 seeds): 62 of 80 against 63 of 80 in ``results/pc17``, faster than DQN on 3 of the 7
targets both reached against none.

n-step targets (``n_step``, default 1; 4 in ``rovernav reproduce position-control``'s
obstacle arena). The critic's target sums ``n`` rewards of the stored trajectory before it
bootstraps (``replay.n_step``; cut at the episode's end, uncorrected for the exploration
noise of the later steps, as Rainbow and D4PG). Why: with obstacles the one-step DDPG
stops in front of an obstacle and times out, and its critic is flat in the action there.
Measured (4 seeds, 0-3, the study's other DDPG settings: ``rovernav train
rovernav/KheperaPositionContinuous-Obstacles-v0 ddpg --seeds 4 --set <them> n_step=N``):
where seeds 0-2 stood on the test targets at 178, 45 and 270 degrees (eight runs, one-step
targets), ``Q`` over a 9 x 9 grid of actions spans 0.13-0.57 on values of -31 to -38 (near
``-d^2 / (1 - gamma)``, the value of standing there for ever), and the actor's ``v = 0``
is within 0.06 of the grid's best: one 50 ms period of driving moves the robot 2.5 mm, and
the critic of a policy that stands values one period of driving as one of standing. Test
targets reached of 32 (greedy success on training targets): n = 1 15 (54.9 %), n = 3 21
(80.2 %; one seed reached 1 of 8), n = 4 26 (84.4 %; with ``--seeds 8`` 52 of 64, every
seed 4-8 of 8, 87.5 %), n = 8 20 (66.8 %; one seed stands at the start for every target,
three of 8 seeds with ``--seeds 8``), n = 20 11 (23.8 %); gamma 0.995 with n = 1: 12
(54.9 %). In the free arena n = 4 is no gain (mirror-symmetric networks, 32 of 32 at 19.39 s per
target against 19.09 s with n = 1), so the study keeps n = 1 there.

Advantage updating (``critic_form = "advantage"``, off by default and in the study; with
``actor_delay``). ``Q(s, u) = V(s) + c (A(s, u) - A(s, mu(s)))`` with separate ``V`` and
``A`` networks (Baird 1994; Tallec, Blier and Ollivier 2019, who show a plain ``Q`` loses
its action dependence as the control period shrinks, the flatness above). Measured in the
obstacle arena with the study's other settings (n = 4), test targets of 4 seeds (0-3):
from the start, 3 of 4 seeds stand still from the first learning chunk (with c = 1 and
with c = 0.05 alike; the fourth reached 8 of 8 with c = 1, 18.40 s straight ahead); with
``actor_delay = 100000`` (the critic alone for the first quarter of the updates) 29 of 32
(greedy success 91.7 %), but with 8 seeds 47 of 64 (74.7 %; seed 5 stands), against 52 of
64 (87.5 %) plain, and with 50,000 one of 4 seeds wanders at a crawl. So the study does not
use it. ``actor_delay = 100000`` with the plain critic in the free arena (mirror-symmetric,
8 seeds): seed 6, which parks at v = 0 in ``results/pc18``, learns, but seeds 0 and 4 fail
(53 of 64 test targets against pc18's 56 of 64 on seeds 0-7).

Seeds that never learn (``random_warmup``, ``inward_clip``; both off by default and in the
study). On the learning test's task (``benchmarks/ddpg_test_task_seeds.py``, 16 seeds,
``action_margin`` 0.25, AMD EPYC, 2026-12-20) some seeds end at 0 % success. Two ways:
the untrained actor with its noise circles and never meets a target, so the critic never
sees one (training success 0 in every chunk, critic loss about 0.02); or the actor ends
saturated, ``w = -w_max`` for every input (the straight-through gradient at the clip keeps
pushing the pre-activation out until the tanh saturates). ``random_warmup`` acts
uniformly in the box until ``learning_starts`` (TD3's and Stable-Baselines3's start; a
uniform policy reaches about 5 % of these targets); ``inward_clip`` passes back through the
clip only the gradient that moves the output back into the box (Hausknecht and Stone
2016's zeroing). Seeds short of the test's 80 %, ``--seeds 16 --steps 48000`` (half the
test's budget) with ``--n-step 4``: 3 (0.00, 0.00, 0.01), with ``--random-warmup`` 1 (a
saturated actor), with both 0; ``--mirror``: 2 without, 0 with both; plain (one-step
targets, plain networks): 9 without, 4 with both; at the test's 96,000 steps
``--n-step 4`` leaves 2 of 16 short, with ``--random-warmup`` 1. In the position-control
study, 4 seeds (0-3), the same seeds both ways, ``rovernav reproduce position-control
--seeds 4`` against the same with both added to ``FULL["ddpg"]`` (a scratch edit): free
arena 32 of 32 test targets either way, 19.90 s per target against 19.57 s and 1 of 4
TP1-TP3 tours against 4 of 4; obstacle arena 28 of 32 against 24 of 32 and 2 of 4 tours
against 0, but 27.12 s per target reached against 23.19 s (seed 0: 45.47 s). Mixed, so
the study keeps both off. Again with the study's IR beams (2026-12-24, 10 seeds,
``inward_clip`` alone in both arenas; ``docs/results.md``, session 40): the two seeds of
``results/s39/pc39`` that ended with v = 0 for every input learn, 74 and 71 of 80 test
targets reached against 72 and 65, but the saved seeds are slow ones: 19.25 / 21.49 s per
target against 19.22 / 20.68 s, and 10 of the report's 30 ordering lines against 21.

Decaying exploration noise (``noise_final``, ``noise_fraction``; off by default: the
authors' noise is constant; on in the study's obstacle arena, 0.3 -> 0.05 over the first
75 % of the run). The noise scale falls linearly, as DQN's epsilon does, so the late
training data come from a policy close to the greedy one that is tested. Measured in the
obstacle arena, 4 seeds (0-3), the study's other settings (``rovernav train
rovernav/KheperaPositionContinuous-Obstacles-v0 ddpg --seeds 4 --config <FULL["ddpg"] and
ARENA_SETTINGS of experiments/position_control.py> --episodes 100 --set ...``, then
``rovernav eval --run DIR --json``; AMD EPYC, 2026-12-21): test targets reached of 32 and
mean time per target reached, constant OU sigma 0.3 24 at 23.19 s; constant 0.15 21 at
20.57 s (seed 3 never met a training target); 0.15 with ``random_warmup`` 16 at 20.74 s;
constant 0.1 19 at 19.66 s (the misses now collisions, as DQN's); Gaussian 0.2 25 at
21.18 s; decay to 0.1 over the whole run 25 at 21.64 s; **decay to 0.05 over 75 % 26 at
20.66 s**; ``action_margin`` 0.5 instead of 0.25, 24 at 20.35 s; with 0.15 25 at 21.16
s; with the decay 25 at 20.98 s. Less noise trades reach for speed; the decay keeps the
reach and most of the speed. Four seeds tell 2 targets in 32 apart from chance only
roughly, so the choice was checked on 10 seeds (0-9), the same machine: constant noise
(``--seeds 10``, the rest as above) 60 of 80 at 22.23 s (seed 7 stands still for every
target), 3 TP1-TP3 tours, greedy success on training targets 89.7 %; with the decay (the
study's cell, ``rovernav reproduce position-control --out results/s25/pc25``) 70 of 80 at
21.39 s (7 collisions, 3 time-outs), 4 tours, 84.1 %. Free arena, measured after that
run (4 seeds, 0-3, mirror-symmetric networks, ``--config`` the study's free-arena settings):
with the decay 32 of 32 at 19.09 s per target and 4 of 4 tours, against 32 of 32 at
19.57 s for the same seeds with the constant noise in ``results/s25/pc25``. On 10 seeds
(2026-12-22, AMD EPYC): with the decay 80 of 80 at 19.15 s per target, every seed
19.06-19.34 s, against 21.10 s with the constant noise (``results/s34/pc34``: one seed
at 32.3 s), but 6 of 10 tours against 9; ``noise_final`` 0.1: 80 of 80 at 19.49 s, 6
tours; 0.15: 72 of 80, 5 tours. The study now takes the decay to 0.05 in both arenas
(``experiments/position_control.py``).

Defaults. The paper's text (seeds/002) gives neither network sizes nor learning rates nor
any other DDPG setting. The defaults below are those of the authors' public training
script (Fco-Quiroga/gym-kheperaposition, ``Examples/Entrenamiento/DDPG_training.ipynb``,
keras-rl): actor 12-512-512-512-2 (sigmoid v, tanh w), critic with the observation through
512 units, the action joined there, then 512-512-1; Adam lr 5e-5 for both with gradient
norm clip 1 (keras ``clipnorm``, per tensor; here the global norm); gamma 0.99;
tau 0.001; replay 800,000; OU theta 0.15, sigma 0.3, dt 0.01; 10,000 warm-up steps;
batch 32 (keras-rl's default); one gradient step per env step; 800,000 steps. Two
differences: keras-rl adds its OU noise in raw action units (sigma 0.3 m/s on a 0.05 m/s
speed), here it is in the normalised box; and the final layers start uniform in
``+-final_init`` (Lillicrap's 3e-3) where the authors started the sigmoid unit at U(0.6, 1)
(full speed at first).

Layout as ``dqn.py`` (PureJaxRL): ``make_train`` returns pure ``init(key)`` and
``train_chunk(state) -> (state, metrics)`` (``lax.scan`` inside) that the driver vmaps over
seeds and jits once; ``state.params`` are the actor's parameters, which the driver's greedy
evaluation hands to ``policy()``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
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
from rovernav.agents.common.networks import clipped_adam
from rovernav.envs.core import Box
from rovernav.envs.wrappers import AutoReset, VmapEnv


@dataclass(frozen=True)
class DDPGConfig(ChunkedBudget):
    """DDPG hyperparameters; defaults are the authors' public script's (see module doc)."""

    total_steps: int = 800_000
    """Environment steps per seed, over all parallel envs (authors: 800,000)."""
    num_envs: int = 16
    """Parallel environment copies per seed."""
    buffer_size: int = 800_000
    """Replay capacity in transitions (authors: 800,000)."""
    batch_size: int = 32
    """Minibatch size (authors: keras-rl's default 32)."""
    actor_lr: float = 5e-5
    """Adam learning rate of the actor (authors: 5e-5)."""
    critic_lr: float = 5e-5
    """Adam learning rate of the critic (authors: 5e-5, the same optimiser for both)."""
    gamma: float = 0.99
    """Discount per 50 ms step (authors: 0.99)."""
    tau: float = 1e-3
    """Soft target-update rate per gradient step (authors: 0.001)."""
    actor_hidden: tuple[int, ...] = (512, 512, 512)
    """Hidden widths of the actor MLP (authors: 512, 512, 512)."""
    critic_hidden: tuple[int, ...] = (512, 512, 512)
    """Hidden widths of the critic MLP (authors: 512, 512, 512)."""
    critic_action_layer: int = 1
    """Index of the critic's hidden layer whose input gets the action concatenated: 0 joins
    it to the observation at the input (Stable-Baselines3), 1 after the first layer
    (Lillicrap et al. and the authors)."""
    critic_form: Literal["q", "advantage"] = "q"
    """``"q"``: one network ``Q(s, u)`` (DDPG). ``"advantage"``: advantage updating (Baird
    1994; Tallec, Blier and Ollivier 2019's DAU), ``Q(s, u) = V(s) + c (A(s, u) - A(s,
    mu(s)))`` with separate ``V`` and ``A`` networks (each ``critic_hidden`` wide) and ``c
    = advantage_scale``: the action's effect gets a network of its own at its own scale
    instead of being a hair on a large ``Q``. The target bootstraps from ``V'(s')``; the
    actor climbs ``A(s, mu(s))``."""
    advantage_scale: float = 1.0
    """``c`` of ``critic_form = "advantage"``; with Adam it sets the size of ``A``'s outputs,
    not its step size (Tallec et al. take the control period, here 0.05: measured no
    different, see the module doc)."""
    squash: tuple[str, ...] = ()
    """Per action dimension 'sigmoid' or 'tanh'; empty: sigmoid where the action space's
    lower bound is 0 (v in [0, v_max]), tanh elsewhere (w in [-w_max, w_max])."""
    final_init: float = 3e-3
    """Half-width of the uniform init of both final layers (Lillicrap et al.: 3e-3)."""
    action_margin: float = 0.0
    """Stretch of the squashed actor output before it is clipped to the action box:
    ``u = clip((1 + m) squash(z), -1, 1)``, the gradient passing straight through the
    clip. 0 is the paper's actor, whose sigmoid reaches v_max only as z -> inf; with m > 0
    the bounds are reached at a finite z (m = 0.25: sigmoid 0.9, z = 2.2)."""
    inward_clip: bool = False
    """With ``action_margin``: the clip passes back only the gradient that points into the
    box (Hausknecht and Stone 2016's zeroing of gradients at a bounded output), instead of
    all of it. Straight through, a critic that wants more than the bound keeps pushing the
    pre-activation out until the squash saturates and its gradient vanishes: the actor
    stays at the bound for every input (measured in the module doc)."""
    n_step: int = 1
    """Steps of reward summed before the critic's target bootstraps (``replay.n_step``):
    ``y = r_t + ... + gamma^(n-1) r_{t+n-1} + gamma^n Q'(s_{t+n}, mu'(s_{t+n}))``, cut
    short at the episode's end or the newest transition stored (then bootstrapping with
    ``gamma^(k+1)`` from the last one summed, ``k < n - 1``; only a termination drops the
    bootstrap, a time limit keeps it); 1 is DDPG's one-step target. Steps are stored
    transitions (with ``action_repeat``, decisions, discounted by ``gamma **
    action_repeat``). Uncorrected for the exploration noise in the later steps (as Rainbow
    and D4PG)."""
    mirror: bool = False
    """Make the actor equivariant and the critic invariant under the env's reflection
    (``Env.mirror``; ``agents/common/mirror.py``): each is averaged over the observation
    and its mirror image. Needs a mirror-symmetric env (the Khepera envs without
    obstacles or with a symmetric layout)."""
    mirror_gate: bool = False
    """With ``mirror``: claim the symmetry only where the range sensors sense nothing
    (``Env.mirror_unsensed``; the plain networks elsewhere), which an asymmetric obstacle
    layout accepts."""
    normalize_obs: bool = True
    """Scale observations to [-1, 1] with the observation space's (finite) bounds."""
    noise: Literal["ou", "gaussian"] = "ou"
    """Exploration noise: Ornstein-Uhlenbeck (authors) or independent Gaussian."""
    noise_sigma: float = 0.3
    """Noise scale, as a fraction of each action half-range (authors: OU sigma 0.3)."""
    noise_final: float | None = None
    """Noise scale at the end of its decay: ``sigma`` falls linearly from ``noise_sigma`` to
    this over the first ``noise_fraction`` of the run's blocks and stays there (as DQN's
    epsilon); None keeps ``noise_sigma`` all run (authors)."""
    noise_fraction: float = 1.0
    """Fraction of the run over which the noise scale decays to ``noise_final``."""
    ou_theta: float = 0.15
    """OU mean-reversion rate (authors: 0.15)."""
    ou_dt: float = 1e-2
    """OU time step (authors: keras-rl's 0.01): per step the process moves by
    ``theta (0 - x) dt + sigma sqrt(dt) N(0, 1)``, stationary std ``sigma / sqrt(2 theta)``."""
    actor_delay: int = 0
    """Gradient steps in which only the critic learns before the actor's first update (0:
    both from the start)."""
    learning_starts: int = 10_000
    """Environment steps collected before the first gradient step (authors: 10,000)."""
    random_warmup: bool = False
    """Act uniformly at random in the action box until ``learning_starts`` (as TD3 and
    Stable-Baselines3 do) instead of with the untrained actor plus noise (authors)."""
    train_freq: int = 1
    """Vector steps (each ``num_envs`` env steps) between blocks of gradient steps."""
    gradient_steps: int = 16
    """Gradient steps per block (16 with 16 envs: one per env step, as the authors)."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip of each network (authors: clipnorm 1)."""
    chunk_steps: int = 20_000
    """Environment steps per jitted chunk (one progress tick, metrics row, checkpoint)."""
    scene_bank: int = 0
    """Pre-generated training scenes (0: none). The Khepera envs draw targets in ``reset``
    and have no bank; the field is the driver's contract for envs that do."""
    action_repeat: int = 1
    """Env steps each chosen action is held for (``wrappers.ActionRepeat``), in training
    and in the deterministic policy; it must divide the env's step limit. The discount per
    decision is then ``gamma ** action_repeat`` and the exploration noise moves once per
    decision; ``total_steps`` counts decisions times ``action_repeat`` (a hold cut short
    by the episode's end counts whole)."""

    def validate(self) -> None:
        check_ranges(
            self,
            positive=(
                "total_steps",
                "num_envs",
                "buffer_size",
                "batch_size",
                "train_freq",
                "chunk_steps",
                "action_repeat",
                "n_step",
            ),
            nonnegative=("gradient_steps", "learning_starts", "scene_bank", "actor_delay"),
            discount=("gamma", "tau"),
            integer=("n_step",),
        )
        if self.critic_form not in ("q", "advantage"):
            raise ConfigError(f"critic_form must be 'q' or 'advantage', got {self.critic_form!r}")
        for name in ("actor_lr", "critic_lr", "max_grad_norm", "ou_dt", "advantage_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {value}")
        for name in ("noise_sigma", "ou_theta", "final_init", "action_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {value}")
        final = self.noise_final
        if final is not None and not (math.isfinite(final) and final >= 0):
            raise ConfigError(f"noise_final must be None or finite and >= 0, got {final}")
        if not (math.isfinite(self.noise_fraction) and 0 < self.noise_fraction <= 1):
            raise ConfigError(f"noise_fraction must be in (0, 1], got {self.noise_fraction}")
        if self.inward_clip and self.action_margin == 0:
            raise ConfigError("inward_clip needs action_margin > 0 (without it nothing is clipped)")
        if self.noise not in ("ou", "gaussian"):
            raise ConfigError(f"noise must be 'ou' or 'gaussian', got {self.noise!r}")
        if any(s not in ("sigmoid", "tanh") for s in self.squash):
            raise ConfigError(f"squash entries must be 'sigmoid' or 'tanh', got {self.squash}")
        check_widths(self, "actor_hidden", "critic_hidden")
        if not 0 <= self.critic_action_layer <= len(self.critic_hidden):
            raise ConfigError(
                f"critic_action_layer must be in [0, {len(self.critic_hidden)}] "
                f"(len(critic_hidden)), got {self.critic_action_layer}"
            )
        check_replay(self)

    @property
    def steps_per_block(self) -> int:
        return self.num_envs * self.train_freq * self.action_repeat


#: The agent names the CLI knows and the config they start from.
AGENTS = {"ddpg": DDPGConfig()}


def _uniform(scale: float):
    def init(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -scale, scale)

    return init


def _mlp(x: jax.Array, hidden: Sequence[int], out: int, final_init: float) -> jax.Array:
    """ReLU layers of widths ``hidden`` then a linear layer of ``out`` units with the
    uniform final init; called inside a module's ``nn.compact`` method (its layers are
    that module's ``Dense_0``, ``Dense_1``, ...)."""
    x = x.astype(jnp.float32)
    for h in hidden:
        x = nn.relu(nn.Dense(h)(x))
    init = _uniform(final_init)
    return nn.Dense(out, kernel_init=init, bias_init=init)(x)


class Actor(nn.Module):
    """ReLU MLP to one unit per action dimension, squashed into ``[-1, 1]``."""

    hidden: Sequence[int]
    squash: Sequence[str]  # per output unit: "sigmoid" or "tanh"
    final_init: float
    margin: float = 0.0  # DDPGConfig.action_margin
    inward: bool = False  # DDPGConfig.inward_clip

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        z = _mlp(x, self.hidden, len(self.squash), self.final_init)
        # 2 sigmoid(z) - 1 maps to [-1, 1] like tanh; after the affine map to the box it is
        # exactly v_max sigmoid(z) on [0, v_max].
        sig = jnp.asarray([s == "sigmoid" for s in self.squash])
        u = jnp.where(sig, 2.0 * nn.sigmoid(z) - 1.0, jnp.tanh(z))
        if self.margin == 0.0:
            return u
        u = (1.0 + self.margin) * u
        if self.inward:
            return clip_inward(u)
        # Clipped going forward, the identity going back (straight-through).
        return u + jax.lax.stop_gradient(jnp.clip(u, -1.0, 1.0) - u)


@jax.custom_vjp
def clip_inward(u: jax.Array) -> jax.Array:
    """``clip(u, -1, 1)``; going back, the gradient passes where ``u`` is inside the box or
    where following it (descent: ``u - lr g``) moves ``u`` back in, and is 0 where it would
    move ``u`` further out."""
    return jnp.clip(u, -1.0, 1.0)


def _clip_inward_fwd(u):
    return jnp.clip(u, -1.0, 1.0), u


def _clip_inward_bwd(u, g):
    outward = ((u > 1.0) & (g < 0.0)) | ((u < -1.0) & (g > 0.0))
    return (jnp.where(outward, jnp.zeros_like(g), g),)


clip_inward.defvjp(_clip_inward_fwd, _clip_inward_bwd)


class Critic(nn.Module):
    """``Q(s, u)``: ReLU MLP, the action joined at hidden layer ``action_layer``."""

    hidden: Sequence[int]
    action_layer: int
    final_init: float

    @nn.compact
    def __call__(self, obs: jax.Array, u: jax.Array) -> jax.Array:
        x = obs.astype(jnp.float32)
        for i, h in enumerate(self.hidden):
            if i == self.action_layer:
                x = jnp.concatenate([x, u], axis=-1)
            x = nn.relu(nn.Dense(h)(x))
        if self.action_layer == len(self.hidden):
            x = jnp.concatenate([x, u], axis=-1)
        init = _uniform(self.final_init)
        return nn.Dense(1, kernel_init=init, bias_init=init)(x)[..., 0]


class Value(nn.Module):
    """``V(s)``: ReLU MLP to one unit."""

    hidden: Sequence[int]
    final_init: float

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return _mlp(obs, self.hidden, 1, self.final_init)[..., 0]


class AdvantageCritic(nn.Module):
    """``Q(s, u) = V(s) + scale (A(s, u) - A(s, u_ref))`` (``critic_form = "advantage"``):
    ``u_ref`` is the actor's action, so ``Q(s, mu(s)) = V(s)`` exactly."""

    hidden: Sequence[int]
    action_layer: int
    final_init: float
    scale: float

    def setup(self):
        self.v = Value(self.hidden, self.final_init)
        self.a = Critic(self.hidden, self.action_layer, self.final_init)

    def __call__(self, obs: jax.Array, u: jax.Array, u_ref: jax.Array) -> jax.Array:
        return self.v(obs) + self.scale * (self.a(obs, u) - self.a(obs, u_ref))

    def value(self, obs: jax.Array) -> jax.Array:
        return self.v(obs)


@struct.dataclass
class DDPGState:
    params: Any  # actor parameters (what the greedy evaluation acts with)
    critic_params: Any  # critic parameters
    target_params: Any  # target actor parameters
    target_critic_params: Any  # target critic parameters
    actor_opt: Any  # optax state of the actor
    critic_opt: Any  # optax state of the critic
    buffer: replay.ReplayState  # replay, (capacity_t, num_envs, ...) leaves
    env_state: Any  # batched env state (num_envs,)
    obs: jax.Array  # float32 (num_envs, obs_dim): current observations
    noise: jax.Array  # float32 (num_envs, act_dim): OU state, normalised action units
    ep_len: jax.Array  # int32 (num_envs,): steps in each running episode
    key: jax.Array  # PRNG key
    block: jax.Array  # int32 (): blocks done (block = train_freq vector steps)
    updates: jax.Array  # int32 (): gradient steps done


class DDPG:
    """Built by ``make_train``; holds the pure functions of one configured run."""

    def __init__(self, config: DDPGConfig, env, env_params):
        config.validate()
        self.cfg = config
        self.env = env
        self.env_params = env_params
        space = env.action_space(env_params)
        if not isinstance(space, Box):
            raise ConfigError(
                f"DDPG needs a continuous (Box) action space; {getattr(env, 'name', env)!r} has "
                f"{type(space).__name__} (use a Continuous env id)"
            )
        low = np.broadcast_to(np.asarray(space.low, np.float64), space.shape).reshape(-1)
        high = np.broadcast_to(np.asarray(space.high, np.float64), space.shape).reshape(-1)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ConfigError("DDPG needs finite action bounds with high > low")
        self.act_shape = tuple(space.shape)
        self.act_dim = int(low.size)
        squash = config.squash or tuple("sigmoid" if lo == 0.0 else "tanh" for lo in low)
        if len(squash) != self.act_dim:
            raise ConfigError(
                f"squash has {len(squash)} entries, the action space has {self.act_dim} dims"
            )
        self.squash = tuple(squash)
        self.act_low = jnp.asarray(low, jnp.float32)
        self.act_high = jnp.asarray(high, jnp.float32)
        self.mirror = config_mirror(env, env_params, config.mirror, config.mirror_gate, space)

        obs_space = env.observation_space(env_params)
        olo = np.broadcast_to(np.asarray(obs_space.low, np.float64), obs_space.shape).reshape(-1)
        ohi = np.broadcast_to(np.asarray(obs_space.high, np.float64), obs_space.shape).reshape(-1)
        scale_ok = np.isfinite(olo) & np.isfinite(ohi) & (ohi > olo) & config.normalize_obs
        # Unscaled dimensions pass through (centre 0, half-range 1).
        self.obs_centre = jnp.asarray(np.where(scale_ok, (olo + ohi) / 2, 0.0), jnp.float32)
        self.obs_half = jnp.asarray(np.where(scale_ok, (ohi - olo) / 2, 1.0), jnp.float32)

        self.actor = Actor(
            tuple(config.actor_hidden),
            self.squash,
            config.final_init,
            config.action_margin,
            config.inward_clip,
        )
        self.advantage = config.critic_form == "advantage"
        if self.advantage:
            self.critic = AdvantageCritic(
                tuple(config.critic_hidden),
                config.critic_action_layer,
                config.final_init,
                config.advantage_scale,
            )
        else:
            self.critic = Critic(
                tuple(config.critic_hidden), config.critic_action_layer, config.final_init
            )
        self.actor_tx = clipped_adam(config.actor_lr, config.max_grad_norm)
        self.critic_tx = clipped_adam(config.critic_lr, config.max_grad_norm)
        held, self.gamma = held_env(env, env_params, config.action_repeat, config.gamma)
        self.venv = VmapEnv(AutoReset(held), config.num_envs)
        self.capacity_t = max(2, config.buffer_size // config.num_envs)
        self.learn_after_blocks = config.learn_after_blocks
        if config.noise_final is not None:
            total_blocks = config.num_chunks * config.blocks_per_chunk
            decay_blocks = max(1, int(config.noise_fraction * total_blocks))
            self.sigma_schedule = optax.linear_schedule(
                config.noise_sigma, config.noise_final, decay_blocks
            )

    # -- inputs and actions -------------------------------------------------------
    def net_input(self, obs: jax.Array) -> jax.Array:
        x = jnp.asarray(obs, jnp.float32).reshape(*jnp.shape(obs)[:-1], -1)
        return (x - self.obs_centre) / self.obs_half

    def to_env(self, u: jax.Array) -> jax.Array:
        """Normalised action ``u`` in [-1, 1] to the env's units (its action box)."""
        a = self.act_low + (u + 1.0) * 0.5 * (self.act_high - self.act_low)
        return a.reshape(*u.shape[:-1], *self.act_shape)

    def actor_u(self, params, obs: jax.Array) -> jax.Array:
        """The actor's action in [-1, 1] (with ``mirror``: averaged with its image's)."""
        actor = lambda z: self.actor.apply(params, z)  # noqa: E731
        return mirrored_apply(self.mirror, actor, self.net_input, obs, out="action")

    def q_value(self, params, obs: jax.Array, u: jax.Array, u_ref=None) -> jax.Array:
        """The critic's ``Q(s, u)`` (with ``mirror``: averaged with ``Q(M s, A u)``).

        ``critic_form = "advantage"``: ``u_ref`` is the actor's action at ``obs`` (the
        advantage's zero); left out, it is taken as ``u``, so the result is ``V(s)``."""
        if self.advantage and u_ref is None:
            return self.state_value(params, obs)
        critic = lambda z, *a: self.critic.apply(params, z, *a)  # noqa: E731
        acts = (u, u_ref) if self.advantage else (u,)
        return mirrored_apply(self.mirror, critic, self.net_input, obs, acts)

    def state_value(self, params, obs: jax.Array) -> jax.Array:
        """``V(s)`` of the advantage critic (mirror-symmetrized as ``q_value``)."""
        value = lambda z: self.critic.apply(params, z, method=AdvantageCritic.value)  # noqa: E731
        return mirrored_apply(self.mirror, value, self.net_input, obs)

    def greedy_action(self, params, obs: jax.Array) -> jax.Array:
        """The actor's action in env units, no noise."""
        return self.to_env(self.actor_u(params, obs))

    # -- init ---------------------------------------------------------------------
    def init(self, key: jax.Array) -> DDPGState:
        k_actor, k_critic, k_env, k_state = jax.random.split(key, 4)
        n = self.cfg.num_envs
        obs, env_state = self.venv.reset(k_env, self.env_params)
        one = self.net_input(obs[0])
        u0 = jnp.zeros(self.act_dim, jnp.float32)
        actor = self.actor.init(k_actor, one)
        critic = self.critic.init(k_critic, one, *((u0, u0) if self.advantage else (u0,)))
        example = {
            "obs": obs,
            "u": jnp.zeros((n, self.act_dim), jnp.float32),
            "reward": jnp.zeros(n, jnp.float32),
            "terminated": jnp.zeros(n, bool),
            "next_obs": obs,
        }
        if self.cfg.n_step > 1:  # episode ends, where the n-step sums stop
            example["done"] = jnp.zeros(n, bool)
        return DDPGState(
            params=actor,
            critic_params=critic,
            target_params=actor,
            target_critic_params=critic,
            actor_opt=self.actor_tx.init(actor),
            critic_opt=self.critic_tx.init(critic),
            buffer=replay.init(example, self.capacity_t),
            env_state=env_state,
            obs=obs,
            noise=jnp.zeros((n, self.act_dim), jnp.float32),
            ep_len=jnp.zeros(n, jnp.int32),
            key=k_state,
            block=jnp.int32(0),
            updates=jnp.int32(0),
        )

    # -- acting -------------------------------------------------------------------
    def noise_scale(self, block: jax.Array) -> jax.Array | float:
        """The noise scale ``sigma`` in block ``block``: ``noise_sigma`` throughout (a Python
        float, so the constant noise rounds as it always has), or its linear decay to
        ``noise_final``."""
        cfg = self.cfg
        if cfg.noise_final is None:
            return cfg.noise_sigma
        return self.sigma_schedule(block).astype(jnp.float32)

    def _next_noise(self, noise: jax.Array, key: jax.Array, block: jax.Array) -> jax.Array:
        cfg = self.cfg
        sigma = self.noise_scale(block)
        eps = jax.random.normal(key, noise.shape)
        if cfg.noise == "gaussian":
            return sigma * eps
        drift = cfg.ou_theta * (0.0 - noise) * cfg.ou_dt
        return noise + drift + sigma * math.sqrt(cfg.ou_dt) * eps

    def _env_step(self, ts: DDPGState):
        key, k_noise, k_env = jax.random.split(ts.key, 3)
        n = self.cfg.num_envs
        noise = self._next_noise(ts.noise, k_noise, ts.block)
        u = jnp.clip(self.actor_u(ts.params, ts.obs) + noise, -1.0, 1.0)
        if self.cfg.random_warmup:
            k_noise, k_rand = jax.random.split(k_noise)
            rand = jax.random.uniform(k_rand, u.shape, u.dtype, -1.0, 1.0)
            u = jnp.where(ts.block < self.learn_after_blocks, rand, u)
        obs, env_state, reward, term, trunc, info = self.venv.step(
            k_env, ts.env_state, self.to_env(u), self.env_params
        )
        done = jnp.logical_or(term, trunc)
        tr = {
            "obs": ts.obs,
            "u": u,
            "reward": reward.astype(jnp.float32),
            "terminated": term,
            "next_obs": info["final_obs"],
        }
        if self.cfg.n_step > 1:
            tr["done"] = done
        collision = info.get("is_collision", jnp.zeros(n, bool))
        ep_len = ts.ep_len + info.get("substeps", 1)  # env steps (held actions: several)
        success = info.get("is_success", jnp.zeros(n, bool))
        stats = episode_stats(done, trunc, success, collision, ep_len)
        ts = ts.replace(
            buffer=replay.add(ts.buffer, tr),
            env_state=env_state,
            obs=obs,
            # A new episode starts its OU process from rest, as keras-rl does.
            noise=jnp.where(done[:, None], 0.0, noise),
            ep_len=jnp.where(done, 0, ep_len),
            key=key,
        )
        return ts, stats

    # -- learning -----------------------------------------------------------------
    def critic_loss(self, critic, target_actor, target_critic, batch) -> jax.Array:
        nobs = batch["next_obs"]
        if self.advantage:  # Q'(s', mu'(s')) = V'(s') whatever the target actor
            q_next = self.state_value(target_critic, nobs)
        else:
            q_next = self.q_value(target_critic, nobs, self.actor_u(target_actor, nobs))
        if "discount" in batch:  # n-step: the sum's own bootstrap discount
            discount = batch["discount"]
        else:
            discount = self.gamma * (1.0 - batch["terminated"].astype(jnp.float32))
        y = jax.lax.stop_gradient(batch["reward"] + discount * q_next)
        q = self.q_value(critic, batch["obs"], batch["u"], batch.get("u_ref"))
        return jnp.mean((q - y) ** 2)

    def actor_loss(self, actor, critic, batch) -> jax.Array:
        obs = batch["obs"]
        u = self.actor_u(actor, obs)
        # Advantage form: Q(s, mu(s)) = V(s) + c (A(s, mu) - A(s, [mu])), [.] held fixed,
        # so the actor's gradient is c dA/du at u = mu(s).
        ref = jax.lax.stop_gradient(u) if self.advantage else None
        return -jnp.mean(self.q_value(critic, obs, u, ref))

    @staticmethod
    def learner(ts) -> tuple:
        """What one gradient step reads and writes: (actor, critic, their targets, both
        optimiser states, updates done), in the order ``_update`` takes and returns."""
        return (
            ts.params,
            ts.critic_params,
            ts.target_params,
            ts.target_critic_params,
            ts.actor_opt,
            ts.critic_opt,
            ts.updates,
        )

    def _update(self, learner, buffer: replay.ReplayState, key: jax.Array):
        """One gradient step of critic then actor, then the soft target updates."""
        actor, critic, t_actor, t_critic, a_opt, c_opt, updates = learner
        rows, cols = replay.sample_indices(buffer, key, self.cfg.batch_size)
        batch = replay.gather(buffer, rows, cols)
        if self.cfg.n_step > 1:
            ret, discount, last = replay.n_step(buffer, rows, cols, self.cfg.n_step, self.gamma)
            nobs = replay.take(buffer.data["next_obs"], last, cols)
            batch = {**batch, "reward": ret, "discount": discount, "next_obs": nobs}
        if self.advantage:  # the advantage's zero: the actor's action before this step
            batch = {**batch, "u_ref": self.actor_u(actor, batch["obs"])}
        c_loss, c_grads = jax.value_and_grad(self.critic_loss)(critic, t_actor, t_critic, batch)
        c_upd, c_opt = self.critic_tx.update(c_grads, c_opt, critic)
        critic = optax.apply_updates(critic, c_upd)
        a_loss, a_grads = jax.value_and_grad(self.actor_loss)(actor, critic, batch)
        a_upd, new_opt = self.actor_tx.update(a_grads, a_opt, actor)
        new_actor = optax.apply_updates(actor, a_upd)
        if self.cfg.actor_delay > 0:  # the critic learns alone for the first updates
            go = updates >= self.cfg.actor_delay
            new_actor, new_opt = jax.tree.map(
                lambda a, b: jnp.where(go, a, b), (new_actor, new_opt), (actor, a_opt)
            )
        actor, a_opt = new_actor, new_opt
        tau = self.cfg.tau
        t_actor = optax.incremental_update(actor, t_actor, tau)
        t_critic = optax.incremental_update(critic, t_critic, tau)
        return (actor, critic, t_actor, t_critic, a_opt, c_opt, updates + 1), (c_loss, a_loss)

    # -- one block / one chunk ----------------------------------------------------
    def _block(self, ts: DDPGState, _):
        cfg = self.cfg
        if cfg.train_freq == 1:
            ts, stats = self._env_step(ts)
        else:
            ts, stats = jax.lax.scan(lambda s, _: self._env_step(s), ts, None, cfg.train_freq)
            stats = jax.tree.map(lambda x: x.sum(), stats)
        learn = ts.block >= self.learn_after_blocks

        # As in dqn.py: only the learner is carried through the gradient steps; the buffer
        # is read-only there and stays out of the loop carry.
        def grad_step(learner, k):
            new, losses = self._update(learner, ts.buffer, k)
            new = jax.tree.map(lambda a, b: jnp.where(learn, a, b), new, learner)
            return new, losses

        nan = jnp.float32(jnp.nan)
        if cfg.gradient_steps > 0:
            key, sub = jax.random.split(ts.key)
            learner = self.learner(ts)
            keys = jax.random.split(sub, cfg.gradient_steps)
            if cfg.gradient_steps == 1:
                learner, (c_loss, a_loss) = grad_step(learner, keys[0])
            else:
                learner, (c_loss, a_loss) = jax.lax.scan(grad_step, learner, keys)
            actor, critic, t_actor, t_critic, a_opt, c_opt, updates = learner
            ts = ts.replace(
                key=key,
                params=actor,
                critic_params=critic,
                target_params=t_actor,
                target_critic_params=t_critic,
                actor_opt=a_opt,
                critic_opt=c_opt,
                updates=updates,
            )
            stats["loss"] = jnp.where(learn, jnp.mean(c_loss), nan)
            stats["actor_loss"] = jnp.where(learn, jnp.mean(a_loss), nan)
        else:
            stats["loss"] = nan
            stats["actor_loss"] = nan
        return ts.replace(block=ts.block + 1), stats

    def train_chunk(self, ts: DDPGState):
        """Run ``blocks_per_chunk`` blocks; counts summed, losses averaged.

        ``loss`` is the critic's TD loss, ``actor_loss`` ``-Q(s, mu(s))``, and ``epsilon``
        the exploration noise scale (the driver's column for the exploration level).
        """
        ts, stats = jax.lax.scan(self._block, ts, None, self.cfg.blocks_per_chunk)
        out = {k: v.sum() for k, v in stats.items() if k not in ("loss", "actor_loss")}
        out["loss"] = jnp.nanmean(stats["loss"])
        out["actor_loss"] = jnp.nanmean(stats["actor_loss"])
        out["epsilon"] = jnp.float32(self.noise_scale(ts.block - 1))  # the last block's scale
        out["env_steps"] = (ts.block * self.cfg.steps_per_block).astype(jnp.int32)
        out["curve"] = curve_counts(stats)
        return ts, out

    # -- the learned policy through the common contract ---------------------------
    def policy(self):
        """The deterministic actor (no noise) as a ``Policy``; its params are the actor's."""
        from rovernav.evaluation.policy import held_policy

        example = jnp.zeros(self.act_shape, jnp.float32)
        return held_policy("ddpg", self.greedy_action, self.cfg.action_repeat, example)


def make_train(config: DDPGConfig, env, env_params) -> DDPG:
    """The configured learner; ``.init``/``.train_chunk`` are pure and vmappable."""
    return DDPG(config, env, env_params)
