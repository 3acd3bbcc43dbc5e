"""rovernav: JAX-first deep RL for mobile-robot navigation.

Importing the package registers every world with Gymnasium under ``rovernav/``. It does not
import JAX (the registry's entry points do, when an env is made).
"""

__version__ = "0.1.0"

from rovernav._devices import configure_cpu_devices as _configure_cpu_devices

# One CPU device per usable core, before anything starts JAX's backends: the driver shards
# seeds over them (see ``_devices.py``).
_configure_cpu_devices()

from rovernav.envs.registry import register_all as _register_all  # noqa: E402

_register_all()
