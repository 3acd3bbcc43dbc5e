"""One run's training chunk under XLA's default CPU options and without YNNPACK's fusions,
timed in pairs in one process.

jaxlib 0.10's CPU backend hands matrix products (and some reductions) to YNNPACK ("YNN
fusions"); the compiler option ``xla_cpu_experimental_ynn_fusion_type`` set to nothing
leaves every product to XLA's own emitter. Both programs are compiled here from one
lowering of the training driver's chunk (``Run.chunk``: the seed axis vmapped and split over
the CPU devices; ``Lowered.compile(compiler_options)``), then run alternately ``--reps``
times on the same train state; the figure is the median of the per-pair ratios of run times
(default / without, so > 1 means the option is faster), with the smallest and largest. It
also says whether the two programs give the same bits (they do not: the products sum in
another order).

Run, e.g.:
``python benchmarks/xla_options_paired.py rovernav/Mars-10x10-v0 dqn-her --seeds 8``
``python benchmarks/xla_options_paired.py rovernav/Mars-10x10-v0 dqn --seeds 1 --set
num_envs=1 gradient_steps=1 learning_starts=1000 chunk_steps=2000`` (the setting of
``dqn_training_speed.py``).
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from rovernav.agents.common.config import ConfigError, parse_overrides
from rovernav.agents.common.driver import Run, RunConfig

OPTIONS = {
    "default": None,
    "no_ynn": {"xla_cpu_experimental_ynn_fusion_type": ""},
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("agent")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    cfg = {"chunk_steps": 8192, "total_steps": 200_000}
    try:
        cfg.update(parse_overrides(args.set))
    except ConfigError as e:
        ap.error(str(e))
    run = Run(RunConfig(env_id=args.env_id, agent=args.agent, seeds=args.seeds, agent_config=cfg))
    run.prepare()
    state = run.init(run.seed_keys())
    # The driver's own jitted chunk (seeds vmapped and split over the devices), lowered once
    # and compiled with each option set.
    lowered = run.chunk.lower(state)
    compiled = {n: lowered.compile(o) for n, o in OPTIONS.items()}
    state, _ = compiled["default"](state)  # past learning_starts
    jax.block_until_ready(state)
    outs = {n: c(state)[0].params for n, c in compiled.items()}
    same = all(
        np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            jax.tree.leaves(outs["default"]), jax.tree.leaves(outs["no_ynn"]), strict=True
        )
    )
    times = {n: [] for n in compiled}
    for _ in range(args.reps):
        for n, c in compiled.items():
            t = time.perf_counter()
            jax.block_until_ready(c(state))
            times[n].append(time.perf_counter() - t)
    d, y = np.array(times["default"]), np.array(times["no_ynn"])
    r = d / y
    steps = run.agent.cfg.blocks_per_chunk * run.agent.cfg.steps_per_block * args.seeds
    print(f"{args.env_id} {args.agent}, {args.seeds} seed(s), {steps:,} env steps a chunk")
    print(f"  default: median {np.median(d):.3f} s ({steps / np.median(d):,.0f} env steps/s)")
    print(f"  no_ynn:  median {np.median(y):.3f} s ({steps / np.median(y):,.0f} env steps/s)")
    print(
        f"  ratio default/no_ynn, {args.reps} pairs: median {np.median(r):.2f} "
        f"(min {r.min():.2f}, max {r.max():.2f}); same bits: {same}"
    )


if __name__ == "__main__":
    main()
