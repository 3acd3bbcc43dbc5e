"""Example reward functions for the Mars worlds: ``rovernav train ... --reward FILE:NAME``.

Each takes one ``rovernav.envs.wrappers.RewardStep`` of one env and returns the step's
reward, written in ``jax.numpy`` (it runs inside the jitted training step)::

    rovernav train rovernav/Mars-10x10-v0 dqn --reward examples/rewards/mars.py:shaped

``s.reward`` is the env's own sparse reward (-1 a step, 0 at the goal, -50 a collision);
``s.state`` / ``s.next_state`` are ``MarsState`` (``pos``, ``goal``, ``t``, ...) before and
after the step; ``s.obs`` / ``s.next_obs`` the observation dicts.
"""

import jax.numpy as jnp

GAMMA = 0.98  # the DQN agents' default discount; potential shaping wants the agent's own


def shaped(s):
    """Potential-based shaping (Ng et al. 1999) with phi = -(L1 distance to the goal):
    the reward DQN-SHAPE builds in, here written by a user for plain DQN."""
    d0 = jnp.abs(s.state.goal - s.state.pos).sum()
    d1 = jnp.abs(s.next_state.goal - s.next_state.pos).sum()
    return s.reward + GAMMA * (-d1) - (-d0)


def cautious(s):
    """``shaped`` minus 0.1 for each obstacle among the 8 cells around the rover after
    the step (the 3x3 centre of its 5x5 occupancy window, ``next_obs["observation"]``)."""
    window = s.next_obs["observation"][:25].reshape(5, 5).astype(jnp.float32)
    near = window[1:4, 1:4].sum() - window[2, 2]
    return shaped(s) - 0.1 * near
