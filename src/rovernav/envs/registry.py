"""The registry of every rovernav id, without JAX: what ``import rovernav`` runs.

Each id names a factory that imports its functional env (and with it JAX) only when an env
is made, and Gymnasium's entry points are strings into ``rovernav.envs.gym``: registering
the ids, ``rovernav --help`` and the command line's usage errors cost no JAX import
(``rovernav --help`` 0.47-0.54 s against 2.99-3.50 s with it, 3 runs each, 2-core AMD EPYC).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rovernav.envs.core import Env

NAMESPACE = "rovernav"
#: The module that holds the Gymnasium adapters and the entry points.
GYM_MODULE = "rovernav.envs.gym"


@dataclass(frozen=True)
class EnvSpec:
    """One registered world: its id, factory and a one-line description."""

    id: str
    factory: Any
    kwargs: dict
    description: str

    def make(self, **overrides):
        return self.factory(**{**self.kwargs, **overrides})


def _mars(**kw):
    from rovernav.envs.mars import MarsEnv

    return MarsEnv(**kw)


def _mars_multi(**kw):
    from rovernav.envs.mars.multigoal import MarsMultiEnv

    return MarsMultiEnv(**kw)


ENV_SPECS: dict[str, EnvSpec] = {}
for _h, _w in [(10, 10), (20, 20), (20, 30)]:
    _id = f"{NAMESPACE}/Mars-{_h}x{_w}-v0"
    ENV_SPECS[_id] = EnvSpec(
        _id,
        _mars,
        {"height": _h, "width": _w},
        f"Mars grid {_h}x{_w}, single goal, dense irregular obstacles (Zhou et al. 2024)",
    )
    _id = f"{NAMESPACE}/Mars-{_h}x{_w}-MultiGoal-v0"
    ENV_SPECS[_id] = EnvSpec(
        _id,
        _mars_multi,
        {"height": _h, "width": _w, "n_goals": 3},
        f"Mars grid {_h}x{_w}, 3 goals to visit in any order (Zhou et al. 2024)",
    )


def _position(**kw):
    from rovernav.envs.position import PositionEnv

    return PositionEnv(**kw)


# Khepera IV position control (Quiroga et al. 2022). Three targets TP1-TP3 in order:
# gym.make(id, n_targets=3) on any of these ids.
for _kind, _cont in [("", False), ("Continuous", True)]:
    for _suffix, _obst in [("", False), ("-Obstacles", True)]:
        _id = f"{NAMESPACE}/KheperaPosition{_kind}{_suffix}-v0"
        ENV_SPECS[_id] = EnvSpec(
            _id,
            _position,
            {"continuous": _cont, "obstacles": _obst},
            f"Khepera IV position control, {'continuous (v, w)' if _cont else '3 discrete'} "
            f"actions, {'obstacles' if _obst else 'no obstacles'} (Quiroga et al. 2022)",
        )


def check_env_id(env_id: str) -> None:
    """``KeyError`` naming the known ids where ``env_id`` is not one (no JAX)."""
    if env_id not in ENV_SPECS:
        known = ", ".join(ENV_SPECS)
        raise KeyError(f"unknown env id {env_id!r} (known: {known})")


def make_env(env_id: str, **overrides) -> Env:
    """The functional env for a registered id (``overrides`` go to the constructor)."""
    check_env_id(env_id)
    return ENV_SPECS[env_id].make(**overrides)


def register_all() -> None:
    """Register every id with Gymnasium (idempotent)."""
    import gymnasium as gym

    for spec_id in ENV_SPECS:
        if spec_id in gym.registry:
            continue
        gym.register(
            id=spec_id,
            # Strings, not the functions: a spec with callables cannot go to JSON.
            entry_point=f"{GYM_MODULE}:_gym_entry",
            kwargs={"spec_id": spec_id},
            vector_entry_point=f"{GYM_MODULE}:_gym_vector_entry",
            disable_env_checker=True,
        )
