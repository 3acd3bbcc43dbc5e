"""One run's training chunk under XLA's default CPU options and under other ones (by
default: without YNNPACK's fusions), timed in pairs in one process.

jaxlib 0.10's CPU backend hands matrix products (and some reductions) to YNNPACK ("YNN
fusions"); the compiler option ``xla_cpu_experimental_ynn_fusion_type`` set to nothing
leaves every product to XLA's own emitter. Both programs are compiled here from one
lowering of the training driver's chunk (``Run.chunk``; with a scene bank
``Run.programs[1]``, which takes the bank as an argument: the seed axis vmapped and split
over the CPU devices; ``Lowered.compile(compiler_options)``), then run alternately
``--reps`` times on the same train state; the figure is the median of the per-pair ratios
of run times (default / other, so > 1 means the other options are faster), with the
smallest and largest. It also says whether the two programs give the same bits (without
YNN they do not: the products sum in another order), and how long each took to compile.

``--option KEY=VALUE`` (repeatable) sets the other program's XLA options instead, e.g.
``--option xla_cpu_use_fusion_emitters=false``; true / false and whole numbers are read as
such, anything else as text.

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

NO_YNN = {"xla_cpu_experimental_ynn_fusion_type": ""}


def option(text: str) -> tuple[str, bool | int | str]:
    """``KEY=VALUE`` as a compiler option (``argparse`` type)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"an option is KEY=VALUE, got {text!r}")
    if value.lower() in ("true", "false"):
        return key, value.lower() == "true"
    try:
        return key, int(value)
    except ValueError:
        return key, value


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("agent")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--option", type=option, action="append", metavar="KEY=VALUE")
    args = ap.parse_args()
    other = dict(args.option) if args.option else NO_YNN
    options = {"default": None, "other": other}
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
    # With a scene bank the chunk's program takes the bank as its last argument.
    program, extra = (run.chunk, ()) if run.programs is None else (run.programs[1], (run.bank,))
    lowered = program.lower(state, *extra)
    compiled, compile_s = {}, {}
    for n, o in options.items():
        t = time.perf_counter()
        compiled[n] = lowered.compile(o)
        compile_s[n] = time.perf_counter() - t
    state, _ = compiled["default"](state, *extra)  # past learning_starts
    jax.block_until_ready(state)
    outs = {n: c(state, *extra)[0].params for n, c in compiled.items()}
    same = all(
        np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            jax.tree.leaves(outs["default"]), jax.tree.leaves(outs["other"]), strict=True
        )
    )
    times = {n: [] for n in compiled}
    for _ in range(args.reps):
        for n, c in compiled.items():
            t = time.perf_counter()
            jax.block_until_ready(c(state, *extra))
            times[n].append(time.perf_counter() - t)
    d, y = np.array(times["default"]), np.array(times["other"])
    r = d / y
    steps = run.agent.cfg.blocks_per_chunk * run.agent.cfg.steps_per_block * args.seeds
    print(f"{args.env_id} {args.agent}, {args.seeds} seed(s), {steps:,} env steps a chunk")
    print(f"  other options: {other}")
    for n, t in (("default", d), ("other", y)):
        rate = steps / np.median(t)
        print(
            f"  {n + ':':8s} median {np.median(t):.3f} s ({rate:,.0f} env steps/s), "
            f"compiled in {compile_s[n]:.2f} s"
        )
    print(
        f"  ratio default/other, {args.reps} pairs: median {np.median(r):.2f} "
        f"(min {r.min():.2f}, max {r.max():.2f}); same bits: {same}"
    )


if __name__ == "__main__":
    main()
