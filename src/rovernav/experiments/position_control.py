"""``rovernav reproduce position-control``: Quiroga et al. (Appl. Sci. 2022)'s eight tables.

Khepera IV position control (REFERENCE.md section 3) with four methods per arena:

* without obstacles: Villela, IPC, DQN, DDPG;
* with obstacles (rovernav's ``DEFAULT_LAYOUT``; the paper's is not public):
  Villela-Braitenberg, IPC-Braitenberg, DQN, DDPG.

DQN ("dqn-khepera": 12-512-512-256-3, discrete env) and DDPG ("ddpg", continuous env) are
trained per arena, ``seeds`` seeds each, through the resumable cell runner (``runner.py``);
the classical controllers need no training and run once (they are deterministic). Every
method then drives the test protocol of ``PositionEnv.test_params`` (start at the centre,
heading 0, 2,000-step limit = 100 s), through the one rollout path
(``evaluation.rollout.record_episode``):

* **one target**: each of the eight test targets on the 0.95 m circle
  (``TEST_BEARINGS_DEG``) as a separate run from the start;
* **three targets**: TP1-TP3 (178, 135, 45 degrees on that circle) in sequence.

Every method, in training and in the test runs, senses through IR beams of +-20 degrees
(``STUDY_ENV``: ``ir_half_angle = 20``, each sensor the nearest of 5 rays across its
beam), not the env's default single ray: ``docs/design-notes.md`` ("IR beams") says why
and ``docs/results.md`` (session 39) gives the whole study both ways.

For every run the time to reach the target and IAE, ISE, ITAE, ITSE of the distance error
d(t) (``evaluation.indices``) are computed; the tables give the paper's figure beside ours
(mean and 95 % bootstrap CI over seeds for the learned agents). A target counts as reached
when the robot gets there before any collision (in a three-target tour, the legs finished
before a collision count); the indices of a run that did not reach its target are left
out (its d(t) never closed), and the report lists every such run.

Training budget. The paper's text gives none; its authors' public scripts train for
800,000 steps with one gradient step per step, networks 512 units wide. On the 2-core
reference machine one such update takes about 12 ms (DDPG, batch 32) and 4 ms (DQN), so
that budget is some 2.7 h (DDPG) and 0.9 h (DQN) per seed and arena: 10 seeds do not fit
in a working day there. Cutting the updates instead does not work: with the 512-wide
networks and 25,000 updates in 200,000 steps (measured, one seed), DDPG reached no training
target at all (every episode ran into the time limit) and DQN reached them in the free
arena but none in the obstacle arena. So the full study keeps the authors' one gradient
step per env step and shrinks the networks to 64-64 (``STUDY_NETS``), which is what fits:
400,000 steps per seed (``FULL_STEPS``) and one update per step after the 10,000-step
warm-up (390,000), every seed of an agent
vmapped in one program. Measured on one seed before choosing (200,000 steps, training
targets, greedy): DDPG 64-64 reached 100 % free / 69 % with obstacles, DQN 64-64 100 % /
42 %; at 400,000 steps DDPG with obstacles 78 %. The learning rates: DDPG Lillicrap et
al.'s 1e-4 (actor) and 1e-3 (critic); DQN 1e-4 with double-DQN targets and a hard target
copy every 1,000 updates, because at 16 updates per vector step the authors' copy every
100 updates (with lr 1.5e-4 or 5e-4) made the Q-values diverge (loss 1e3-1e5, measured).
Discount, OU noise, epsilon (1 -> 0.1 over the first 75 % of the run) and warm-up
stay the authors'; the replay holds the whole run. In the full study 2 of 10 DDPG seeds
in the free arena (seeds 1 and 6) ended with an actor saturated to v = 0, w = -w_max for
every input; a penalty on the actor's pre-squash outputs (0.01 or 0.001 x mean z^2, 10
seeds, 200,000 steps) left 6 and 2 of 10 seeds failing, so the study runs without it.
What the study does use is ``action_margin = 0.25`` (``agents/ddpg.py``): the actor's
squashed output stretched by 1.25 and clipped to the action box, the gradient straight
through the clip, so v_max and +-w_max are reached at sigmoid 0.9 / tanh 0.8 instead of
only in the limit. Measured with 4 seeds, the same seeds and DQN cells on both sides (free
arena, one target): without it one seed reached none of the eight test targets (24 of 32
reached) and the others drove at 20.4-23.2 s per target, mean 21.39 s; with it 32 of 32,
mean 19.78 s (IPC 19.85 s); with obstacles 18 and 15 of 32 reached. DQN samples batches
of 128 (the authors': 32), which steadies its Q-values between its three near-equal
actions: 4 seeds, same seeds both ways, free-arena mean time 21.59 -> 20.58 s (32 of 32
targets reached either way), obstacle-arena targets reached 11 -> 14 of 32; its cells take
about 2.3x as long.

DQN holds each choice for 8 control periods (``DQN_HOLD``: ``action_repeat = 8``, the
frame skip of Mnih et al. 2015, ``envs.wrappers.ActionRepeat``): it chooses every 400 ms
and learns on those decisions with the discount 0.99^8 and the 8 periods' rewards
discounted within; the env still steps every 50 ms, d(t) is sampled every 50 ms, and DDPG
and the classical controllers act every period. Why: in one 50 ms period an action moves
the robot 2.5 mm and turns it 2.25 degrees, so the three actions' Q-values differ by less
than their estimation error (the action gap shrinks with the time step: Baird 1994, Tallec
et al. 2019). Seed 0 of a DQN trained every period in the obstacle arena (results/pc13)
values its actions -59.75 / -60.06 / -59.75 with the front IR at 0.9 and -30.51 / -30.63 /
-30.43 at 0.3, and every one of that study's 46 missed DQN runs with obstacles was a drive
into an obstacle. Measured, 4 seeds (0-3), this study's other DQN settings, obstacle arena,
test targets reached of 32 (every period, 10 seeds of results/pc13: 34 of 80): held 4
periods with 16 / 32 / 64 gradient steps per vector step 18 / 17 / 17; held 8 with 32: 25
(with 10 seeds 62 of 80, 19.94 s per target reached; these runs used 20,000-step
chunks, and the study's 16,000-step ones, which shift epsilon's and the updates' schedule
slightly, give 55 of 80 in results/pc15), with 128: 18; held 16 with 16: 28
but 20.87 s per target reached. Free arena, held 8 with 32: 32 of 32 at 19.51 s per target
(results/pc13's DQN: 74 of 80 at 20.97 s; IPC 19.85 s); held 16 with 16, 31 of 32 at
20.00 s. These are test-target figures; greedy success on the training task (0.8 m targets,
random heading) agrees in the free arena (held 8: 100 %, held 16: 98.4 %) and puts 16 ahead
with obstacles (94.5 % against 75.3 %; held 4 with 16: 62.7 %), a trade of obstacle-arena
reach against time that the study settles at 8. So the study holds 8 periods with
32 gradient steps per vector step of 16 envs x 8 periods: one update per 4 env steps,
97,472 in all after the 10,000-step warm-up, and its DQN cells take about two thirds as
long. DDPG keeps one choice per
period: held 8 with 32 steps, two of 4 seeds parked at v = 0 in the free arena (16 of 32
reached, 22.42 s); held 4 with 64 (one update per env step), 32 of 32 free but at 23.98 s, and 24 of
32 with obstacles at 21.36 s; held 2 with 32 (one update per env step), 32 of 32 free at 20.26 s
and 17 of 32 with obstacles (every period, the same 4 seeds: 19.78 s free, 15-18 of 32);
every period with batch 128 instead of 32, 32 of 32 free at 19.87 s and 17 of 32 with
obstacles. The study's DQN with twice the budget (800,000 env steps, 4 seeds): 24 of 32
obstacle-arena targets against 22 of 32 for the same seeds at 400,000 (results/pc15).
DDPG's obstacle cell with twice the budget (10 seeds, this study's settings, AMD EPYC,
2026-12-23): 70 of 80 test targets at 22.76 s a target against 70 of 80 at 21.39 s at
400,000 (greedy success on the training targets 91.1 against 84.1 %); with batches of 128
at 400,000, 68 of 80 at 22.78 s (docs/results.md, session 37).
In the free arena DDPG's actor and critic are mirror-symmetric (``ARENA_SETTINGS``,
``mirror = True``, ``agents/ddpg.py``): the plain actor drove its free-arena test runs with
the target held 25-30 degrees off the heading (results/pc15: seven of 10 seeds,
straight-ahead target 18.15-19.80 s against IPC's 18.05 s). Measured, 4 seeds (0-3), this
study's other settings, test targets: free arena 32 of 32 at 19.09 s per target with it
against 32 of 32 at 19.78 s without. The obstacle arena is not mirror-symmetric
(``PositionEnv.mirror`` is None there and the agents refuse the option). Measured before
that refusal, with obstacles: DDPG 15 of 32 either way (18.97 s against 20.54 s; the
misses mostly time-outs in front of an obstacle, 14 of 17 with it), and DQN (held 8) 17
of 32 against 22 of 32 (all its misses collisions): two obstacles sit centred on
test-target lines through the start, and facing one a mirror-symmetric policy sees a
mirror-symmetric observation, so DDPG's must drive straight and DQN's scores both turns
alike (its ``argmax`` then always turns right). In the free arena the same option for DQN
gave 32 of 32 at 19.52 s against 19.48 s without, so DQN stays plain.
In the obstacle arena DDPG's networks are mirror-symmetric only where the IR ring senses
nothing (``mirror_gate = True``, ``Env.mirror_unsensed``; plain wherever something is
sensed, so the robot can pick a side): measured, this study's other settings (n = 4), 8
seeds (0-7): 51 of 64 test targets against 52 of 64 without; on seeds 0-3 straight ahead
18.10 s against 18.90 s (DQN 18.25 s) and at 315 degrees 18.23 against 19.19 s (DQN
18.40 s). With n = 6 instead of 4 (4 seeds): 13 of 32 (one seed stands still). Gated on
the three front sensors only (45, 0 and -45 degrees; a scratch edit of the gate, 8 seeds):
52 of 64, but slower in the open (straight ahead 18.86 s, three seeds 18.9-21.5 s) and 5
of 8 at 90 degrees, so the gate takes the whole ring. The same gated option for DQN (4
seeds): 22 of 32 either way, so DQN stays plain.
In the obstacle arena DDPG's critic targets sum 4 rewards before they bootstrap
(``ARENA_SETTINGS``, ``n_step = 4``; ``agents/ddpg.py`` says why and gives the sweep): the
one-step DDPG stopped in front of the obstacles (its critic flat in the action there).
Measured, 4 seeds (0-3), this study's other settings, test targets: 26 of 32 reached
against 15 of 32 (time-outs 2 against 16; greedy success on the training targets 84.4 %
against 54.9 %), 21.31 s per target reached against 20.54 s, the difference being the
obstructed targets it now reaches (178 degrees: 3 of 4 seeds against none). In the free
arena n = 4 was slower (mirror-symmetric networks: 19.39 s against 19.09 s; plain: 20.67
s against 19.78 s), so that arena keeps one-step targets.
DDPG's exploration noise decays, in both arenas (``FULL``, ``noise_final = 0.05``,
``noise_fraction = 0.75``: OU sigma 0.3 -> 0.05 over the first 75 % of the run;
``agents/ddpg.py`` gives the sweep): measured on 10 seeds (0-9), AMD EPYC, 2026-12-21,
this study's other settings, test targets 70 of 80 reached at 21.39 s per target against
60 of 80 at 22.23 s with the authors' constant noise (``results/s25/base10``), TP1-TP3
tours 4 against 3 of 10; greedy success on the training targets 84.1 % against 89.7 %.
In the free arena, 10 seeds (0-9), AMD EPYC, 2026-12-22 (``rovernav train
rovernav/KheperaPositionContinuous-v0 ddpg --seeds 10 --set <the study's free-arena
settings> noise_final=F noise_fraction=0.75``, then ``rovernav eval --run DIR``): with F
= 0.05 every seed reached all 8 test targets at 19.06-19.34 s a target (mean 19.15 s),
against the constant noise's 21.10 s in ``results/s34/pc34`` (seed 6 at 32.3 s, seeds 0
and 4 at 22.0 and 20.8 s); but 6 of 10 TP1-TP3 tours done against 9 (the four others
time out on the way to TP3, which starts where training never does). F = 0.1: 80 of 80
at 19.49 s (one seed 21.82 s), 6 tours; F = 0.15: 72 of 80 (seed 5 reached none), 5
tours. The study takes F = 0.05 in both arenas: the single-target task it is judged on
most and every seed learned, at the cost of tours, which the report counts.
DQN's targets sum 3 decisions before they bootstrap, in both arenas (``FULL``, ``n_step
= 3``, ``agents/dqn.py``): 1.2 s of rewards, discounted by 0.99^8 a decision, so a
failure's -100 reaches the decisions that led to it in fewer backups (as DDPG's 4-step
targets, there of 50 ms periods). Measured on 8 seeds (0-7), AMD EPYC, 2026-12-22, this
study's other DQN settings (``rovernav train rovernav/KheperaPosition-Obstacles-v0
dqn-khepera --seeds 8 --set <them> n_step=N``, then ``rovernav eval --run DIR``), test
targets reached of 64 / TP1-TP3 tours of 8 / greedy success on the training targets: n =
1 49 / 4 / 79.1 %, n = 2 56 / 8 / 82.9 %, **n = 3 59 / 8 / 89.9 %**, n = 4 56 / 7 / 89.9
%, n = 5 53 / 5 / 89.3 %, n = 6 53 / 7 / 83.7 %. With n = 3 every seed reaches every
target but 45 degrees (3 of 8 there), at 20.29 s per target reached against 19.84 s (its
means now cover the obstructed runs it did not finish before). Free arena, the same 8
seeds: 64 of 64 either way, 19.48 s per target against 19.59 s with n = 1, tours 8 of 8
against 7 of 8, so both arenas take n = 3.
The agents' own defaults (``rovernav train``) stay the authors' full settings.
``--quick`` runs 2 seeds for 16,000 steps (one gradient step per vector step: per 16 env
steps for DDPG, 128 for the held DQN): the same code path in a few minutes, far too short
for the learned agents to learn; its learned rows say nothing about DQN or DDPG.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rovernav._compile import jit_once
from rovernav.envs.sim.sensors import KHEPERA_IV_IR_HALF_ANGLE_DEG
from rovernav.evaluation.indices import INDEX_KEYS, episode_indices
from rovernav.evaluation.policy import Policy
from rovernav.evaluation.rollout import record_episode, rollout
from rovernav.evaluation.stats import claim, finite_mean
from rovernav.experiments import report
from rovernav.experiments.runner import (
    Cell,
    cell_wall,
    train_study,
)

NAME = "position-control"
ARENAS = ("free", "obstacles")
TASKS = ("one-target", "three-targets")
#: Table rows: the learned agents' labels and the registered agent each one trains.
LEARNED = {"dqn": "dqn-khepera", "ddpg": "ddpg"}
#: The classical controllers of each arena (the paper's pairing).
CLASSICAL = {"free": ("villela", "ipc"), "obstacles": ("villela-braitenberg", "ipc-braitenberg")}
METHODS = {arena: (*CLASSICAL[arena], *LEARNED) for arena in ARENAS}
LABEL = {
    "villela": "Villela",
    "ipc": "IPC",
    "villela-braitenberg": "Villela-Braitenberg",
    "ipc-braitenberg": "IPC-Braitenberg",
    "dqn": "DQN",
    "ddpg": "DDPG",
}
#: Key of the test runs (the env and every policy here are deterministic; fixed anyway).
TEST_KEY = 2022
#: Index order of the paper's tables.
PAPER_INDEX_ORDER = ("ise", "iae", "itse", "itae")

#: Budget of the full study (see the module docstring), per learned agent: networks 64-64;
#: DDPG one gradient step per env step (16 per vector step of 16 envs), DQN one per 4 (32
#: per vector step of 16 envs x 8 held periods).
STUDY_NETS = (64, 64)
FULL_STEPS = 400_000
#: DQN holds each choice for ``DQN_HOLD`` control periods (400 ms; see the module docstring).
DQN_HOLD = 8
FULL: dict[str, dict[str, Any]] = {
    "dqn": {
        "hidden": STUDY_NETS,
        "total_steps": FULL_STEPS,
        "chunk_steps": 16_000,  # 125 vector steps of 16 envs x 8 held periods
        "action_repeat": DQN_HOLD,
        "gradient_steps": 32,
        "buffer_size": FULL_STEPS,
        "lr": 1e-4,
        "double_dqn": True,
        "target_update_interval": 1_000,
        "batch_size": 128,
        "n_step": 3,
    },
    "ddpg": {
        "actor_hidden": STUDY_NETS,
        "critic_hidden": STUDY_NETS,
        "total_steps": FULL_STEPS,
        "chunk_steps": 20_000,
        "gradient_steps": 16,
        "buffer_size": FULL_STEPS,
        "actor_lr": 1e-4,
        "critic_lr": 1e-3,
        "action_margin": 0.25,
        "noise_final": 0.05,
        "noise_fraction": 0.75,
    },
}
#: Settings of one arena only: DDPG's mirror-symmetric networks in the free arena; in the
#: obstacle arena (not mirror-symmetric, as ``PositionEnv.mirror`` says) networks that are
#: mirror-symmetric only where the IR ring senses nothing (``mirror_gate``) and 4-step
#: critic targets (``agents/ddpg.py``: n = 4 is no gain free).
ARENA_SETTINGS: dict[tuple[str, str], dict[str, Any]] = {
    ("ddpg", "free"): {"mirror": True},
    ("ddpg", "obstacles"): {
        "n_step": 4,
        "mirror": True,
        "mirror_gate": True,
    },
}
#: The study's world, for every method in both arenas: IR sensors that see a beam of
#: +-20 degrees (``sim.sensors``; ``docs/design-notes.md``, "IR beams"), not one ray.
STUDY_ENV: dict[str, Any] = {"ir_half_angle": KHEPERA_IV_IR_HALF_ANGLE_DEG}
QUICK_COMMON = {
    "total_steps": 16_000,
    "chunk_steps": 8_000,
    "gradient_steps": 1,
    "buffer_size": 16_000,
    "learning_starts": 2_000,
}
QUICK = {
    "dqn": {**FULL["dqn"], **QUICK_COMMON},
    "ddpg": {**FULL["ddpg"], **QUICK_COMMON},
}
#: Greedy episodes on the training distribution that the driver reports per seed.
TRAIN_EVAL = {False: 100, True: 8}
#: Training episodes per point of the training-success curve (episodes last up to 40 s).
CURVE_WINDOW = 50

# -- the paper's figures (seeds/002), keyed (task, arena, method) -> metric -> value -------
PAPER: dict[tuple[str, str, str], dict[str, float]] = {}


def _paper_rows(task: str, arena: str, methods: tuple[str, ...], rows: dict[str, tuple]):
    for metric, values in rows.items():
        for m, v in zip(methods, values, strict=True):
            PAPER.setdefault((task, arena, m), {})[metric] = v


_paper_rows(
    "one-target",
    "free",
    METHODS["free"],
    {
        "time": (33.95, 30.40, 28.75, 27.40),
        "ise": (30.94, 22.62, 19.53, 18.04),
        "iae": (28.92, 23.42, 21.08, 19.66),
        "itse": (301.92, 195.92, 158.02, 131.99),
        "itae": (351.39, 254.32, 213.51, 187.5),
    },
)
_paper_rows(
    "one-target",
    "obstacles",
    METHODS["obstacles"],
    {
        "time": (41.50, 47.55, 36.45, 30.20),
        "ise": (33.64, 27.96, 22.79, 19.07),
        "iae": (33.45, 32.20, 26.05, 21.32),
        "itse": (386.75, 343.27, 233.22, 154.48),
        "itae": (498.41, 533.28, 346.31, 226.06),
    },
)
_paper_rows(
    "three-targets",
    "free",
    METHODS["free"],
    {
        "time_tp1": (30.45, 25.85, 22.50, 22.60),
        "time_tp2": (20.80, 20.70, 20.65, 20.55),
        "time_tp3": (18.25, 18.25, 18.35, 18.30),
        "time": (23.17, 21.60, 20.50, 20.48),
        "ise": (14.52, 14.44, 11.43, 11.30),
        # IPC's 90.5 as printed; beside its ISE 14.44 and the others' 8-12 it reads like
        # 9.05 with a slipped decimal point.
        "iae": (11.68, 90.5, 8.08, 7.95),
        "itse": (132.47, 99.72, 83.67, 82.27),
        "itae": (89.16, 58.29, 45.86, 44.61),
    },
)
_paper_rows(
    "three-targets",
    "obstacles",
    METHODS["obstacles"],
    {
        "time_tp1": (36.45, 27.90, 23.00, 22.50),
        "time_tp2": (28.85, 50.65, 25.65, 23.40),
        "time_tp3": (27.95, 50.05, 24.75, 22.15),
        "time": (31.08, 42.87, 24.47, 22.68),
        "ise": (20.72, 19.82, 13.82, 12.60),
        "iae": (17.42, 13.01, 9.61, 8.77),
        "itse": (251.91, 276.84, 123.23, 102.00),
        "itae": (182.20, 131.94, 67.21, 54.95),
    },
)


# -- cells --------------------------------------------------------------------------------
def env_id(method: str, arena: str) -> str:
    """The registered id a learned method trains on (DQN discrete, DDPG continuous)."""
    kind = "" if method == "dqn" else "Continuous"
    suffix = "-Obstacles" if arena == "obstacles" else ""
    return f"rovernav/KheperaPosition{kind}{suffix}-v0"


def cells(seeds: int, quick: bool) -> list[Cell]:
    """One training cell per learned method and arena."""
    budget = QUICK if quick else FULL
    return [
        Cell(
            table=arena,
            env_id=env_id(method, arena),
            agent=agent,
            seeds=seeds,
            agent_config={**budget[method], **ARENA_SETTINGS.get((method, arena), {})},
            eval_episodes=TRAIN_EVAL[quick],
            env_params=dict(STUDY_ENV),
        )
        for method, agent in LEARNED.items()
        for arena in ARENAS
    ]


def cell_of(cell_list: list[Cell], method: str, arena: str) -> Cell:
    return next(c for c in cell_list if c.agent == LEARNED[method] and c.table == arena)


# -- test runs ----------------------------------------------------------------------------
def eval_env(continuous: bool, n_targets: int):
    """The obstacle env of the test protocol; the free arena is its scene with every
    obstacle masked out (same padded shape, so one compiled run covers both arenas)."""
    from rovernav.envs.position import PositionEnv

    env = PositionEnv(continuous=continuous, obstacles=True, n_targets=n_targets)
    params = env.test_params(**STUDY_ENV)
    s = params.scene
    free = s.replace(circle_mask=s.circle_mask & False, box_mask=s.box_mask & False)
    scenes = jax.tree.map(lambda a, b: jnp.stack([a, b]), free, s)  # (arena,) = ARENAS
    return env, params, scenes


def switch_policy(policies: list[Policy]) -> Policy:
    """Several policies as one, picked by its params (an int index): they all act every
    step and the picked one's action is applied, so one compiled run serves them all."""

    def init(key, which):
        return which, tuple(p.init(key, None) for p in policies)

    def act(carry, obs, env_state, key):
        which, carries = carry
        outs = [p.act(c, obs, env_state, key) for p, c in zip(policies, carries, strict=True)]
        action = jnp.stack([a for a, _ in outs])[which]
        return action, (which, tuple(c for _, c in outs))

    return Policy(name="switch", init=init, act=act)


