"""What caps DQN training speed at one gradient step per env step on this CPU.

``dqn_training_speed.py`` compares whole training loops with Stable-Baselines3. This script
takes the loop apart on the same setting (Mars 10x10, MLP 128-128, batch 128, Adam) and
puts the matrix products it is made of beside the same products in NumPy and PyTorch,
so the ceiling is a measured figure rather than an estimate:

* ``matmul 128^3``: one 128x128 @ 128x128 product (the hidden layer at batch 128) in XLA
  (inside a ``lax.scan``, as in training), NumPy, and PyTorch with 1 and 2 threads;
* ``grad step``: rovernav's DQN loss and its gradient on a fixed batch (two forward passes,
  online and target, and one backward pass: about 5 products of 128^3 and 3 of 128x52x128);
* ``update``: the whole gradient step of training (sampling, gather, loss, Adam, target
  sync) on a filled replay buffer;
* ``env step + acting``: training with zero gradient steps (env, epsilon-greedy, replay
  write).

With ``bfloat16`` among ``--compute-dtype`` (the default runs both) the product and the DQN
parts are timed again in mixed precision (``networks.MLP``): bfloat16 operands, float32
results.

Run: ``.venv/bin/python benchmarks/dqn_update_ceiling.py``
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from dqn_training_speed import bench_agent

from rovernav.agents.common.networks import COMPUTE_DTYPES

N = 128


def per_call(fn, reps: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def xla_scan_us(body, carry, n: int) -> float:
    run = jax.jit(lambda c: jax.lax.scan(body, c, jnp.arange(n))[0])
    jax.block_until_ready(run(carry))
    t = time.perf_counter()
    jax.block_until_ready(run(carry))
    return (time.perf_counter() - t) / n * 1e6


def matmuls(reps: int) -> dict[str, float]:
    """Microseconds per 128^3 product."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((N, N), np.float32)
    b = rng.standard_normal((N, N), np.float32)
    A, B = jnp.asarray(a), jnp.asarray(b)

    def body(c, _):
        return c + ((A + c) @ B).mean() * 1e-9, None

    out = {"xla": xla_scan_us(body, jnp.float32(0), reps)}
    a16, b16 = A.astype(jnp.bfloat16), B.astype(jnp.bfloat16)

    def body16(c, _):
        prod = jnp.matmul(a16 + c.astype(jnp.bfloat16), b16, preferred_element_type=jnp.float32)
        return c + prod.mean() * 1e-9, None

    out["xla_bfloat16"] = xla_scan_us(body16, jnp.float32(0), reps)
    out["numpy"] = per_call(lambda: a @ b, reps) * 1e6
    try:
        import torch

        ta, tb = torch.from_numpy(a), torch.from_numpy(b)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            out[f"torch_{threads}_thread"] = per_call(lambda: ta @ tb, reps) * 1e6
    except ImportError:  # the bench extra is not installed
        pass
    return out


def dqn_parts(steps: int, compute_dtype: str = "float32") -> dict[str, float]:
    """Microseconds per grad step, per update and per env step without updates."""
    ag = bench_agent(steps, (N, N), gradient_steps=1, compute_dtype=compute_dtype)
    ts = jax.jit(ag.init)(jax.random.PRNGKey(0))
    ts, m = jax.jit(ag.train_chunk)(ts)  # fill the buffer
    jax.block_until_ready(m)
    buf = ts.buffer
    learner = (ts.params, ts.target_params, ts.opt_state, ts.updates)
    fixed = ag._batch(buf, jax.random.PRNGKey(1))
    grad = jax.value_and_grad(ag.loss)

    def grad_body(c, i):
        # The parameters depend on the carry, so XLA cannot hoist the step out of the loop.
        params = jax.tree.map(lambda x: x + c, ts.params)
        target = jax.tree.map(lambda x: x + c, ts.target_params)
        loss, g = grad(params, target, *fixed)
        # Every leaf's gradient is used: XLA drops the products of any it could skip.
        used = sum(leaf.mean() for leaf in jax.tree.leaves(g))
        return c + loss * 1e-9 + used * 1e-9, None

    def update_body(c, i):
        new, loss = ag._update(c, buf, jax.random.fold_in(jax.random.PRNGKey(2), i))
        return new, None

    out = {
        "grad step": xla_scan_us(grad_body, jnp.float32(0), steps),
        "update": xla_scan_us(update_body, learner, steps),
    }
    ag0 = bench_agent(steps, (N, N), gradient_steps=0)
    init0, chunk0 = jax.jit(ag0.init), jax.jit(ag0.train_chunk)
    ts0, m = chunk0(init0(jax.random.PRNGKey(0)))
    jax.block_until_ready(m)
    t = time.perf_counter()
    ts0, m = chunk0(ts0)
    jax.block_until_ready(m)
    out["env step + acting"] = (time.perf_counter() - t) / steps * 1e6
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3_000, help="scan length of each timing")
    ap.add_argument(
        "--compute-dtype", nargs="+", choices=COMPUTE_DTYPES, default=list(COMPUTE_DTYPES)
    )
    a = ap.parse_args()
    flops = 2 * N**3
    print(f"{'one 128x128 @ 128x128 product':34s} {'us':>8s} {'GFLOP/s':>9s} {'x numpy':>8s}")
    mm = matmuls(a.steps)
    for k, us in mm.items():
        print(f"{k:34s} {us:8.1f} {flops / us / 1e3:9.1f} {mm['numpy'] / us:8.2f}")
    for dtype in a.compute_dtype:
        parts = dqn_parts(a.steps, dtype)
        unit = mm["xla"] if dtype == "float32" else mm["xla_bfloat16"]
        print(f"\n{'DQN, MLP 128-128, batch 128, ' + dtype:34s} {'us':>8s} {'products':>9s}")
        for k, us in parts.items():
            print(f"{k:34s} {us:8.1f} {us / unit:9.1f}")
        per_step = parts["update"] + parts["env step + acting"]
        print(
            f"update + env step = {per_step:.0f} us: at most {1e6 / per_step:,.0f} env "
            f"steps/s for one seed; the grad step alone caps it at "
            f"{1e6 / parts['grad step']:,.0f}."
        )


if __name__ == "__main__":
    main()
