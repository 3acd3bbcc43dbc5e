"""Train DQN-HER on the Mars world from Python, without the CLI, and evaluate it beside A*
and a random policy through the same rollout.

The pieces are the ones ``rovernav train`` is built from: a functional env with explicit
params, a scene bank in the params, a typed config, ``make_train`` with pure ``init`` and
``train_chunk`` that are vmapped over seeds and jitted once, and ``rollout`` / ``summarize``
for any policy, learned or classical.

Run: ``.venv/bin/python examples/train_from_python.py [--steps 100000] [--seeds 4]``
(about a minute on a 2-core CPU with the defaults). ``main`` returns the figures, so a
notebook can call it too.
"""

from __future__ import annotations

import argparse

import jax

from rovernav.agents.dqn import DQNConfig, make_train
from rovernav.controllers import make_controller
from rovernav.envs.mars import MarsEnv
from rovernav.evaluation.rollout import rollout, summarize


def main(
    steps: int = 100_000,
    seeds: int = 4,
    size: int = 10,
    episodes: int = 1_000,
    config: dict | None = None,
    log=print,
) -> dict[str, dict[str, float]]:
    """Train ``seeds`` DQN-HER seeds for ``steps`` env steps each on ``size`` x ``size``
    scenes; return the greedy evaluation of each seed, A*'s and the random policy's on the
    same ``episodes`` fresh scenes. ``config`` overrides ``DQNConfig`` fields."""
    env = MarsEnv(size, size)
    eval_params = env.default_params  # procedural scenes: fresh at every reset
    # Training draws its scenes from a pre-generated bank (cheap resets); evaluation does not.
    train_params = eval_params.replace(
        bank=env.make_bank(jax.random.PRNGKey(1), 4_096, eval_params)
    )
    cfg = DQNConfig(variant="her", total_steps=steps, **(config or {}))
    cfg.validate()
    agent = make_train(cfg, env, train_params)

    # One program for all seeds: vmap over the seed axis, jit once.
    init = jax.jit(jax.vmap(agent.init))
    chunk = jax.jit(jax.vmap(agent.train_chunk))
    state = init(jax.random.split(jax.random.PRNGKey(0), seeds))
    for i in range(cfg.num_chunks):
        state, m = chunk(state)
        rate = float(m["successes"].sum() / max(int(m["episodes"].sum()), 1))
        log(f"chunk {i + 1}/{cfg.num_chunks}: training success {rate:.2f}")

    # The learned policy and the baselines through one rollout, on the same scenes.
    key = jax.random.PRNGKey(123)
    policy = agent.policy()
    evaluate = jax.jit(jax.vmap(lambda p: rollout(env, eval_params, policy, p, key, episodes)))
    per_seed = jax.device_get(evaluate(state.params))
    out = {
        f"dqn-her seed {s}": summarize(jax.tree.map(lambda x, s=s: x[s], per_seed))
        for s in range(seeds)
    }
    for name in ("astar", "random"):
        baseline = make_controller(name, env, eval_params)
        out[name] = summarize(rollout(env, eval_params, baseline, None, key, episodes))
    for name, r in out.items():
        log(
            f"{name:14s} success {r['success_rate']:.3f}  collision {r['collision_rate']:.3f}"
            f"  timeout {r['timeout_rate']:.3f}  SPL {r['spl']:.3f}"
        )
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per seed")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--size", type=int, default=10, help="scene height and width")
    a = ap.parse_args()
    main(a.steps, a.seeds, a.size)