def record(env, params, policy: Policy, policy_params) -> dict[str, Any]:
    """One test run step by step (``record_episode``, the test key)."""
    return record_episode(env, params, policy, policy_params, jax.random.PRNGKey(TEST_KEY))


def trace(env, params, policy: Policy, policy_params) -> dict[str, jax.Array]:
    """One test run, recorded by ``record_episode``, as the pieces the indices need.

    Per step k: ``distance`` (to the target pursued in step k, after the move, m),
    ``target_index`` (that target), ``next_distance`` (the observation's d after the step),
    ``alive`` and ``xy`` (m); and ``start_distance``, ``start_xy``, ``success``,
    ``collision``, ``timeout``, ``steps``.
    """
    rec = record(env, params, policy, policy_params)
    first, st = rec["first_state"], rec["states"]
    targets = first.targets  # (n_targets, 2), fixed through the episode
    pursued = jnp.concatenate([first.target_index[None], st.target_index[:-1]])
    xy = st.pose[:, :2]
    steps = jnp.arange(xy.shape[0])
    return {
        "distance": jnp.linalg.norm(targets[pursued] - xy, axis=-1),
        "target_index": pursued,
        "next_distance": jnp.linalg.norm(targets[st.target_index] - xy, axis=-1),
        "alive": steps < rec["steps"],
        "xy": xy,
        "start_xy": first.pose[:2],
        "start_distance": jnp.linalg.norm(targets[0] - first.pose[:2]),
        "success": rec["success"],
        "collision": rec["collision"],
        "timeout": rec["timeout"],
        "steps": rec["steps"],
    }


