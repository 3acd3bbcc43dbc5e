"""Classical controllers and baselines, all through the common policy contract."""

from rovernav.controllers.astar import astar_cost_to_go, astar_policy
from rovernav.controllers.braitenberg import (
    BraitenbergConfig,
    braitenberg_policy,
    braitenberg_twist,
)
from rovernav.controllers.ipc import IPCConfig, ipc_policy, ipc_twist
from rovernav.controllers.random_policy import random_policy
from rovernav.controllers.villela import VillelaConfig, villela_policy, villela_twist

#: Controller names the CLI knows, with the envs they apply to.
CONTROLLERS = {
    "random": "uniform random actions (any env)",
    "astar": "A* on the full map, the prior-map upper bound (Mars envs)",
    "villela": "Villela's position controller (continuous Khepera position envs)",
    "ipc": "IPC position controller, PI on the heading (continuous Khepera position envs)",
    "villela-braitenberg": "Villela + Braitenberg IR avoidance (continuous Khepera position envs)",
    "ipc-braitenberg": "IPC + Braitenberg IR avoidance (continuous Khepera position envs)",
}

_POSITION = ("villela", "ipc", "villela-braitenberg", "ipc-braitenberg")


def _position_controller(name: str, env, env_params):
    from rovernav.envs.position import PositionEnv

    inner = env
    while not isinstance(inner, PositionEnv) and hasattr(inner, "env"):
        inner = inner.env  # look through wrappers
    if not isinstance(inner, PositionEnv):
        raise ValueError(
            f"controller {name!r} drives the Khepera position envs "
            f"(rovernav/KheperaPositionContinuous-*), not {getattr(env, 'name', env)!r}"
        )
    if not inner.continuous:
        raise ValueError(
            f"controller {name!r} outputs a continuous (v, w) action; {inner.name!r} has "
            "discrete actions, use the Continuous id (rovernav/KheperaPositionContinuous-*)"
        )
    v_max, w_max = float(env_params.v_max), float(env_params.w_max)
    base_name = name.split("-")[0]
    if base_name == "villela":
        base = villela_policy(VillelaConfig(v_max=v_max, w_max=w_max))
    else:
        base = ipc_policy(IPCConfig(v_max=v_max, w_max=w_max))
    if not name.endswith("-braitenberg"):
        return base
    config = BraitenbergConfig(v_max=v_max, w_max=w_max, axle_length=float(env_params.axle_length))
    return braitenberg_policy(base, config)


def make_controller(name: str, env, env_params):
    """The named controller (``CONTROLLERS``) as a ``Policy`` for ``env``.

    Raises ``KeyError`` for an unknown name and ``ValueError`` for a controller used on an
    env it does not apply to.
    """
    if name == "random":
        return random_policy(env, env_params)
    if name == "astar":
        return astar_policy(env, env_params)
    if name in _POSITION:
        return _position_controller(name, env, env_params)
    raise KeyError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")


__all__ = [
    "CONTROLLERS",
    "BraitenbergConfig",
    "IPCConfig",
    "VillelaConfig",
    "astar_cost_to_go",
    "astar_policy",
    "braitenberg_policy",
    "braitenberg_twist",
    "ipc_policy",
    "ipc_twist",
    "make_controller",
    "random_policy",
    "villela_policy",
    "villela_twist",
]
