"""rovernav: JAX-first deep RL for mobile-robot navigation.

Importing the package registers every world with Gymnasium under ``rovernav/``.
"""

__version__ = "0.1.0"

from rovernav.envs import gym as _gym  # noqa: E402,F401  (registers the Gymnasium ids)