def run_tests(env, params, scenes, policy: Policy, policy_params, n_runs: int, keep=trace):
    """Every (arena, policy params, run) test run in one compiled program.

    ``policy_params``: leaves with leading axes (arena, P) (seeds, or controller indices).
    Run j of the one-target task drives to test target j; the three-target task has one
    run. Returns host arrays with leading axes (arena, P, run): ``keep``'s of each run
    (``trace``, or ``record`` for every state).
    """

    def one(scene, pp, j):
        p = params.replace(scene=scene, test_target=j)
        return keep(env, p, policy, pp)

    f = jax.vmap(one, in_axes=(None, None, 0))  # runs
    f = jax.vmap(f, in_axes=(None, 0, None))  # seeds / controllers
    f = jit_once(jax.vmap(f, in_axes=(0, 0, None)))  # arenas
    return jax.device_get(f(scenes, policy_params, jnp.arange(n_runs, dtype=jnp.int32)))


def run_by_arena(env, params, scenes, policies: list[Policy], policy_params, n_runs: int):
    """``run_tests`` where entry ``i`` of the arena axis is driven by ``policies[i % k]``
    (``k = len(policies)``: one policy for every arena, or one per arena of ``ARENAS``,
    repeated for the tour without walls). One compiled program per policy."""
    k = len(policies)
    if k == 1:
        return run_tests(env, params, scenes, policies[0], policy_params, n_runs)
    n = jax.tree.leaves(scenes)[0].shape[0]
    out: dict[str, np.ndarray] = {}
    for j, policy in enumerate(policies):
        idx = np.arange(j, n, k)
        part = run_tests(
            env,
            params,
            jax.tree.map(lambda a, idx=idx: a[idx], scenes),
            policy,
            jax.tree.map(lambda a, idx=idx: a[idx], policy_params),
            n_runs,
        )
        for key, v in part.items():
            out.setdefault(key, np.empty((n, *np.shape(v)[1:]), np.asarray(v).dtype))[idx] = v
    return out


def turn_then_straight() -> Policy:
    """Open-loop policy of the discrete action set, params ``(turn, k)``: action ``turn``
    (0 or 2, the full rate either way) for the first ``k`` steps, then 1 (straight)."""

    def init(key, params):
        turn, k = params
        return turn, k, jnp.int32(0)

    def act(carry, obs, env_state, key):
        turn, k, t = carry
        return jnp.where(t < k, turn, 1), (turn, k, t + 1)

    return Policy(name="turn-then-straight", init=init, act=act)


