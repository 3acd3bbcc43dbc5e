import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

# Tests run on the CPU with a small, deterministic footprint.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
# JAX's persistent compilation cache: the CLI tests' subprocesses and the xdist workers
# compile the same training and evaluation programs again and again, and compiling is most
# of the suite's time (the position-control study fixture: 70 s cold, 26 s warm, measured).
# Set before anything imports jax; subprocesses inherit it. `make clean` removes it.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR",
    str(Path(__file__).resolve().parent.parent / ".jax_cache"),
)
# No size cap: JAX's capped (LRU) cache warns on entries an uncapped run wrote, and a whole
# suite writes ~40 MiB; `make clean` empties it.
# Every program, not only those that took over JAX's default 1 s to compile: the suite's
# processes (two workers, the CLI tests' subprocesses, Ray's workers) compile the same small
# programs (the op-by-op primitives of eager code, evaluation and rollout programs) again
# and again. Measured with cold caches on a 2-core AMD EPYC, one run each way, the same tree:
# pytest 858 s against 1,053 s, the tests' summed time 1,666 s against 2,052 s (every large
# test file faster); the cache then holds ~2,400 programs, 42 MiB.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# Two CPU devices whatever the machine, so that every test that trains several seeds goes
# through the driver's seed sharding (rovernav._devices) as a user's run on two cores does.
os.environ.setdefault("ROVERNAV_CPU_DEVICES", "2")


@pytest.fixture(scope="session")
def cli():
    """Run ``python -m rovernav.cli ARGS`` as a user would; returns the CompletedProcess."""

    def run(*args, timeout=600):
        env = dict(os.environ, JAX_PLATFORMS="cpu")
        return subprocess.run(
            [sys.executable, "-m", "rovernav.cli", *map(str, args)],
            capture_output=True,
            text=True,
            env=env,
            timeout=timeout,
        )

    return run


def run_main(capsys, *args):
    """``rovernav ARGS`` through ``rovernav.cli.main`` in this process (the command's own
    checks and messages without a process start): returns (exit code, stdout, stderr)."""
    from rovernav.cli import main

    capsys.readouterr()
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def cli_main(capsys):
    """``run_main`` bound to this test's ``capsys``."""
    return functools.partial(run_main, capsys)


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker per CPU this process may use (affinity and cgroup quota, not
    the host's count, which a container can hide), at most one per 3 GiB of memory, 8 at
    most (a file is the unit of work; more workers than that wait on the slowest files)."""
    from rovernav._devices import usable_cpus

    cpus = usable_cpus()
    try:
        mem_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        mem_gib = 3 * cpus
    return max(1, min(cpus, int(mem_gib // 3), 8))
