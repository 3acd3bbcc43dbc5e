"""How many seeds of DDPG's learning test task fall short of it (not a speed benchmark).

The task of ``tests/agents/test_ddpg.py::test_ddpg_learns_to_reach_targets_without_obstacles``
(targets 0.3 m away, 15 s limit, 64-64 networks; read from that file, so the two cannot
drift apart), with ``--steps`` and ``--margin`` in place of its budget and action margin, and
``--mirror``, ``--n-step``, ``--critic-form``, ``--random-warmup`` and ``--inward-clip``
for the test's variants and options, trained for ``--seeds`` vmapped seeds; a seed falls
short when its greedy policy reaches fewer than 80 % of 200 targets (the test's line).
Floating-point results differ between CPUs, so a test budget that holds on one machine
can fail on another; this is the measurement behind the test's budget.

Run: ``.venv/bin/python benchmarks/ddpg_test_task_seeds.py --seeds 16 --steps 96000
--margin 0.25`` (a variant: ``... --mirror --n-step 4``)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

from rovernav.agents.ddpg import DDPGConfig, make_train
from rovernav.envs.position import PositionEnv
from rovernav.evaluation.rollout import rollout, summarize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "agents"))
from test_ddpg import LEARNING_TASK, LEARNING_TASK_ENV  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--steps", type=int, default=96_000)
    ap.add_argument("--margin", type=float, default=0.25, help="DDPGConfig.action_margin")
    ap.add_argument("--mirror", action="store_true", help="DDPGConfig.mirror")
    ap.add_argument("--n-step", type=int, default=1, help="DDPGConfig.n_step")
    ap.add_argument("--critic-form", default="q", choices=("q", "advantage"))
    ap.add_argument(
        "--random-warmup", action="store_true", help="DDPGConfig.random_warmup (uniform actions)"
    )
    ap.add_argument("--inward-clip", action="store_true", help="DDPGConfig.inward_clip")
    a = ap.parse_args()
    env = PositionEnv(continuous=True)
    params = env.make_params(**LEARNING_TASK_ENV)
    budget = {"total_steps": a.steps, "buffer_size": a.steps, "action_margin": a.margin}
    variant = {"mirror": a.mirror, "n_step": a.n_step, "critic_form": a.critic_form}
    variant |= {"random_warmup": a.random_warmup, "inward_clip": a.inward_clip}
    cfg = DDPGConfig(**{**LEARNING_TASK, **budget, **variant, "chunk_steps": 16_000})
    agent = make_train(cfg, env, params)
    t = time.perf_counter()
    ts = jax.jit(jax.vmap(agent.init))(jax.random.split(jax.random.PRNGKey(0), a.seeds))
    chunk = jax.jit(jax.vmap(agent.train_chunk))
    for _ in range(cfg.num_chunks):
        ts, _ = chunk(ts)
    pol = agent.policy()
    key = jax.random.PRNGKey(11)
    greedy = jax.jit(jax.vmap(lambda p: rollout(env, params, pol, p, key, 200)))(ts.params)
    success = [
        summarize(jax.tree.map(lambda x, s=s: x[s], greedy))["success_rate"]
        for s in range(a.seeds)
    ]
    short = sum(s < 0.8 for s in success)
    print(f"success per seed: {' '.join(f'{s:.2f}' for s in success)}")
    print(
        f"{short} of {a.seeds} seeds short of 80 % ({a.steps:,} steps, action_margin "
        f"{a.margin:g}, {variant}; {time.perf_counter() - t:.0f} s; "
        f"{jax.devices()[0].device_kind})"
    )


if __name__ == "__main__":
    main()
