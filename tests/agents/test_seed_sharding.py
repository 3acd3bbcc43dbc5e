"""The driver splits the seed axis over CPU devices (``rovernav._devices``, ``over_seeds``).

conftest.py asks for two CPU devices, so these tests run the sharded path on any machine.
"""

from __future__ import annotations

import jax
import numpy as np

import rovernav  # noqa: F401  (configures the CPU devices before JAX starts)
from rovernav._devices import usable_cpus
from rovernav.agents.common.driver import Run, RunConfig, over_seeds, seed_mesh


def test_two_cpu_devices_from_the_environment():
    # Fails if something started JAX's backends before rovernav was imported.
    assert [d.platform for d in jax.devices()] == ["cpu", "cpu"]
    assert usable_cpus() >= 1


def test_seed_mesh_uses_the_devices_that_divide_the_seeds():
    assert seed_mesh(1) is None
    assert seed_mesh(3) is None  # 3 seeds do not split over 2 devices
    assert seed_mesh(4).devices.size == 2
    assert seed_mesh(10).devices.size == 2
    assert seed_mesh(4, max_devices=1) is None


def _run(max_devices, seeds=4, **cfg):
    rc = RunConfig(
        env_id="rovernav/Mars-10x10-v0",
        agent="dqn-her",
        seeds=seeds,
        agent_config=dict(total_steps=2_000, chunk_steps=1_000, num_envs=4, **cfg),
    )
    run = Run(rc)
    run.max_devices = max_devices
    return run.prepare(bank_size=256)


def test_sharded_chunk_equals_the_single_device_one_before_learning():
    # No gradient step yet: env steps, epsilon-greedy acting and replay writes only, so the
    # two programs must agree bit for bit (learning adds float rounding, see over_seeds).
    outs = []
    for max_devices in (1, None):
        run = _run(max_devices, learning_starts=10_000)
        state, m = run.chunk(run.init(run.seed_keys()))
        outs.append(jax.device_get((state, m)))
    (s1, m1), (s2, m2) = outs
    for a, b in zip(jax.tree.leaves((s1, m1)), jax.tree.leaves((s2, m2)), strict=True):
        np.testing.assert_array_equal(a, b)


def test_sharded_outputs_live_on_both_devices_and_learn():
    run = _run(None, learning_starts=200)
    state, m = run.chunk(run.init(run.seed_keys()))
    leaf = jax.tree.leaves(state.params)[0]
    assert leaf.shape[0] == 4
    assert len(leaf.sharding.device_set) == 2
    loss = np.asarray(jax.device_get(m["loss"]))
    assert loss.shape == (4,) and np.isfinite(loss).all()
    # Evaluation goes through the same split and gives one row per seed.
    per_seed = run.evaluate(state, episodes=8)
    assert [r["seed"] for r in per_seed] == [0, 1, 2, 3]


def test_over_seeds_maps_a_function_per_seed():
    f = over_seeds(lambda x: x * 2 + 1, 6)
    x = np.arange(12, dtype=np.float32).reshape(6, 2)
    np.testing.assert_array_equal(np.asarray(f(x)), x * 2 + 1)


def test_the_scene_bank_is_an_argument_of_the_training_programs_not_a_constant():
    # A closed-over bank would be copied into each program (and its cache entry): 2,040 more
    # 10x10 scenes are 816 kB of window masks alone, printed twice as large in the text.
    sizes = {}
    for bank in (8, 2_048):
        run = _run(None, seeds=2)
        run.prepare(bank_size=bank)
        state = jax.eval_shape(run.init, run.seed_keys())
        init, chunk = run.programs
        assert run.bank.shortest.shape == (bank,)
        sizes[bank] = (
            len(jax.jit(init).lower(run.seed_keys(), run.bank).as_text()),  # jit_once: a function
            len(chunk.lower(state, run.bank).as_text()),
        )
    for small, large in zip(sizes[8], sizes[2_048], strict=True):
        assert abs(large - small) < 10_000, sizes