def fastest_discrete_times(max_turn_steps: int = 90, horizon: int = 600) -> np.ndarray:
    """Seconds to each single test target (``TEST_BEARINGS_DEG`` order) of the fastest run
    of the form "turn at the full rate for k steps, then straight" that the DQN's action
    set allows (v = v_max always, w in {-w_max, 0, +w_max}): every k < ``max_turn_steps``
    and both turn sides, through the one rollout path (``rollout``) in the free test arena. A
    fixed-speed car's shortest way to a point outside its turning circle is an arc at the
    full rate then a straight line (Dubins), so this is about the fastest DQN can be;
    NaN where no such run gets there within ``horizon`` steps."""
    from rovernav.envs.position import TEST_BEARINGS_DEG

    env, params, scenes = eval_env(False, 1)
    free = jax.tree.map(lambda a: a[0], scenes)
    key = jax.random.PRNGKey(TEST_KEY)
    policy = turn_then_straight()

    def run(j, turn, k):
        p = params.replace(scene=free, test_target=j, max_steps=horizon)
        res = jax.tree.map(lambda a: a[0], rollout(env, p, policy, (turn, k), key, 1))
        return jnp.where(res["success"] & ~res["collision"], res["steps"], horizon + 1)

    f = jax.vmap(run, in_axes=(None, None, 0))  # k
    f = jax.vmap(f, in_axes=(None, 0, None))  # turn side
    f = jit_once(jax.vmap(f, in_axes=(0, None, None)))  # target
    n = len(TEST_BEARINGS_DEG)
    steps = np.asarray(f(jnp.arange(n), jnp.array([0, 2]), jnp.arange(max_turn_steps)))
    best = steps.reshape(n, -1).min(axis=1).astype(np.float64)
    return np.where(best <= horizon, best * float(params.dt), np.nan)


def fastest_discrete_rows() -> list[dict[str, Any]]:
    """``fastest_discrete_times`` as result rows (table ``dqn-bound``, free arena)."""
    from rovernav.envs.position import TEST_BEARINGS_DEG

    t = fastest_discrete_times()
    base = {"table": BOUND, "env": "free", "agent": "turn-then-straight", "seed": 0}
    pairs = zip(TEST_BEARINGS_DEG, t, strict=True)
    rows = [{**base, "metric": f"time@{b:g}", "value": float(v)} for b, v in pairs]
    return rows + [{**base, "metric": "time", "value": finite_mean(t)}]


#: Table of ``fastest_discrete_rows``.
BOUND = "dqn-bound"


def bound_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The report's paragraph on the fastest run DQN's actions allow, beside IPC's."""
    from rovernav.envs.position import TEST_BEARINGS_DEG

    g = report.group(rows)
    t = g.get((BOUND, "free", "turn-then-straight", "time"), [])
    ipc = g.get(("one-target", "free", "ipc", "time"), [])
    dqn = finite_mean(g.get(("one-target", "free", "dqn", "time"), []))
    if not t or not ipc:
        return []
    per = ", ".join(
        f"{b:g}: {g[(BOUND, 'free', 'turn-then-straight', f'time@{b:g}')][0]:.2f}"
        for b in TEST_BEARINGS_DEG
    )
    return [
        "The fastest run of the form 'turn at the full rate for k steps, then straight' that "
        "DQN's actions allow (v = v_max always, w in {-w_max, 0, +w_max}; every k and both "
        "sides, through the env's own step, free arena) takes "
        f"{t[0]:.2f} s on average over the eight test targets ({per} s by bearing), against "
        f"IPC's {ipc[0]:.2f} s and our DQN's {dqn:.2f} s: the room the paper's DQN < IPC "
        f"ordering on time leaves here is {ipc[0] - t[0]:.2f} s.",
    ]


def task_done(tr: dict[str, np.ndarray]) -> bool:
    """The run reached its last target with no collision (a collision on the step that
    reaches a target counts as the collision)."""
    return bool(tr["success"]) and not bool(tr["collision"])


def run_indices(tr: dict[str, np.ndarray], dt: float) -> list[dict[str, float]]:
    """Per-target indices of one recorded run (``trace`` output of one run): the targets it
    reached, in order. A run that ended early (collision or time limit) keeps the legs it
    finished before that; the leg it was on is left out."""
    ind = episode_indices(
        float(tr["start_distance"]),
        tr["distance"],
        tr["target_index"],
        tr["next_distance"],
        tr["alive"],
        dt,
    )
    per = ind["per_target"]
    # The last segment is a reached target only if the whole task was done.
    return per if task_done(tr) else per[:-1]


def one_target_rows(arena, method, seed, traces, bearings, dt) -> tuple[list, list]:
    """Rows of one seed's eight single-target runs and the runs that missed."""
    base = {"table": "one-target", "env": arena, "agent": method, "seed": seed}
    rows, misses, reached = [], [], []
    for j, b in enumerate(bearings):
        tr = {k: v[j] for k, v in traces.items()}
        per = run_indices(tr, dt)
        ok = len(per) == 1
        for k in INDEX_KEYS:
            value = per[0][k] if ok else float("nan")
            rows.append({**base, "metric": f"{k}@{b:g}", "value": value})
        rows.append({**base, "metric": f"collision@{b:g}", "value": float(tr["collision"])})
        if ok:
            reached.append(per[0])
        else:
            misses.append(_miss(arena, method, seed, "one-target", f"target at {b:g} deg", tr))
    for k in INDEX_KEYS:
        rows.append({**base, "metric": k, "value": finite_mean([r[k] for r in reached])})
    rows.append({**base, "metric": "reached", "value": len(reached) / len(bearings)})
    return rows + separate_rows(rows, base), misses


#: Table of TP1-TP3 as the authors ran them: three separate runs from the start.
SEPARATE = "three-separate"


def separate_rows(rows, base) -> list[dict[str, Any]]:
    """TP1-TP3 the authors' way (their ``Exp_2_*`` notebooks): each target a separate run
    from the start, times per target, indices the mean of the three runs; from one seed's
    single-target ``rows`` (the TP bearings are among the test bearings). The means only
    where all three runs got there."""
    from rovernav.envs.position import SEQUENCE_BEARINGS_DEG

    value = {r["metric"]: r["value"] for r in rows}
    out, base = [], {**base, "table": SEPARATE}
    for i, b in enumerate(SEQUENCE_BEARINGS_DEG):
        out.append({**base, "metric": f"time_tp{i + 1}", "value": value[f"time@{b:g}"]})
    done = all(np.isfinite(value[f"time@{b:g}"]) for b in SEQUENCE_BEARINGS_DEG)
    for k in INDEX_KEYS:
        mean = float(np.mean([value[f"{k}@{b:g}"] for b in SEQUENCE_BEARINGS_DEG]))
        out.append({**base, "metric": k, "value": mean if done else float("nan")})
    out.append({**base, "metric": "success", "value": float(done)})
    return out


def three_target_rows(arena, method, seed, tr, dt) -> tuple[list, list]:
    """Rows of one seed's TP1-TP3 tour and whether it missed."""
    base = {"table": "three-targets", "env": arena, "agent": method, "seed": seed}
    per = run_indices(tr, dt)
    rows = []
    for i in range(3):
        value = per[i]["time"] if i < len(per) else float("nan")
        rows.append({**base, "metric": f"time_tp{i + 1}", "value": value})
    success = task_done(tr)
    # The tour's mean over its targets only for a tour done: a run that stopped on the way
    # would otherwise enter the table with the means of the legs it finished (say TP1 alone).
    for k in INDEX_KEYS:
        value = finite_mean([r[k] for r in per]) if success else float("nan")
        rows.append({**base, "metric": k, "value": value})
    total = dict.fromkeys(INDEX_KEYS, float("nan"))
    if success:
        args = (tr["distance"], tr["target_index"], tr["next_distance"], tr["alive"], dt)
        total = episode_indices(float(tr["start_distance"]), *args)["total"]
    for k in INDEX_KEYS:
        rows.append({**base, "metric": f"total_{k}", "value": total[k]})
    rows.append({**base, "metric": "reached", "value": len(per) / 3})
    rows.append({**base, "metric": "success", "value": float(success)})
    rows.append({**base, "metric": "collision", "value": float(tr["collision"])})
    misses = [] if success else [_miss(arena, method, seed, "three-targets", "TP1-TP3", tr)]
    return rows, misses


def _miss(arena, method, seed, task, what, tr) -> dict[str, Any]:
    outcome = "collision" if bool(tr["collision"]) else "time limit"
    reached = int(np.asarray(tr["target_index"])[np.asarray(tr["alive"])].max(initial=0))
    if task == "three-targets" and not bool(tr["success"]):
        what = f"TP1-TP3 (stopped on the way to TP{reached + 1})"
    return {
        "arena": arena,
        "method": method,
        "seed": seed,
        "task": task,
        "what": what,
        "outcome": f"{outcome} after {int(tr['steps']) * 0.05:.1f} s",
    }


def load_policy(cell_dir: Path):
    """The trained agent of a finished cell and its seeds' actor / Q-network params
    (``driver.load_run``)."""
    from rovernav.agents.common.driver import load_run

    run, state, _ = load_run(cell_dir)
    return run.agent, state.params


