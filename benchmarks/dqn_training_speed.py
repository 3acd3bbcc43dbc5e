"""DQN training speed at one gradient step per env step, against Stable-Baselines3.

Both sides: the Mars 10x10 world, one env, one gradient step per env step, batch 128, the
same MLP (two hidden layers of 128, ReLU), Adam, replay 100,000. SB3 drives the env through
rovernav's Gymnasium adapter (``rovernav/Mars-10x10-v0``, dict observations,
``MultiInputPolicy``); rovernav trains in jitted chunks. Learning starts after 1,000 steps
on both sides and the timed part comes after it (and after compilation).

More rovernav lines show what the design is for: several seeds vmapped in one call, each
seed still at one gradient step per env step (the figure is env steps of all seeds).

``--ratio default`` compares at the update ratio a user trains with instead: rovernav's
default DQN (16 envs a seed, 2 gradient steps per vector step, so one update per 8 env
steps) against SB3 at that ratio two ways, 16 envs in its ``DummyVecEnv`` with
``gradient_steps=2`` (``sb3_dqn_16_envs``) and one env with ``train_freq=8``
(``sb3_dqn_1_env``); the ratios are to the faster of the two.

Run: ``.venv/bin/python benchmarks/dqn_training_speed.py``
"""

from __future__ import annotations

import argparse
import time

import jax
from bench_report import report

from rovernav.agents.common.driver import over_seeds
from rovernav.agents.common.networks import COMPUTE_DTYPES
from rovernav.agents.dqn import DQNConfig, make_train
from rovernav.envs.mars import MarsEnv

HIDDEN = (128, 128)
#: rovernav's layout per ``--ratio``: envs per seed and gradient steps per vector step.
LAYOUTS = {
    "one": {"num_envs": 1, "gradient_steps": 1},
    "default": {"num_envs": 16, "gradient_steps": 2},
}


def bench_agent(
    steps: int,
    hidden=HIDDEN,
    gradient_steps: int = 1,
    compute_dtype: str = "float32",
    num_envs: int = 1,
):
    """rovernav's side of the comparison: DQN on Mars 10x10, ``num_envs`` envs,
    ``gradient_steps`` per vector step, batch 128, chunks of ``steps`` env steps (also used
    by ``dqn_update_ceiling.py``); ``compute_dtype`` of the hidden layers' products."""
    env = MarsEnv(10, 10)
    p = env.default_params
    p = p.replace(bank=env.make_bank(jax.random.PRNGKey(0), 4096, p))
    cfg = DQNConfig(
        variant="dqn",
        num_envs=num_envs,
        train_freq=1,
        gradient_steps=gradient_steps,
        batch_size=128,
        hidden=hidden,
        learning_starts=1_000,
        chunk_steps=steps,
        total_steps=steps * 10,
        compute_dtype=compute_dtype,
    )
    return make_train(cfg, env, p)


def rovernav_steps_per_s(
    steps: int, seeds: int, hidden=HIDDEN, compute_dtype: str = "float32", ratio: str = "one"
) -> float:
    agent = bench_agent(steps, hidden, compute_dtype=compute_dtype, **LAYOUTS[ratio])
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


def sb3_steps_per_s(
    steps: int, hidden=HIDDEN, n_envs: int = 1, train_freq: int = 1, gradient_steps: int = 1
) -> float:
    """SB3's DQN on ``rovernav/Mars-10x10-v0`` through the adapter; ``train_freq`` counts
    vector steps of ``n_envs`` envs, as in SB3."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    import rovernav  # noqa: F401

    torch.set_num_threads(2)
    env_id = "rovernav/Mars-10x10-v0"
    env = gym.make(env_id) if n_envs == 1 else make_vec_env(env_id, n_envs=n_envs, seed=0)
    model = DQN(
        "MultiInputPolicy",
        env,
        learning_starts=1_000,
        buffer_size=100_000,
        batch_size=128,
        train_freq=train_freq,
        gradient_steps=gradient_steps,
        learning_rate=1e-3,
        gamma=0.98,
        policy_kwargs={"net_arch": list(hidden)},
        seed=0,
        verbose=0,
    )
    # A logger with no outputs: SB3's default makes an empty /tmp/SB3-<time> folder per learn().
    model.set_logger(Logger(None, []))
    model.learn(total_timesteps=1_000)  # fill to learning_starts
    t = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5_000, help="timed env steps per side")
    ap.add_argument("--hidden", type=int, nargs="+", default=list(HIDDEN))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 8, 16])
    ap.add_argument(
        "--compute-dtype",
        nargs="+",
        choices=COMPUTE_DTYPES,
        default=list(COMPUTE_DTYPES),
        help="precisions of rovernav's hidden-layer products, a row each (SB3: float32)",
    )
    ap.add_argument(
        "--ratio",
        choices=("one", "default"),
        default="one",
        help="one gradient step per env step, or the default DQN's one per 8 env steps",
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    hidden = tuple(a.hidden)
    if a.ratio == "one":
        rows = {"sb3_dqn": sb3_steps_per_s(a.steps, hidden)}
        peer = "sb3_dqn"
    else:
        # SB3 steps 8x more env steps per update here; time it over as many updates.
        n = a.steps * 8
        rows = {
            "sb3_dqn_16_envs": sb3_steps_per_s(n, hidden, n_envs=16, gradient_steps=2),
            "sb3_dqn_1_env": sb3_steps_per_s(n, hidden, train_freq=8),
        }
        peer = max(rows, key=rows.get)
    for dtype in a.compute_dtype:
        tag = "" if dtype == "float32" else f"_{dtype}"
        for s in a.seeds:
            layout = LAYOUTS[a.ratio]
            # As many updates as at one per env step, in whole vector steps.
            per_update = layout["num_envs"] // layout["gradient_steps"]
            n = -(-max(1_000, a.steps * 4 // s) * per_update // layout["num_envs"])
            n *= layout["num_envs"]
            name = f"rovernav_dqn{tag}_{s}_seed{'s' if s > 1 else ''}"
            rows[name] = rovernav_steps_per_s(n, s, hidden, dtype, a.ratio)
    report(rows, peer, "env steps/s", a.json)
    if not a.json:
        what = "per env step" if a.ratio == "one" else "per 8 env steps (16 envs, 2 a vector step)"
        print(f"one gradient step (batch 128, MLP {hidden}) {what}; jax {jax.__version__}")


if __name__ == "__main__":
    main()
