"""Mars 20x20 env throughput, batched in JAX, against MiniGrid in the same script.

Both sides take uniformly random actions and reset finished episodes. rovernav: the
auto-reset env vmapped over N copies inside one jitted ``lax.scan``, with resets drawn from
a scene bank (the training path) and, for reference, procedural resets. MiniGrid: one Python
env (``EmptyEnv``, 20x20, its 7x7 egocentric view), the fastest MiniGrid world, stepped in
a Python loop.

``_split`` rows: the same N copies cut into one group per CPU device (one per core, see
``rovernav._devices``), the groups run side by side through the driver's ``over_seeds``,
the way training splits its seeds over the cores.

Run: ``.venv/bin/python benchmarks/env_throughput.py`` (prints a table and the ratios).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from bench_report import report

from rovernav.agents.common.driver import over_seeds
from rovernav.envs.mars import MarsEnv
from rovernav.envs.wrappers import AutoReset, VmapEnv


def rovernav_steps_per_s(
    n_envs: int, steps: int, bank: bool, repeats: int = 3, groups: int = 1
) -> float:
    """Env steps/s of ``n_envs`` copies, as ``groups`` groups split over the devices."""
    env = MarsEnv(20, 20)
    p = env.default_params
    if bank:
        p = p.replace(bank=env.make_bank(jax.random.PRNGKey(0), 4096, p))
    per = n_envs // groups
    venv = VmapEnv(AutoReset(env), per)

    def run(key):
        obs, s = venv.reset(key, p)

        def body(c, i):
            s, acc = c
            k = jax.random.fold_in(key, i)
            a = (jax.random.bits(k, (per,), jnp.uint8) & 3).astype(jnp.int32)
            obs, s, r, term, trunc, info = venv.step(jax.random.fold_in(k, 1), s, a, p)
            # Consume the outputs so nothing is optimised away.
            acc = acc + r.sum() + obs["observation"][:, 0].sum() + term.sum()
            return (s, acc), None

        (s, acc), _ = jax.lax.scan(body, (s, jnp.float32(0)), jnp.arange(steps))
        return acc

    grouped = over_seeds(run, groups)  # vmapped over the groups, split over the devices

    def keys(i):
        return jax.random.split(jax.random.PRNGKey(i), groups)

    jax.block_until_ready(grouped(keys(1)))
    best = float("inf")
    for r in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(grouped(keys(2 + r)))
        best = min(best, time.perf_counter() - t)
    return per * groups * steps / best


def minigrid_steps_per_s(steps: int) -> float:
    from minigrid.envs import EmptyEnv

    env = EmptyEnv(size=20, max_steps=40)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, steps)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200, help="scan length per batched run")
    ap.add_argument("--minigrid-steps", type=int, default=20_000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    mg = minigrid_steps_per_s(a.minigrid_steps)
    rows = {"minigrid_empty_20x20_single": mg}
    for n in (1024, 8192):
        rows[f"rovernav_mars20x20_bank_{n}"] = rovernav_steps_per_s(n, a.steps, bank=True)
    cores = len(jax.devices())
    if cores > 1:
        for n in (8192, 16384):
            rows[f"rovernav_mars20x20_bank_{n}_split"] = rovernav_steps_per_s(
                n, a.steps, bank=True, groups=cores
            )
    for n in (1024,):
        rows[f"rovernav_mars20x20_procedural_{n}"] = rovernav_steps_per_s(n, 5, bank=False)
    report(rows, "minigrid_empty_20x20_single", "steps/s", a.json, digits=0)
    if not a.json:
        print(
            f"jax {jax.__version__} on {jax.devices()[0].platform}; _split: over {cores} "
            "devices (one per core)"
        )


if __name__ == "__main__":
    main()
