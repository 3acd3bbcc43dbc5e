"""Functional environments (gymnax-shaped) and their Gymnasium adapters.

The spaces and ``Env`` come from ``rovernav.envs.core`` on first use, so that importing
``rovernav.envs.registry`` (what ``import rovernav`` does) needs no JAX.
"""

__all__ = ["Box", "Dict", "Discrete", "Env", "Space"]


def __getattr__(name):
    if name in __all__:
        from rovernav.envs import core

        return getattr(core, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
