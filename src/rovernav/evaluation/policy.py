"""The one policy contract shared by learned agents and classical controllers.

``init(key, params) -> carry`` and ``act(carry, obs, env_state, key) -> (action, carry)``,
both pure and jit-able. ``env_state`` is there for privileged baselines (A* with the full
map); learned agents must not read it.

One addition to DESIGN.md's contract: an optional ``begin(carry, obs, env_state) -> carry``
that the rollout calls on the first observation of each episode. A planner computes its
plan there once; planning inside ``act`` would re-plan on every step, because under
``vmap`` a "plan only when t == 0" branch is evaluated on both sides.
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
    begin: Callable[[Any, Any, Any], Any] | None = None
