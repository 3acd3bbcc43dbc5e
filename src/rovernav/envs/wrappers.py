"""Composable wrappers over the functional env contract.

* ``AutoReset``: resets a finished episode inside ``step`` and keeps the final observation
  in ``info["final_obs"]`` so learners can bootstrap truncated episodes correctly.
* ``VmapEnv``: a batch of copies sharing one ``params``; ``reset`` takes one key and splits.
* ``EpisodeStats``: running return and length, reported on the step that ends an episode.
* ``FlattenGoal``: the flat-vector view of a goal-dict env (``env.goal_input``).
* ``ActionRepeat``: each action held for ``repeat`` steps of the wrapped env (frame skip).
* ``CustomReward``: the reward of a user's function of the step (``RewardStep``) in place
  of the env's (``rovernav train --reward FILE.py:FUNCTION``; ``envs/reward.py`` loads it).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from rovernav.envs.core import Box, Env


class Wrapper(Env):
    """Forwards everything to ``self.env``; subclasses override what they change."""

    def __init__(self, env: Env):
        self.env = env
        self.name = env.name

    def __getattr__(self, name: str) -> Any:
        # Only called when normal lookup fails: expose the inner env's extras (goal_input,
        # compute_reward, height, ...).
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def default_params(self):
        return self.env.default_params

    def reset_env(self, key, params):
        return self.env.reset_env(key, params)

    def step_env(self, key, state, action, params):
        return self.env.step_env(key, state, action, params)

    def observation_space(self, params):
        return self.env.observation_space(params)

    def action_space(self, params):
        return self.env.action_space(params)

    def max_episode_steps(self, params) -> int:
        return self.env.max_episode_steps(params)

    def render(self, state, params):
        return self.env.render(state, params)

    def mirror(self, params):
        return self.env.mirror(params)

    def mirror_unsensed(self, params):
        return self.env.mirror_unsensed(params)


def _where_tree(cond, a, b):
    return jax.tree.map(lambda x, y: jnp.where(cond, x, y), a, b)


class AutoReset(Wrapper):
    """Reset finished episodes inside ``step``.

    The returned observation is the first of the new episode; ``info["final_obs"]`` holds
    the last observation of the finished one (equal to the returned one when not done).
    Reset is computed every step and selected, which keeps ``step`` branch-free under
    ``vmap``; keep ``reset`` cheap (the Mars env's scene bank does).
    """

    def step_env(self, key, state, action, params):
        if getattr(self.env, "stochastic_step", True):
            k_step, k_reset = jax.random.split(key)
        else:
            # The env's step ignores its key, so the reset may use it: one hash less per
            # copy and step, a visible share of a cheap step's cost.
            k_step = k_reset = key
        obs, state_st, reward, terminated, truncated, info = self.env.step_env(
            k_step, state, action, params
        )
        done = jnp.logical_or(terminated, truncated)
        obs_re, state_re = self.env.reset_env(k_reset, params)
        info = dict(info)
        info["final_obs"] = obs
        return (
            _where_tree(done, obs_re, obs),
            _where_tree(done, state_re, state_st),
            reward,
            terminated,
            truncated,
            info,
        )


@struct.dataclass
class StatsState:
    env_state: Any  # the wrapped env's state
    episode_return: jax.Array  # float32 (): return of the running episode
    episode_length: jax.Array  # int32 (): steps of the running episode


class EpisodeStats(Wrapper):
    """Adds ``episode_return``/``episode_length`` of the finished episode to ``info``.

    Wrap *inside* ``AutoReset`` (``AutoReset(EpisodeStats(env))``) or outside it; outside,
    the counters restart when ``terminated | truncated``.
    """

    def reset_env(self, key, params):
        obs, s = self.env.reset_env(key, params)
        return obs, StatsState(s, jnp.float32(0.0), jnp.int32(0))

    def step_env(self, key, state, action, params):
        obs, s, reward, terminated, truncated, info = self.env.step_env(
            key, state.env_state, action, params
        )
        ret = state.episode_return + reward
        length = state.episode_length + 1
        done = jnp.logical_or(terminated, truncated)
        info = dict(info)
        info["episode_return"] = ret
        info["episode_length"] = length
        new = StatsState(s, jnp.where(done, 0.0, ret), jnp.where(done, 0, length))
        return obs, new, reward, terminated, truncated, info

    def render(self, state, params):
        return self.env.render(state.env_state, params)


class VmapEnv(Wrapper):
    """``num_envs`` copies; ``reset(key)`` splits the key, ``step`` takes batched actions."""

    def __init__(self, env: Env, num_envs: int):
        super().__init__(env)
        self.num_envs = int(num_envs)

    def reset_env(self, key, params):
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.reset_env, in_axes=(0, None))(keys, params)

    def step_env(self, key, state, action, params):
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.step_env, in_axes=(0, 0, 0, None))(keys, state, action, params)

    def render(self, state, params):
        return self.env.render(jax.tree.map(lambda x: x[0], state), params)


class FlattenGoal(Wrapper):
    """Flat ``Box`` observations ``env.goal_input(obs_dict)`` for a goal-dict env."""

    def _flat(self, obs):
        return self.env.goal_input(obs)

    def reset_env(self, key, params):
        obs, s = self.env.reset_env(key, params)
        return self._flat(obs), s

    def step_env(self, key, state, action, params):
        obs, s, r, term, trunc, info = self.env.step_env(key, state, action, params)
        if "final_obs" in info:
            info = dict(info)
            info["final_obs"] = self._flat(info["final_obs"])
        return self._flat(obs), s, r, term, trunc, info

    def observation_space(self, params):
        return Box(-1.0, 1.0, (self.env.goal_input_size,), jnp.float32)

    def mirror(self, params):
        return None  # the inner env's map is for its dict observations

    def mirror_unsensed(self, params):
        return None


class ActionRepeat(Wrapper):
    """Hold each action for ``repeat`` steps of the wrapped env (Mnih et al.'s frame skip).

    One step of this env is up to ``repeat`` steps of the inner one; it stops early when
    the inner episode ends (later sub-steps change nothing). The reward is the sub-steps'
    rewards discounted within the step, ``r_0 + discount r_1 + discount^2 r_2 + ...``, so a
    learner that discounts its own steps by ``discount ** repeat`` sees the returns of the
    inner env exactly (``discount=1``: the plain sum) as long as a time limit never falls
    inside a held step (the agents refuse a ``repeat`` that does not divide the limit).
    ``info`` is the last sub-step's, with each boolean entry OR-ed over the sub-steps (a
    target reached mid-step is kept), ``info["reward_terms"]`` (if the env gives it)
    discounted and summed like the reward, and ``info["substeps"]`` the inner steps taken.
    ``max_episode_steps`` is the inner limit in held steps, rounded up.
    """

    def __init__(self, env: Env, repeat: int, discount: float = 1.0):
        super().__init__(env)
        if int(repeat) < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        self.repeat = int(repeat)
        self.discount = float(discount)

    def max_episode_steps(self, params) -> int:
        return -(-self.env.max_episode_steps(params) // self.repeat)

    def step_env(self, key, state, action, params):
        keys = jax.random.split(key, self.repeat)
        obs, s, reward, term, trunc, info = self.env.step_env(keys[0], state, action, params)
        info = dict(info)
        info["substeps"] = jnp.int32(1)

        def sub(carry, k):
            obs, s, ret, scale, term, trunc, info = carry
            done = term | trunc
            o2, s2, r2, te2, tr2, i2 = self.env.step_env(k, s, action, params)
            scale = scale * self.discount
            i2 = dict(i2)
            i2["substeps"] = info["substeps"] + 1
            merged = jax.tree.map(
                lambda a, b: (a | b) if jnp.asarray(a).dtype == jnp.bool_ else b, info, i2
            )
            if "reward_terms" in info:
                merged["reward_terms"] = jax.tree.map(
                    lambda a, b: a + scale * b, info["reward_terms"], i2["reward_terms"]
                )
            new = (o2, s2, ret + scale * r2, scale, te2, tr2, merged)
            old = (obs, s, ret, scale, term, trunc, info)
            return _where_tree(done, old, new), None

        carry = (obs, s, reward, jnp.float32(1.0), term, trunc, info)
        if self.repeat > 1:
            carry, _ = jax.lax.scan(sub, carry, keys[1:])
        obs, s, reward, _, term, trunc, info = carry
        return obs, s, reward.astype(jnp.float32), term, trunc, info


@struct.dataclass
class RewardStep:
    """What a custom reward function sees of one step of one (unbatched) env.

    ``obs`` / ``next_obs`` are the observations before and after the step (``next_obs`` is
    the episode's last one when it ends here), ``reward`` the env's own reward of the step,
    ``state`` / ``next_state`` the env's states (their fields are the world's, e.g.
    ``MarsState.pos`` and ``.goal``), ``params`` its params. All are JAX arrays inside a
    jitted step: write the function with ``jax.numpy``, no Python branching on values.
    """

    obs: Any
    action: Any
    next_obs: Any
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    info: dict
    state: Any
    next_state: Any
    params: Any


class CustomReward(Wrapper):
    """The env with its reward replaced by ``fn(RewardStep) -> float``, each step.

    Wrap the bare env (inside ``AutoReset``, as the agents do), so ``fn`` sees the real
    last observation of an episode. Terminations, observations and ``info`` stay the env's;
    ``info["reward_terms"]`` gains ``"custom"`` (the new reward) and ``"env"`` (the env's).
    ``fn`` must return one float per step; ``check`` traces it once (no compile) and says
    what is wrong. Agents that recompute rewards for relabelled goals (``dqn-her``,
    ``gdh-dqn``) refuse a custom reward: their relabelled rewards would be the env's.
    """

    custom_reward = True

    def __init__(self, env: Env, fn, name: str | None = None):
        super().__init__(env)
        if not callable(fn):
            raise TypeError(f"the reward function must be callable, got {type(fn).__name__}")
        self.fn = fn
        self.fn_name = name or getattr(fn, "__name__", "reward")

    def _step(self, key, state, action, params):
        """The env's step and ``fn``'s raw result for it."""
        prev = self.env.get_obs(state, params)
        obs, s, reward, term, trunc, info = self.env.step_env(key, state, action, params)
        step = RewardStep(prev, action, obs, reward, term, trunc, info, state, s, params)
        return (obs, s, reward, term, trunc, info), self.fn(step)

    def step_env(self, key, state, action, params):
        (obs, s, reward, term, trunc, info), out = self._step(key, state, action, params)
        new = jnp.asarray(out, jnp.float32)
        info = dict(info)
        info["reward_terms"] = {**info.get("reward_terms", {}), "custom": new, "env": reward}
        return obs, s, new, term, trunc, info

    def check(self, params) -> None:
        """Trace one reset and step with ``fn`` (``jax.eval_shape``: nothing runs); a
        ``ValueError`` naming the problem if ``fn`` fails or returns other than one float."""
        from rovernav.envs.reward import first_line

        name = self.fn_name

        def one(key):
            _, s = self.env.reset_env(key, params)
            action = self.env.action_space(params).sample(key)
            return self._step(key, s, action, params)[1]

        try:
            out = jax.eval_shape(one, jax.random.PRNGKey(0))
        except Exception as e:  # the user's code: any error is theirs to see, in one line
            raise ValueError(
                f"{name}: the reward function failed on a step ({first_line(e)})"
            ) from None
        leaves = jax.tree.leaves(out)
        if len(leaves) != 1 or not hasattr(leaves[0], "shape"):
            raise ValueError(f"{name}: the reward function must return one number, got {out!r}")
        (r,) = leaves
        if r.shape != ():
            raise ValueError(
                f"{name}: the reward function must return one number per step, got an "
                f"array of shape {tuple(r.shape)}"
            )
        numeric = jnp.issubdtype(r.dtype, jnp.floating) or jnp.issubdtype(r.dtype, jnp.integer)
        if not numeric and r.dtype != jnp.bool_:
            raise ValueError(f"{name}: the reward function must return a number, got {r.dtype}")