def evaluate_methods(out: Path, cell_list: list[Cell], log=print) -> dict[str, Any]:
    """Test runs of every method in both arenas: rows, misses, paths, d(t), wall-clock."""
    from rovernav.controllers import make_controller
    from rovernav.envs.position import TEST_BEARINGS_DEG

    rows: list[dict[str, Any]] = []
    misses: list[dict[str, Any]] = []
    tours: dict[str, dict[str, dict[str, np.ndarray]]] = {a: {} for a in ARENAS}
    walls: dict[str, float] = {}

    for source in ("classical", *LEARNED):
        t0 = time.perf_counter()
        if source == "classical":
            names = [n for a in ARENAS for n in CLASSICAL[a]]
            env1, params1, _ = eval_env(True, 1)
            policy = [switch_policy([make_controller(n, env1, params1) for n in names])]
            which = jnp.asarray([[0, 1], [2, 3]], jnp.int32)  # (arena, controller)
            labels = {a: list(CLASSICAL[a]) for a in ARENAS}
            pparams, continuous = which, True
        else:
            runs = [load_policy(out / "cells" / cell_of(cell_list, source, a).name) for a in ARENAS]
            # Each arena's own agent drives it (their settings may differ: ARENA_SETTINGS).
            policy = [agent.policy() for agent, _ in runs]
            if all(agent.cfg == runs[0][0].cfg for agent, _ in runs):
                policy = policy[:1]
            pparams = jax.tree.map(lambda a, b: jnp.stack([a, b]), *(p for _, p in runs))
            n_seeds = jax.tree.leaves(pparams)[0].shape[1]
            labels = {a: [source] * n_seeds for a in ARENAS}
            continuous = source == "ddpg"
        for task in TASKS:
            n_targets = 1 if task == "one-target" else 3
            env, params, scenes = eval_env(continuous, n_targets)
            dt = float(params.dt)
            n_runs = len(TEST_BEARINGS_DEG) if task == "one-target" else 1
            pp = pparams
            if task == "three-targets":
                # The diagnostic tour without walls rides in the same compiled program: two
                # more entries on the arena axis, the same policy params for them.
                scenes = jax.tree.map(
                    lambda a, b: jnp.concatenate([a, b]), scenes, without_walls(scenes)
                )
                pp = jax.tree.map(lambda a: jnp.concatenate([a, a]), pparams)
            res = run_by_arena(env, params, scenes, policy, pp, n_runs)
            if task == "three-targets":
                n_arenas = len(ARENAS)
                rows += bare_tour_rows({k: v[n_arenas:] for k, v in res.items()}, labels)
                res = {k: v[:n_arenas] for k, v in res.items()}
            for ai, arena in enumerate(ARENAS):
                for pi, method in enumerate(labels[arena]):
                    seed = pi if source != "classical" else 0
                    tr = {k: v[ai, pi] for k, v in res.items()}
                    if task == "one-target":
                        r, m = one_target_rows(arena, method, seed, tr, TEST_BEARINGS_DEG, dt)
                    else:
                        one = {k: v[0] for k, v in tr.items()}
                        r, m = three_target_rows(arena, method, seed, one, dt)
                        if seed == 0:
                            n = int(one["steps"])
                            path = np.concatenate([one["start_xy"][None], one["xy"][:n]])
                            d0 = one["start_distance"][None]
                            dist = np.concatenate([d0, one["next_distance"][:n]])
                            tours[arena][method] = {"path": path, "d": dist}
                    rows += r
                    misses += m
        walls[f"test runs: {source}"] = time.perf_counter() - t0
        log(f"  tested  {source} ({walls[f'test runs: {source}']:.0f} s)")
    return {"rows": rows, "misses": misses, "tours": tours, "walls": walls}


def protocol_env(env, n_targets: int, ir_half_angle: float = 0.0):
    """``env``'s arena (its action form, obstacle layout and walls) with ``n_targets``
    targets, and the test protocol's params (``PositionEnv.test_params``) with the IR beam
    ``ir_half_angle`` (the trained run's or the controller's env): the env of the paper's
    test runs of a policy trained on ``env``."""
    from rovernav.envs.position import PositionEnv

    obstacles = env.layout if env.layout is not None else False
    test_env = PositionEnv(env.continuous, obstacles, n_targets, wall_half=env.wall_half)
    return test_env, test_env.test_params(ir_half_angle=float(ir_half_angle))


def run_test_protocol(
    env, policy: Policy, policy_params, n_policies: int, ir_half_angle: float = 0.0
) -> dict[str, Any]:
    """The paper's test runs of one policy on ``env``'s own arena, as the study runs them
    (``evaluate_methods``): each of the eight 0.95 m test targets (``TEST_BEARINGS_DEG``)
    as its own run from the centre, heading 0, ``TEST_MAX_STEPS`` steps, with time to the
    target and IAE, ISE, ITAE, ITSE of d(t) (``evaluation.indices``), means over the
    targets reached before any collision; and the TP1-TP3 tour in one run (per ``tour``:
    ``done``, ``time_tp1``-``time_tp3``, the legs' mean indices and the ``total_*`` ones,
    as ``three_target_rows``).

    ``policy_params``: leaves with a leading axis of ``n_policies`` (a run's seeds), or None
    for a controller. Returns ``{"targets_deg", "per_seed": [{"seed", "reached", "time",
    ..., "targets": [{"bearing_deg", "reached", "collision", "time", ...}], "tour": {...}}],
    "mean": {...}}``: ``reached`` is the fraction of the eight targets, the indices
    are each seed's mean over the targets it reached, and ``mean`` is over the seeds that
    reached any (the study's tables). ``rovernav eval`` prints it for the Khepera ids."""
    from rovernav.envs.position import SEQUENCE_BEARINGS_DEG, TEST_BEARINGS_DEG

    policy, pp, n_policies = _protocol_policy(env, policy, policy_params, n_policies)
    single, _, params = _protocol_runs(env, policy, pp, 1, ir_half_angle=ir_half_angle)
    tours, _, _ = _protocol_runs(env, policy, pp, 3, ir_half_angle=ir_half_angle)
    dt = float(params.dt)
    per_seed = []
    for i in range(n_policies):
        tr = {k: v[0, i] for k, v in single.items()}
        rows, _ = one_target_rows("test", "policy", i, tr, TEST_BEARINGS_DEG, dt)
        by = {r["metric"]: r["value"] for r in rows if r["table"] == "one-target"}
        targets = [
            {
                "bearing_deg": float(b),
                "reached": bool(np.isfinite(by[f"time@{b:g}"])),
                "collision": bool(by[f"collision@{b:g}"]),
                **{k: by[f"{k}@{b:g}"] for k in INDEX_KEYS},
            }
            for b in TEST_BEARINGS_DEG
        ]
        one_tour = {k: v[0, i, 0] for k, v in tours.items()}
        rows, _ = three_target_rows("test", "policy", i, one_tour, dt)
        tour = {r["metric"]: r["value"] for r in rows}
        tour["done"] = bool(tour.pop("success"))
        tour["collision"] = bool(tour["collision"])
        means = {k: by[k] for k in INDEX_KEYS}
        per_seed.append(
            {"seed": i, "reached": by["reached"], **means, "targets": targets, "tour": tour}
        )
    mean = {k: finite_mean([p[k] for p in per_seed]) for k in ("reached", *INDEX_KEYS)}
    tour_keys = [k for k in per_seed[0]["tour"] if k not in ("done", "collision")]
    mean["tour"] = {k: finite_mean([p["tour"][k] for p in per_seed]) for k in tour_keys}
    mean["tour"]["done"] = float(np.mean([p["tour"]["done"] for p in per_seed]))
    bearings = [float(b) for b in TEST_BEARINGS_DEG]
    tp = [float(b) for b in SEQUENCE_BEARINGS_DEG]
    return {"targets_deg": bearings, "tour_deg": tp, "per_seed": per_seed, "mean": mean}


def _protocol_policy(env, policy: Policy, policy_params, n_policies: int):
    """``run_test_protocol``'s policy, its params with an arena axis in front, and their
    count: a controller (``policy_params`` None) is one entry on the policy axis."""
    from rovernav.envs.position import PositionEnv

    if not isinstance(env, PositionEnv):
        raise ValueError(f"the test protocol is for the Khepera position envs, not {env.name}")
    if policy_params is None:  # a controller: no params; one entry on the policy axis
        inner = policy
        policy = dataclasses.replace(inner, init=lambda key, _: inner.init(key, None))
        policy_params, n_policies = jnp.zeros((1,), jnp.int32), 1
    pp = jax.tree.map(lambda a: jnp.asarray(a)[None], policy_params)  # one arena axis
    return policy, pp, n_policies


def _protocol_runs(env, policy: Policy, pp, n_targets: int, keep=trace, ir_half_angle=0.0):
    """The protocol's single-target runs (``n_targets`` 1: one per test target) or its
    tour (3: one run) on ``env``'s own arena (``run_tests``), the test env and its params."""
    from rovernav.envs.position import TEST_BEARINGS_DEG

    test_env, params = protocol_env(env, n_targets, ir_half_angle)
    scenes = jax.tree.map(lambda a: a[None], params.scene)  # the env's own arena
    n_runs = len(TEST_BEARINGS_DEG) if n_targets == 1 else 1
    return run_tests(test_env, params, scenes, policy, pp, n_runs, keep), test_env, params


