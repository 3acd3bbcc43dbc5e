"""Classical controllers and baselines, all through the common policy contract.

The controllers' modules (and with them JAX) load on first use of a name, so that
``rovernav list`` reads ``CONTROLLERS`` without JAX.
"""

import importlib

#: Each public name and the module of this package that holds it. No module may share a
#: name with one of these: importing ``rovernav.controllers.X`` sets the package's attribute
#: ``X`` to the module (why the random policy's module is ``uniform``).
_LAZY = {
    "astar_cost_to_go": "astar",
    "astar_policy": "astar",
    "BraitenbergConfig": "braitenberg",
    "braitenberg_policy": "braitenberg",
    "braitenberg_twist": "braitenberg",
    "IPCConfig": "ipc",
    "ipc_policy": "ipc",
    "ipc_twist": "ipc",
    "random_policy": "uniform",
    "VillelaConfig": "villela",
    "villela_policy": "villela",
    "villela_twist": "villela",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Controller names the CLI knows, with the envs they apply to.
CONTROLLERS = {
    "random": "uniform random actions (any env)",
    "astar": "A* on the full map, the prior-map upper bound (Mars envs)",
    "villela": "Villela's position controller (continuous Khepera position envs)",
    "ipc": "IPC position controller, PI on the heading (continuous Khepera position envs)",
    "villela-braitenberg": "Villela + Braitenberg IR avoidance (continuous Khepera position envs)",
    "ipc-braitenberg": "IPC + Braitenberg IR avoidance (continuous Khepera position envs)",
}


def _position_controller(name: str, env, env_params):
    from rovernav.controllers.braitenberg import BraitenbergConfig, braitenberg_policy
    from rovernav.controllers.ipc import IPCConfig, ipc_policy
    from rovernav.controllers.villela import VillelaConfig, villela_policy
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


def check_controller(name: str) -> None:
    """``KeyError`` naming the known controllers where ``name`` is not one (no JAX)."""
    if name not in CONTROLLERS:
        raise KeyError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")


def make_controller(name: str, env, env_params):
    """The named controller (``CONTROLLERS``) as a ``Policy`` for ``env``.

    Raises ``KeyError`` for an unknown name and ``ValueError`` for a controller used on an
    env it does not apply to.
    """
    check_controller(name)
    if name == "random":
        from rovernav.controllers.uniform import random_policy

        return random_policy(env, env_params)
    if name == "astar":
        from rovernav.controllers.astar import astar_policy

        return astar_policy(env, env_params)
    return _position_controller(name, env, env_params)  # the four Khepera controllers


__all__ = ["CONTROLLERS", "check_controller", "make_controller", *_LAZY]
