"""DDPG training speed at one gradient step per env step, against Stable-Baselines3.

Both sides: the Khepera IV position env without obstacles, continuous (v, w) actions, one
env per seed, one gradient step (critic then actor, then soft target updates) per env
step, the same batch, replay 100,000, Adam, gamma 0.99, tau 0.005, Gaussian exploration
noise, and the same networks: actor and critic MLPs with the given hidden widths (ReLU),
the critic taking (observation, action) at its input as SB3's does
(``critic_action_layer=0``). SB3 (torch on the CPU, ``--torch-threads``, default 1)
drives the env through rovernav's Gymnasium adapter
(``gymnasium.make("rovernav/KheperaPositionContinuous-v0")``, one jitted call per step);
rovernav trains in jitted chunks (``agents/ddpg.py``). Learning starts after 1,000 steps
on both sides; the timed part comes after it (and after compilation).

More rovernav lines show what the design is for: several seeds vmapped in one call, each
seed still at one gradient step per env step (the figure counts env steps of all seeds).

Run: ``.venv/bin/python benchmarks/ddpg_training_speed.py`` (``--hidden 400 300`` for
SB3's default DDPG networks, ``--hidden 512 512 512 --batch 32`` for the paper authors').
"""

from __future__ import annotations

import argparse
import time

import jax
from bench_report import report

from rovernav.agents.common.driver import over_seeds
from rovernav.agents.ddpg import DDPGConfig, make_train
from rovernav.envs.position import PositionEnv

ENV_ID = "rovernav/KheperaPositionContinuous-v0"
WARMUP = 1_000


def rovernav_steps_per_s(steps: int, seeds: int, hidden, batch: int) -> float:
    env = PositionEnv(continuous=True)
    cfg = DDPGConfig(
        num_envs=1,
        train_freq=1,
        gradient_steps=1,
        batch_size=batch,
        actor_hidden=hidden,
        critic_hidden=hidden,
        critic_action_layer=0,
        actor_lr=1e-3,
        critic_lr=1e-3,
        gamma=0.99,
        tau=0.005,
        noise="gaussian",
        noise_sigma=0.1,
        buffer_size=100_000,
        learning_starts=WARMUP,
        chunk_steps=steps,
        total_steps=steps * 10,
    )
    agent = make_train(cfg, env, env.default_params)
    # As the driver runs seeds: vmapped, and split over one CPU device per core.
    init = over_seeds(agent.init, seeds)
    chunk = over_seeds(agent.train_chunk, seeds)
    ts = init(jax.random.split(jax.random.PRNGKey(0), seeds))
    ts, m = chunk(ts)  # compile, and pass learning_starts
    jax.block_until_ready(m)
    t = time.perf_counter()
    ts, m = chunk(ts)
    jax.block_until_ready(m)
    return seeds * steps / (time.perf_counter() - t)


def sb3_steps_per_s(steps: int, hidden, batch: int, threads: int = 1) -> float:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    import rovernav  # noqa: F401  (registers the ids)

    torch.set_num_threads(threads)
    env = gym.make(ENV_ID)
    half = (env.action_space.high - env.action_space.low) / 2
    model = DDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=100_000,
        learning_starts=WARMUP,
        batch_size=batch,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * half),
        policy_kwargs={"net_arch": {"pi": list(hidden), "qf": list(hidden)}},
        seed=0,
        verbose=0,
        device="cpu",
    )
    # A logger with no outputs: SB3's default makes an empty /tmp/SB3-<time> folder per learn().
    model.set_logger(Logger(None, []))
    model.learn(total_timesteps=WARMUP)  # fill to learning_starts
    t = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2_000, help="timed env steps of SB3")
    ap.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    ap.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch threads for SB3 (1: on a 2-core machine with the other core busy, 2 "
        "threads measured 8 steps/s against 270 with 1)",
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    hidden = tuple(a.hidden)
    rows = {"sb3_ddpg": sb3_steps_per_s(a.steps, hidden, a.batch, a.torch_threads)}
    for s in a.seeds:
        n = max(1_000, a.steps * 4 // s)
        name = f"rovernav_ddpg_{s}_seed{'s' if s > 1 else ''}"
        rows[name] = rovernav_steps_per_s(n, s, hidden, a.batch)
    report(rows, "sb3_ddpg", "env steps/s", a.json)
    if not a.json:
        print(
            f"one gradient step (batch {a.batch}, actor and critic MLP {hidden}) per env step; "
            f"jax {jax.__version__}"
        )


if __name__ == "__main__":
    main()
