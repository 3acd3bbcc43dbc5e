"""rovernav: JAX-first deep RL for mobile-robot navigation.

Importing the package registers every world with Gymnasium under ``rovernav/``.
"""

__version__ = "0.1.0"

from rovernav._devices import configure_cpu_devices as _configure_cpu_devices

# One CPU device per usable core, before anything starts JAX's backends: the driver shards
# seeds over them (see ``_devices.py``).
_configure_cpu_devices()

from rovernav.envs import gym as _gym  # noqa: E402,F401  (registers the Gymnasium ids)
