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


def held_policy(name: str, choose: Callable[[Any, Any], Any], repeat: int, example: Any) -> Policy:
    """A learned policy's greedy choice ``choose(params, obs)`` made every ``repeat`` steps
    of an episode and held in between, as its agent was trained (``action_repeat``; the
    env's ``ActionRepeat`` wrapper). ``example``: an action of the right shape and dtype.
    With ``repeat = 1`` it chooses every step."""
    import jax.numpy as jnp

    k = int(repeat)

    def init(key, params):
        return params, jnp.int32(0), jnp.zeros_like(example)

    def act(carry, obs, env_state, key):
        params, t, held = carry
        a = choose(params, obs)
        if k > 1:
            a = jnp.where(t % k == 0, a, held)
        a = a.astype(held.dtype)
        return a, (params, t + 1, a)

    return Policy(name=name, init=init, act=act)