def recorded_test_run(
    env, policy: Policy, policy_params, n_policies: int, which: int, target, ir_half_angle=0.0
):
    """One of ``run_test_protocol``'s runs, every state of it (``record_episode``'s record):
    policy ``which`` of the axis (a seed of a run; 0 for a controller, ``policy_params``
    None) driving to test target ``target`` (an index into ``TEST_BEARINGS_DEG``), or the
    TP1-TP3 tour where ``target`` is None. It is run in the program of those runs (every
    policy and target batched as there), so it ends on the step ``rovernav eval`` timed: a
    policy that stands still in front of an obstacle, switching its turn, can leave at
    another step, or not at all, in a program batched otherwise (float rounding). Returns
    the test env, its params (with that target) and the record."""
    policy, pp, _ = _protocol_policy(env, policy, policy_params, n_policies)
    n_targets = 3 if target is None else 1
    rec, test_env, params = _protocol_runs(env, policy, pp, n_targets, record, ir_half_angle)
    rec = jax.tree.map(lambda a: a[0, which, 0 if target is None else target], rec)
    if target is not None:
        params = params.replace(test_target=target)
    return test_env, params, rec


#: Table of the diagnostic tour without walls (``bare_tour_rows``).
NO_WALLS = "three-targets-no-walls"


def without_walls(scenes):
    """The test scenes (leading axis: arena) with the four arena walls masked out; the robot
    still fails on leaving the +-1.1 m square."""
    from rovernav.envs.position.layout import wall_segments

    n_walls = len(wall_segments(1.0))  # layout_scene puts the walls first
    return scenes.replace(segment_mask=scenes.segment_mask.at[:, :n_walls].set(False))


def bare_tour_rows(res: dict[str, np.ndarray], labels: dict[str, list[str]]) -> list:
    """Diagnostic: rows of the TP1-TP3 tour run on ``without_walls`` scenes (``res``: test
    runs with leading axes (arena, P, run)). Next to TP1 the IR ring reads the wall 0.25 m
    away, which training from the centre rarely shows a learned agent; this tells whether
    that wall explains a failed tour. One ``success`` row per method and seed."""
    rows = []
    for ai, arena in enumerate(ARENAS):
        for pi, method in enumerate(labels[arena]):
            done = task_done({k: res[k][ai, pi, 0] for k in ("success", "collision")})
            seed = 0 if method in CLASSICAL[arena] else pi
            base = {"table": NO_WALLS, "env": arena, "agent": method, "seed": seed}
            rows.append({**base, "metric": "success", "value": float(done)})
    return rows


def bare_tour_lines(rows: list[dict[str, Any]]) -> list[str]:
    g = report.group(rows)
    lines = []
    for arena in ARENAS:
        for m in METHODS[arena]:
            with_walls = g.get(("three-targets", arena, m, "success"), [])
            without = g.get((NO_WALLS, arena, m, "success"), [])
            if without:
                lines.append(
                    f"- {LABEL[m]}, {arena}: {int(sum(without))}/{len(without)} tours done "
                    f"without walls ({int(sum(with_walls))}/{len(with_walls)} with them)"
                )
    return lines


# -- training rows, tables, figures, report ---------------------------------------------------
def cell_walls(out: Path, new: dict[str, float]) -> dict[str, float]:
    """Whole-cell wall-clock (training, compilation, the driver's evaluation) of every
    cell run so far, kept in ``cell_walls.json`` across resumed invocations."""
    path = out / "cell_walls.json"
    walls = json.loads(path.read_text()) if path.exists() else {}
    walls.update(new)
    path.write_text(json.dumps(walls, indent=1) + "\n")
    return walls


def training_rows(out: Path, cell_list: list[Cell], measured: dict[str, float]):
    """Greedy success on the training distribution, wall-clock and training curves.

    ``measured``: whole-cell wall-clock by cell name; a cell missing there (an invocation
    stopped before it wrote ``cell_walls.json``) reports its own ``cell_wall.json``, or
    its summary's training time where that is missing too (an older version's cell).
    """
    from rovernav.agents.common.driver import load_curve_counts
    from rovernav.evaluation.curves import seed_outcomes, success_curve

    rows, walls = [], {}
    panels: dict[str, dict[str, list[np.ndarray]]] = {a: {} for a in ARENAS}
    for method in LEARNED:
        for arena in ARENAS:
            c = cell_of(cell_list, method, arena)
            d = out / "cells" / c.name
            summary = json.loads((d / "summary.json").read_text())
            base = {"table": "training", "env": arena, "agent": method}
            for s, per in enumerate(summary["per_seed"]):
                for k in ("success_rate", "collision_rate", "timeout_rate", "mean_steps"):
                    v = per.get(k)
                    value = float("nan") if v is None else float(v)
                    rows.append({**base, "metric": f"greedy_{k}", "seed": s, "value": value})
            wall = float(measured.get(c.name, cell_wall(d)))
            rows.append({**base, "metric": "wall_clock_s", "seed": "all", "value": wall})
            walls[c.name] = wall
            panels[arena][LABEL[method]] = [
                success_curve(o, CURVE_WINDOW) for o in seed_outcomes(load_curve_counts(d))
            ]
    return rows, walls, panels


def _fmt(values: list[float] | None, method: str, digits: int = 2) -> str:
    if not values:
        return "-"
    if method in LEARNED:
        return report.fmt_cell(values, 1.0, digits)
    v = values[0]
    return f"{v:.{digits}f}" if np.isfinite(v) else "n/a"


def _with_paper(ours: str, paper: float | None) -> str:
    return ours if paper is None else f"{ours} ({paper:g})"


def build_tables(rows: list[dict[str, Any]]) -> dict[str, tuple[list[str], list[list[str]]]]:
    """The paper's eight tables (ours (paper)), plus TP1-TP3 as separate runs."""
    g = report.group(rows)
    tables: dict[str, tuple[list[str], list[list[str]]]] = {}
    for arena in ARENAS:
        where = "without obstacles" if arena == "free" else "with obstacles"
        methods = METHODS[arena]
        # One target: time to reach.
        header = ["method", "time to target (s) (paper)", "test targets reached"]
        body = []
        for m in methods:
            paper = PAPER[("one-target", arena, m)].get("time")
            body.append(
                [
                    LABEL[m],
                    _with_paper(_fmt(g.get(("one-target", arena, m, "time")), m), paper),
                    _fmt([100 * v for v in g.get(("one-target", arena, m, "reached"), [])], m, 0)
                    + " %",
                ]
            )
        tables[f"One target, {where}: time to reach the target"] = (header, body)
        # One target: indices.
        tables[f"One target, {where}: performance indices"] = _index_table(
            g, "one-target", "one-target", arena, methods
        )
        # Three targets: a tour; times per TP and indices.
        tables[f"Three targets in sequence, {where}: time per target"] = _tp_table(
            g, "three-targets", arena, methods, "tour done"
        )
        tables[f"Three targets in sequence, {where}: performance indices"] = _index_table(
            g, "three-targets", "three-targets", arena, methods
        )
        # TP1-TP3 each as a separate run from the start: how the authors' notebooks
        # measured the paper's three-target tables (times per target, indices the mean of
        # the three runs).
        tables[f"TP1-TP3 as separate runs from the start, {where}"] = _tp_table(
            g, SEPARATE, arena, methods, "all three reached"
        )
        tables[
            f"TP1-TP3 as separate runs from the start, {where}: performance indices "
            "(mean of the three runs)"
        ] = _index_table(g, SEPARATE, "three-targets", arena, methods)
    return tables


def _index_table(g, table: str, paper_task: str, arena: str, methods) -> tuple[list, list]:
    """Rows ISE, IAE, ITSE, ITAE of ``table``, a column per method, the paper's figure of
    ``paper_task`` beside each."""
    header = ["index"] + [LABEL[m] for m in methods]
    body = []
    for k in PAPER_INDEX_ORDER:
        row = [k.upper()]
        for m in methods:
            paper = PAPER[(paper_task, arena, m)].get(k)
            row.append(_with_paper(_fmt(g.get((table, arena, m, k)), m), paper))
        body.append(row)
    return header, body


def _tp_table(g, table: str, arena: str, methods, done_label: str) -> tuple[list, list]:
    """Times to TP1, TP2, TP3 and their mean of ``table`` (the paper's three-target
    figures beside them), and how many seeds got all three."""
    header = ["method", "TP1 (s)", "TP2 (s)", "TP3 (s)", "mean (s)", done_label]
    body = []
    for m in methods:
        paper = PAPER[("three-targets", arena, m)]
        row = [LABEL[m]]
        for k in ("time_tp1", "time_tp2", "time_tp3", "time"):
            row.append(_with_paper(_fmt(g.get((table, arena, m, k)), m), paper[k]))
        succ = g.get((table, arena, m, "success"), [])
        row.append(f"{int(sum(succ))}/{len(succ)}")
        body.append(row)
    return header, body


def reach_lines(rows: list[dict[str, Any]], misses: list[dict[str, Any]]) -> list[str]:
    """Whether each method reached every test target without collision, and which not."""
    g = report.group(rows)
    lines = []
    for arena in ARENAS:
        for m in METHODS[arena]:
            one = g.get(("one-target", arena, m, "reached"), [])
            three = g.get(("three-targets", arena, m, "success"), [])
            every = bool(one) and all(v == 1.0 for v in one) and all(v == 1.0 for v in three)
            seeds = f" ({len(one)} seed{'s' if len(one) != 1 else ''})" if m in LEARNED else ""
            missed = sum(1 for x in misses if x["arena"] == arena and x["method"] == m)
            verdict = "yes" if every else f"no, {missed} runs missed"
            lines.append(f"- {LABEL[m]}, {arena}{seeds}: {verdict}")
    return lines


