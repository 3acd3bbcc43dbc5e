"""How many CPU devices JAX should make: one per core this process may use.

XLA runs each device's program on its own thread, while a small program on one device
uses one core (XLA's CPU backend does not split a 128 x 128 matrix product across
threads). The training driver shards the vmapped seed axis over the devices, so a run of
several seeds uses every core. Measured (DQN, Mars 10x10, MLP 128-128, batch 128, one
update per env step, 8 seeds, 2-core CPU): 1,532 env steps/s on one device, 2,590 on two.

``ROVERNAV_CPU_DEVICES=N`` sets the count (1 turns the sharding off). Nothing changes
where JAX's CPU backend is already running (the count is fixed when it starts) or where
the user set ``jax_num_cpu_devices`` themselves.
"""

from __future__ import annotations

import os
from pathlib import Path


def _cgroup_cpus() -> int | None:
    """CPUs a cgroup v2 quota allows (``cpu.max``), or None where there is no quota."""
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
    except (OSError, ValueError):
        return None
    return None if quota == "max" else max(1, int(int(quota) // int(period)))


def usable_cpus() -> int:
    """CPUs this process may use: its affinity mask and cgroup quota, not the host's count
    (which a container can hide)."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cpus or 1, _cgroup_cpus() or cpus or 1))


def configure_cpu_devices() -> None:
    """Ask JAX for ``usable_cpus()`` CPU devices (or ``ROVERNAV_CPU_DEVICES``)."""
    raw = os.environ.get("ROVERNAV_CPU_DEVICES", "").strip()
    try:
        n = int(raw) if raw else usable_cpus()
    except ValueError:
        import warnings

        warnings.warn(f"ROVERNAV_CPU_DEVICES={raw!r} is not an integer; ignored", stacklevel=2)
        n = usable_cpus()
    n = max(1, n)
    import jax

    if n == 1 or jax.config.jax_num_cpu_devices != -1:
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backends already started: keep what they have
        pass
