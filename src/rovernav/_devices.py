"""How many CPU devices JAX should make: one per core this process may use.

XLA runs each device's program on its own thread, while a small program on one device
uses one core (XLA's CPU backend does not split a 128 x 128 matrix product across
threads). The training driver shards the vmapped seed axis over the devices, so a run of
several seeds uses every core. Measured (DQN, Mars 10x10, MLP 128-128, batch 128, one
update per env step, 8 seeds, 2-core CPU): 1,532 env steps/s on one device, 2,590 on two.

``ROVERNAV_CPU_DEVICES=N`` sets the count (1 turns the sharding off). Without it, a count
the user gave JAX (``JAX_NUM_CPU_DEVICES``, ``jax_num_cpu_devices``) stays. Nothing changes
where JAX's CPU backend is already running (the count is fixed when it starts).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: JAX's own environment variable for ``jax_num_cpu_devices``.
JAX_VARIABLE = "JAX_NUM_CPU_DEVICES"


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
    """Ask JAX for ``usable_cpus()`` CPU devices (or ``ROVERNAV_CPU_DEVICES``).

    Before JAX is imported this sets ``JAX_NUM_CPU_DEVICES``, which JAX reads when it is
    imported, instead of importing JAX here (2.7 s: ``import rovernav`` and the command
    line's help and usage errors need no JAX). The variable stays in the environment, so a
    process started from this one (the studies' ``--jobs`` and Ray workers) makes the same
    devices; ``ROVERNAV_CPU_DEVICES`` given to such a process still decides there. Once JAX
    is imported, its config is updated instead.
    """
    raw = os.environ.get("ROVERNAV_CPU_DEVICES", "").strip()
    try:
        n = int(raw) if raw else usable_cpus()
    except ValueError:
        import warnings

        warnings.warn(f"ROVERNAV_CPU_DEVICES={raw!r} is not an integer; ignored", stacklevel=2)
        raw, n = "", usable_cpus()
    n = max(1, n)
    if "jax" not in sys.modules:
        # A count already in JAX's variable (the user's, or this process's parent's) stays
        # unless ROVERNAV_CPU_DEVICES names one.
        if raw or not os.environ.get(JAX_VARIABLE, "").strip():
            os.environ[JAX_VARIABLE] = str(n)
        return
    import jax

    if not raw and (n == 1 or jax.config.jax_num_cpu_devices != -1):
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backends already started: keep what they have
        pass
