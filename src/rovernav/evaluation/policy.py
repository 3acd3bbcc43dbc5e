"""The one policy contract shared by learned agents and classical controllers.

``init(key, params) -> carry`` and ``act(carry, obs, env_state, key) -> (action, carry)``,
both pure and jit-able. ``env_state`` is there for privileged baselines (A* with the full
map); learned agents must not read it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Policy:
    name: str
    init: Callable[[Any, Any], Any]
    act: Callable[[Any, Any, Any, Any], tuple[Any, Any]]
