"""Classical controllers and baselines, all through the common policy contract."""

from rovernav.controllers.astar import astar_cost_to_go, astar_policy
from rovernav.controllers.random_policy import random_policy

#: Controller names the CLI knows, with the envs they apply to.
CONTROLLERS = {
    "random": "uniform random actions (any env)",
    "astar": "A* on the full map, the prior-map upper bound (Mars envs)",
}


def make_controller(name: str, env, env_params):
    if name == "random":
        return random_policy(env, env_params)
    if name == "astar":
        return astar_policy(env, env_params)
    raise KeyError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")


__all__ = ["CONTROLLERS", "astar_cost_to_go", "astar_policy", "make_controller", "random_policy"]
