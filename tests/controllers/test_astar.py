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
    for seed in range(3):  # one compiled program (rollout's), three keys
        res = summarize(rollout(env, p, pol, None, jax.random.PRNGKey(seed), 200))
        assert res["success_rate"] == 1.0
        assert res["spl"] == 1.0  # every path as long as the BFS shortest path


def test_random_controller_rarely_succeeds():
    env = MarsEnv(10, 10)
    p = env.default_params
    pol = make_controller("random", env, p)
    res = summarize(rollout(env, p, pol, None, jax.random.PRNGKey(0), 500))
    assert res["success_rate"] < 0.1 and res["collision_rate"] > 0.5


def test_best_tour_by_hand():
    from rovernav.envs.mars.multigoal import best_tour

    # Start -> goals 0, 1, 2 at 5, 1, 4; between them 0-1: 4, 0-2: 9, 1-2: 3.
    d = jnp.array([[5, 1, 4], [0, 4, 9], [4, 0, 3], [9, 3, 0]])
    length, order = best_tour(d)
    # Orders: 012 5+4+3=12, 021 5+9+3=17, 102 1+4+9=14, 120 1+3+9=13, 201 4+9+4=17, 210 4+3+4=11.
    assert int(length) == 11 and order.tolist() == [2, 1, 0]


def test_astar_visits_goals_in_the_shortest_order_not_the_list_order():
    from rovernav.envs.mars.multigoal import MarsMultiEnv

    env = MarsMultiEnv(7, 7, n_goals=3)
    p = env.default_params
    obst = np.ones((7, 7), bool)
    obst[3, :] = False  # a plus: row 3 and column 3 free, start at the centre
    obst[:, 3] = False
    # Goals A (3, 0), B (0, 3), C (3, 5): 3, 3 and 2 steps from the centre. Tours: list
    # order A, B, C 3 + 6 + 5 = 14 steps, B, A, C 14 as well; the other four orders 13.
    state = env.state_from_map(jnp.asarray(obst), (3, 3), [(3, 0), (0, 3), (3, 5)])
    assert int(state.shortest) == 13
    pol = astar_policy(env, p)
    obs = env.get_obs(state, p)
    carry = pol.begin(pol.init(jax.random.PRNGKey(0), None), obs, state)
    path = []
    for t in range(30):
        a, carry = pol.act(carry, obs, state, jax.random.PRNGKey(t))
        obs, state, r, term, trunc, info = env.step(jax.random.PRNGKey(t), state, a, p)
        path.append(tuple(int(v) for v in state.pos))
        if term or trunc:
            break
    assert bool(info["is_success"]) and len(path) == 13  # not the list order's 14


@pytest.mark.parametrize("size", [(10, 10), (20, 30)])
def test_astar_multigoal_tours_are_shortest(size):
    from rovernav.envs.mars.multigoal import MarsMultiEnv

    env = MarsMultiEnv(*size)
    p = env.default_params
    pol = astar_policy(env, p)
    res = summarize(rollout(env, p, pol, None, jax.random.PRNGKey(3), 200))
    assert res["success_rate"] == 1.0 and res["spl"] == 1.0  # each tour as long as the shortest


def test_astar_refuses_a_world_without_a_grid():
    from rovernav.envs.position import PositionEnv

    env = PositionEnv(continuous=True)
    with pytest.raises(ValueError, match="plans on the Mars grid envs"):
        astar_policy(env, env.default_params)
