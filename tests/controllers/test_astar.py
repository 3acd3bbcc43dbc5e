"""A* with the full map finds shortest paths; random is the floor."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.controllers import astar_cost_to_go, astar_policy, make_controller
from rovernav.envs.mars import MarsEnv
from rovernav.evaluation.rollout import rollout, summarize


def test_cost_to_go_by_hand():
    # 3x4, wall in column 1 except the bottom row: goal (0, 0), source (0, 2).
    obst = np.zeros((3, 4), bool)
    obst[0:2, 1] = True
    moves = jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]])
    g = np.asarray(astar_cost_to_go(jnp.asarray(obst), jnp.array([0, 0]), jnp.array([0, 2]), moves))
    # Path (0,2) -> (1,2) -> (2,2) -> (2,1) -> (2,0) -> (1,0) -> (0,0): 6 steps.
    assert g[0, 2] == 6
    assert g[0, 0] == 0 and g[1, 0] == 1 and g[2, 0] == 2 and g[2, 1] == 3


@pytest.mark.parametrize("size", [(8, 8), (10, 15), (20, 30)])
def test_astar_path_is_shortest(size):
    env = MarsEnv(*size)
    p = env.default_params
    pol = astar_policy(env, p)
    run = jax.jit(lambda k: rollout(env, p, pol, None, k, 200))
    for seed in range(3):
        res = summarize(run(jax.random.PRNGKey(seed)))
        assert res["success_rate"] == 1.0
        assert res["spl"] == 1.0  # every path as long as the BFS shortest path


def test_random_controller_rarely_succeeds():
    env = MarsEnv(10, 10)
    p = env.default_params
    pol = make_controller("random", env, p)
    res = summarize(jax.jit(lambda k: rollout(env, p, pol, None, k, 500))(jax.random.PRNGKey(0)))
    assert res["success_rate"] < 0.1 and res["collision_rate"] > 0.5
