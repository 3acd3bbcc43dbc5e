"""Uniform random actions: the floor every learned agent must beat."""

from __future__ import annotations

from rovernav.evaluation.policy import Policy


def random_policy(env, env_params) -> Policy:
    space = env.action_space(env_params)

    def init(key, params):
        return ()

    def act(carry, obs, env_state, key):
        return space.sample(key), carry

    return Policy(name="random", init=init, act=act)
