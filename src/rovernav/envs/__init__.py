"""Functional environments (gymnax-shaped) and their Gymnasium adapters."""

from rovernav.envs.core import Box, Dict, Discrete, Env, Space

__all__ = ["Box", "Dict", "Discrete", "Env", "Space"]
