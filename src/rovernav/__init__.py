"""rovernav: JAX-first deep RL for mobile-robot navigation.

Importing the package registers every world with Gymnasium under ``rovernav/``.
"""

__version__ = "0.1.0"

from rovernav._compile import configure_xla_cpu as _configure_xla_cpu
from rovernav._devices import configure_cpu_devices as _configure_cpu_devices

# Before anything starts JAX's backends: XLA's own CPU code for the small networks'
# matrix products (see ``_compile.py``), and one CPU device per usable core, over which
# the driver shards seeds (see ``_devices.py``).
_configure_xla_cpu()
_configure_cpu_devices()

from rovernav.envs import gym as _gym  # noqa: E402,F401  (registers the Gymnasium ids)