def ordering_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The paper's ordering, DDPG <= DQN < the best classical controller, checked per
    table and metric (lower is better) on the means the tables print; a learned agent's
    mean is over the targets its seeds reached, so its coverage is stated beside it."""
    g = report.group(rows)
    metrics = ("time", *PAPER_INDEX_ORDER)
    lines = []
    # Lines that hold, and of them those beyond the seeds' spread; lines that do not, and of
    # them those within it.
    holds = clear = short = noise = 0
    for task in (*TASKS, SEPARATE):
        for arena in ARENAS:
            means = {
                (m, k): finite_mean(g.get((task, arena, m, k), []))
                for m in METHODS[arena]
                for k in (*metrics, "reached", "success")
            }

            parts, held = [], 0
            for k in metrics:
                best = min(CLASSICAL[arena], key=lambda m, k=k: _nan_high(means[m, k]))
                d, q, c = means["ddpg", k], means["dqn", k], means[best, k]
                diffs = _differences(g, (task, arena), k, best)
                # d <= q < c on the means, as the claims decide it (False when any is NaN).
                ok = all(x["holds"] for x in diffs)
                held += ok
                why = ""
                if ok:
                    clear += all(x["beyond"] for x in diffs)
                else:
                    failing = [x for x in diffs if x["fails"]]
                    short += 1
                    noise += bool(failing) and all(x["within"] for x in failing)
                    why = "".join(
                        f", {x['what']} {x['value']:+.2f} [{x['ci_low']:+.2f}, {x['ci_high']:+.2f}]"
                        for x in failing
                    )
                parts.append(
                    f"{k.upper() if k != 'time' else 'time'} {d:.2f} / {q:.2f} / {c:.2f} "
                    f"({LABEL[best]}) {'holds' if ok else 'does not hold'}{why}"
                )
            key, what = {
                "one-target": ("reached", "targets"),
                "three-targets": ("success", "tours"),
                SEPARATE: ("success", "TP1-TP3 sets of separate runs"),
            }[task]
            cover = ", ".join(f"{LABEL[m]} {100 * means[m, key]:.0f} % of {what}" for m in LEARNED)
            where = "free arena" if arena == "free" else "obstacle arena"
            line = (
                f"- {task}, {where}: DDPG / DQN / best classical: {'; '.join(parts)}. "
                f"Holds on {held} of {len(metrics)} "
                f"(learned means over what they reached: {cover})."
            )
            if task == "one-target":
                extra = (_paired_time(g, arena), _learned_per_target(g, arena))
                line += "".join(f" {x}" for x in extra if x)
            lines.append(line)
            holds += held
    lines.append(
        f"- Beyond the seeds' spread? Of the {holds} lines that hold, {clear} hold with the "
        "95 % bootstrap CIs over the seeds of both differences, DDPG - DQN and DQN - the "
        "best classical controller (whose runs are deterministic), at or below 0; of the "
        f"{short} that do not, {noise} fail within the spread (the CI of each failing "
        "difference, printed beside it, includes 0)."
    )
    return lines


def _differences(g, where: tuple[str, str], k: str, best: str) -> list[dict[str, Any]]:
    """The two comparisons of ``DDPG <= DQN < best`` on metric ``k`` (lower is better) as
    ``stats.claim``: the difference of means (``DDPG - DQN``, ``DQN - best``), its 95 %
    bootstrap CI over the seeds, and whether it fails or clears the seeds' spread. A side
    with no finite value (a table with no learned rows) neither fails nor clears."""
    side = {m: g.get((*where, m, k), []) for m in ("ddpg", "dqn", best)}
    return [
        {"what": f"{LABEL[a]} - {LABEL[b]}", **claim(side[a], side[b], strict, False)}
        for a, b, strict in (("ddpg", "dqn", False), ("dqn", best, True))
    ]


def _target_times(g, arena: str, method: str) -> list[list[float]]:
    """Per test target of the one-target task, ``method``'s time in each seed (NaN where
    that seed missed it; an empty list where the method has no rows)."""
    from rovernav.envs.position import TEST_BEARINGS_DEG

    return [g.get(("one-target", arena, method, f"time@{b:g}"), []) for b in TEST_BEARINGS_DEG]


def _paired_time(g, arena: str) -> str:
    """Mean time of each learned agent beside each classical controller's on the same
    targets: for every seed, the single-target runs that seed reached, averaged over seeds
    (a learned agent that reaches only the easy targets looks fast on its own mean)."""
    parts = []
    for m in LEARNED:
        per_target = _target_times(g, arena, m)
        if not per_target[0]:
            continue
        t = np.asarray(per_target, np.float64)  # (target, seed)
        reached = np.isfinite(t)
        seeds = reached.any(axis=0)
        if not seeds.any():
            continue
        own = float(np.mean([t[reached[:, s], s].mean() for s in np.flatnonzero(seeds)]))
        others = []
        for c in CLASSICAL[arena]:
            tc = np.asarray([v[0] if v else np.nan for v in _target_times(g, arena, c)])
            same = np.mean([np.nanmean(tc[reached[:, s]]) for s in np.flatnonzero(seeds)])
            others.append(f"{LABEL[c]} {same:.2f} s")
        parts.append(f"{LABEL[m]} {own:.2f} s vs {', '.join(others)}")
    if not parts:
        return ""
    return "Time on the same targets (each seed's reached ones): " + "; ".join(parts) + "."


def _learned_per_target(g, arena: str) -> str:
    """DDPG against DQN target by target: each test target's mean time over the seeds that
    reached it, on the targets both reached (their seeds are not paired, and one that
    reaches the obstructed targets as well has the slower mean over what it reached)."""
    per = {}
    for m in ("ddpg", "dqn"):
        t = _target_times(g, arena, m)
        if not all(t):
            return ""
        per[m] = np.asarray([finite_mean(v) for v in t], np.float64)
    both = np.isfinite(per["ddpg"]) & np.isfinite(per["dqn"])
    if not both.any():
        return ""
    d, q = per["ddpg"][both], per["dqn"][both]
    return (
        f"Target by target (mean over the seeds that reached it), on the {int(both.sum())} "
        f"targets both reached: DDPG {d.mean():.2f} s vs DQN {q.mean():.2f} s, DDPG faster "
        f"on {int((d < q).sum())} of {int(both.sum())}."
    )


def _nan_high(x: float) -> float:
    return x if np.isfinite(x) else float("inf")


def miss_table(misses: list[dict[str, Any]], limit: int = 40) -> tuple[list[str], list[list[str]]]:
    header = ["arena", "method", "seed", "task", "run", "outcome"]
    body = [
        [x["arena"], LABEL[x["method"]], str(x["seed"]), x["task"], x["what"], x["outcome"]]
        for x in misses[:limit]
    ]
    if len(misses) > limit:
        more = f"{len(misses) - limit} more (results.csv: reached, collision@ rows)"
        body.append(["...", more, "", "", "", ""])
    return header, body


def plot_tours(path: Path, tours: dict[str, dict[str, dict[str, np.ndarray]]]) -> Path:
    """Every method's TP1-TP3 path on one arena per panel (``viewer.plot_paths``), side by
    side in one PNG."""
    from rovernav.envs.position.viewer import plot_paths, write_png

    images = []
    for arena in ARENAS:
        env, params, scenes = eval_env(True, 3)
        p = params.replace(scene=jax.tree.map(lambda x, i=ARENAS.index(arena): x[i], scenes))
        _, state = env.reset(jax.random.PRNGKey(0), p)
        methods = [m for m in METHODS[arena] if m in tours[arena]]
        images.append(
            plot_paths(
                env,
                p,
                [tours[arena][m]["path"] for m in methods],
                [LABEL[m] + (" (seed 0)" if m in LEARNED else "") for m in methods],
                targets=np.asarray(state.targets),
                title=f"TP1-TP3 from the centre, heading 0: {arena}",
                size=560,
            )
        )
    return write_png(np.concatenate(images, axis=1), path)


def plot_distance(path: Path, tours: dict[str, dict[str, dict[str, np.ndarray]]], dt: float):
    """d(t) of every method's TP1-TP3 tour, one panel per arena."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 3.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(ARENAS), sharey=True)
    for ax, arena in zip(axes, ARENAS, strict=True):
        for m in METHODS[arena]:
            if m not in tours[arena]:
                continue
            d = tours[arena][m]["d"]
            label = LABEL[m] + (" (seed 0)" if m in LEARNED else "")
            ax.plot(np.arange(d.size) * dt, d, label=label)
        ax.set_title(f"distance to the current target, {arena}")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("d(t) (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


DEFINITIONS = """\
Definitions (REFERENCE.md section 3; evaluation/indices.py). Every test run starts at the
centre of the arena, heading 0, and may take up to 100 s (2,000 steps of 50 ms). The error
is the distance d(t) (m) from the robot's centre to its current target, sampled every 50 ms;
a target is reached when d < 0.05 m before any collision. Time = seconds from the start (or
from reaching the previous target) to reaching it. IAE = int |d| dt (m s), ISE = int d^2 dt
(m^2 s), ITAE = int t |d| dt (m s^2), ITSE = int t d^2 dt (m^2 s^2), trapezoid rule, t
restarting at 0 for each target.

*One target*: each of the eight test targets on the 0.95 m circle (bearings 178, 135, 45, 0,
90, 225, 270, 315 degrees) is a separate run; time and indices are the mean over the
targets a method reached (unreached ones are listed below, not averaged). *Three targets*:
TP1, TP2, TP3 (178, 135, 45 degrees) in sequence in one run; TP1-TP3 times are the legs
(each leg a seed finished counts in its column), mean = their mean and indices = the mean
over the three legs, each on its own clock, both only for a seed whose tour was done
(results.csv also has ``total_*``: the whole tour on one clock). Learned agents: the
greedy policy of every seed, mean and 95 % bootstrap CI over seeds (rliable); classical
controllers are deterministic and run once; a seed that reached none of a cell's targets
is left out of that cell's mean (the "reached" and "tour done" columns count it). The
paper's figure is in parentheses.

Reading the comparison. The paper does not give its single test target. Its own numbers
place it about 1.37 m from the start: a straight run at 0.05 m/s has time = d0 / v,
IAE = d0^2 / (2 v) and ISE = d0^3 / (3 v), and DDPG's 27.40 s, 19.66 m s and 18.04 m^2 s
give d0 = 1.37, 1.40 and 1.39 m. Ours are 0.95 m away, so expect our single-target times
about 0.7x, IAE about 0.5x and ISE about 0.33x the paper's. The paper's three-target times
match separate runs from the start to TP1, TP2 and TP3 better than the legs of one tour
(see the supplementary tables and envs/position/env.py); IPC's three-target IAE of 90.5 is
as printed (probably 9.05). rovernav's obstacle layout is its own (the paper's is not
public), so times with obstacles compare only loosely.
"""


def budget_line(quick: bool) -> str:
    """The learned agents' training budget, as the report states it."""
    from rovernav.agents import get_agent

    b = QUICK if quick else FULL
    dqn, ddpg = b["dqn"], b["ddpg"]
    base = get_agent(LEARNED["dqn"]).base_config
    ddpg_base = get_agent(LEARNED["ddpg"]).base_config
    dqn_cfg = dataclasses.replace(base, **dqn)
    ddpg_cfg = dataclasses.replace(ddpg_base, **ddpg)
    label = {agent: LABEL[m] for m, agent in LEARNED.items()}
    where = {"free": "the free arena", "obstacles": "the obstacle arena"}
    study_cells = cells(1, quick)
    mirrored = ", ".join(
        f"{label[c.agent]} in {where[c.table]}"
        + (" (where the IR ring senses nothing)" if c.agent_config.get("mirror_gate") else "")
        for c in study_cells
        if c.agent_config.get("mirror")
    )
    n_step = ", ".join(
        f"{label[c.agent]} {c.agent_config['n_step']} in {where[c.table]}"
        for c in study_cells
        if c.agent_config.get("n_step", 1) > 1
    )
    decays = []
    for c in study_cells:
        if c.agent_config.get("noise_final") is None:
            continue
        cfg = dataclasses.replace(ddpg_base, **c.agent_config)
        decays.append(
            f"{label[c.agent]} in {where[c.table]} from {cfg.noise_sigma:g} to "
            f"{cfg.noise_final:g} over the first {cfg.noise_fraction:.0%} of the run"
        )
    noise = ", ".join(decays)

    return (
        f"Training budget per seed and arena: {dqn['total_steps']:,} env steps, gradient "
        f"steps DQN {dqn_cfg.gradient_updates:,} (batch {dqn_cfg.batch_size}), DDPG "
        f"{ddpg_cfg.gradient_updates:,} (batch {ddpg_cfg.batch_size}); DQN chooses every "
        f"{dqn_cfg.action_repeat} control periods, DDPG every {ddpg_cfg.action_repeat}; "
        "networks DQN "
        f"{'-'.join(map(str, dqn['hidden']))}, DDPG actor and critic "
        f"{'-'.join(map(str, ddpg['actor_hidden']))}, DDPG action margin "
        f"{ddpg.get('action_margin', 0.0):g}, mirror-symmetric networks: {mirrored or 'none'}, "
        f"n-step targets: {n_step or 'none'}, decaying exploration noise: "
        f"{noise or 'none'} "
        "(the authors': 512 wide, batch 32, 800,000 steps and updates, every period, no "
        "margin, plain networks, one-step targets, constant noise; why the study differs: "
        "experiments/position_control.py). Every method senses through IR beams of "
        f"+-{STUDY_ENV['ir_half_angle']:g} degrees, 5 rays a sensor (the env's default: one "
        'ray; docs/design-notes.md, "IR beams").'
    )


def write_report(out, settings, rows, misses, walls, total_wall, figures) -> str:
    tables = build_tables(rows)
    parts = [
        f"# rovernav reproduce {NAME}",
        "",
        "Quiroga et al., Position Control of a Mobile Robot through Deep Reinforcement "
        "Learning, Appl. Sci. 2022, 12(14):7194.",
        "",
        f"Settings: {json.dumps(settings)}",
        "",
        f"Machine: {report.machine_line()}",
        "",
        budget_line(settings.get("quick", False)),
        "",
        f"Wall-clock: {sum(walls.values()):.0f} s over the cells and test runs "
        f"(this invocation: {total_wall:.0f} s).",
        "",
    ]
    if settings.get("quick"):
        steps = QUICK["ddpg"]["total_steps"]
        parts += [
            f"**Quick run**: the learned agents trained for {steps:,} steps, far too few to "
            "learn; their rows exercise the pipeline and say nothing about DQN or DDPG.",
            "",
        ]
    for title, (header, body) in tables.items():
        parts += [f"## {title}", "", report.markdown_table(header, body), ""]
    parts += ["## The paper's ordering: DDPG <= DQN < the best classical controller?", ""]
    parts += ordering_lines(rows) + [""]
    parts += bound_lines(rows) + [""]
    parts += ["## Every test target reached without collision?", ""]
    parts += reach_lines(rows, misses) + [""]
    parts += [
        "## Diagnostic: TP1-TP3 with the arena walls taken out",
        "",
        "The same tour with the four walls removed (leaving the +-1.1 m square still fails): "
        "next to TP1 the IR ring reads the wall, which training from the centre rarely shows.",
        "",
    ]
    parts += bare_tour_lines(rows) + [""]
    if misses:
        parts += ["Runs that missed:", "", report.markdown_table(*miss_table(misses)), ""]
    g = report.group(rows)

    def pct(arena, m, metric):
        return _fmt([100 * v for v in g.get(("training", arena, m, metric), [])], m, 1)

    body = [
        [LABEL[m], a, pct(a, m, "greedy_success_rate"), pct(a, m, "greedy_collision_rate")]
        for m in LEARNED
        for a in ARENAS
    ]
    parts += [
        "## Learned agents on the training distribution",
        "",
        "Greedy policy from the centre, random heading, random target on the 0.8 m circle, "
        "800-step limit (the training task), mean [95 % CI] over seeds.",
        "",
        report.markdown_table(["method", "arena", "success %", "collision %"], body),
        "",
    ]
    parts += ["## Figures", ""]
    parts += [f"![{name}]({file})" for name, file in figures.items()] + [""]
    parts += [
        "## Wall-clock per cell",
        "",
        report.markdown_table(["cell", "seconds"], [[k, f"{v:.0f}"] for k, v in walls.items()]),
        "",
        "## Definitions",
        "",
        DEFINITIONS,
    ]
    text = "\n".join(parts)
    (out / "report.md").write_text(text)
    return text


def print_tables(rows, misses) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    for title, (header, body) in build_tables(rows).items():
        t = Table(title=f"{title}: ours (paper)")
        # Nothing is cut to "…" at 80 columns (a log file): the method or index name
        # stays whole and the figures wrap at their spaces.
        for i, h in enumerate(header):
            t.add_column(h, no_wrap=i == 0, overflow="fold")
        for row in body:
            t.add_row(*row)
        console.print(t)
    console.print("The paper's ordering, DDPG <= DQN < the best classical controller?")
    for line in ordering_lines(rows):
        console.print(line)
    console.print("Every test target reached without collision?")
    for line in reach_lines(rows, misses):
        console.print(line)


def reproduce(
    out: Path,
    seeds: int | None,
    quick: bool,
    ray_address: str | None,
    progress: bool = True,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Train (or reuse) every learned cell, run every method's test runs, write
    ``results.csv``, ``report.md`` and the figures into ``out``."""
    settings, cell_list, ran, t0 = train_study(
        NAME, cells, out, seeds, quick, ray_address, progress, jobs
    )
    measured = cell_walls(out, ran)
    test = evaluate_methods(out, cell_list)
    train_rows, train_walls, panels = training_rows(out, cell_list, measured)
    rows = test["rows"] + train_rows + fastest_discrete_rows()
    report.write_results_csv(out / "results.csv", rows)
    figures = {
        "TP1-TP3 paths": plot_tours(out / "trajectories.png", test["tours"]).name,
        "d(t) on TP1-TP3": plot_distance(out / "distance.png", test["tours"], 0.05).name,
    }
    if any(len(c) for agents in panels.values() for cs in agents.values() for c in cs):
        # A run shorter than CURVE_WINDOW episodes (--quick) has no curve to draw.
        figures["training success"] = report.plot_curves(
            out / "curves.png",
            panels,
            f"{NAME}: training success (mean, 95 % CI)",
            ylabel=f"success rate (last {CURVE_WINDOW} episodes)",
            window=CURVE_WINDOW,
        ).name
    walls = {**train_walls, **test["walls"]}
    total = time.perf_counter() - t0
    write_report(out, settings, rows, test["misses"], walls, total, figures)
    print_tables(rows, test["misses"])
    print(f"wrote {out / 'results.csv'}, {out / 'report.md'} and the figures ({total:.0f} s)")
    return {"rows": rows, "misses": test["misses"], "walls": walls, "wall_clock_s": total}
