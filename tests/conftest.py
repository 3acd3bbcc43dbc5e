import os
import subprocess
import sys

import pytest

# Tests run on the CPU with a small, deterministic footprint.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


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
