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
