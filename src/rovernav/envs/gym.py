"""Gymnasium adapters of every rovernav id (the ids and their registration:
``envs/registry.py``).

``import rovernav`` registers the ids, so ``gymnasium.make("rovernav/Mars-10x10-v0")``
works; so does ``gymnasium.make("rovernav:rovernav/Mars-10x10-v0")`` without the import.
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rovernav.envs.core import Env, to_gym_space
from rovernav.envs.registry import ENV_SPECS, make_env
from rovernav.envs.wrappers import AutoReset, VmapEnv


def _np(tree):
    return jax.tree.map(np.asarray, tree)


def _py_info(info: dict) -> dict:
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = _py_info(v)
        else:
            a = np.asarray(v)
            out[k] = a.item() if a.ndim == 0 else a
    return out


def key_from_seed(seed: int) -> jax.Array:
    """The PRNG key of a Gymnasium seed, keeping all of its bits.

    ``jax.random.PRNGKey(seed)`` keeps only the low 32 bits where JAX runs without 64-bit
    ints (seeds 3 and 3 + 2**32 gave the same episodes) and overflows from 2**63. A seed
    below 2**64 becomes the key ``PRNGKey`` would make with 64-bit ints (high word, low
    word; below 2**32 that is ``PRNGKey(seed)`` itself); larger seeds are hashed to 64 bits.
    """
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    if seed >= 2**64:
        seed = int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])
    return jnp.asarray([seed >> 32, seed & 0xFFFFFFFF], dtype=jnp.uint32)


def _check_action(space: gym.Space, action, batch: int | None = None) -> None:
    """Refuse, with one line naming the space, an action the jitted step would misread.

    A ``Discrete(n)`` action must be one integer in ``[0, n)`` (JAX clamps an index out of
    range without a word, and an array of several broadcast into a shape error deep in
    the step); a ``Box`` action must be numbers of the box's shape (out-of-range and
    non-finite values are then the env's to clip, see its docstring). ``batch`` is the
    vector env's copy count: one such action per copy.
    """
    lead = () if batch is None else (batch,)
    what = "action" if batch is None else f"actions (one per each of the {batch} copies)"
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):
        a = np.asarray(None)
    if isinstance(space, gym.spaces.Discrete):
        lo, n = int(space.start), int(space.n)
        ok = a.shape == lead and a.dtype.kind in "iu" and bool(np.all((a >= lo) & (a < lo + n)))
        if not ok:
            shape = "one integer" if batch is None else f"integers of shape {lead}"
            raise ValueError(f"{what} {action!r} not in {space}: {shape} in [{lo}, {lo + n})")
    elif isinstance(space, gym.spaces.Box):
        shape = (*lead, *space.shape)
        if a.shape != shape or a.dtype.kind not in "iuf":
            raise ValueError(f"{what} {action!r} not in {space}: numbers of shape {shape}")


def _check_render_mode(render_mode) -> None:
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")


class GymEnv(gym.Env):
    """One functional env as a ``gymnasium.Env`` (jitted reset/step, numpy in and out).

    ``gymnasium.make`` builds ``GymGoalEnv`` (with ``compute_reward``) for the goal-dict
    worlds and this class for the others: Stable-Baselines3 takes any env with a
    ``compute_reward`` attribute for a goal env.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, env: Env, params: Any = None, render_mode: str | None = None):
        _check_render_mode(render_mode)
        self.env = env
        self.params = env.default_params if params is None else params
        self.render_mode = render_mode
        self.observation_space = to_gym_space(env.observation_space(self.params))
        self.action_space = to_gym_space(env.action_space(self.params))
        self._reset = jax.jit(env.reset)
        self._step = jax.jit(env.step)
        self._key = None
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            s = seed if seed is not None else int(self.np_random.integers(2**63))
            self._key = key_from_seed(s)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k, self.params)
        return _np(obs), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        _check_action(self.action_space, action)
        self._key, k = jax.random.split(self._key)
        obs, self._state, r, term, trunc, info = self._step(
            k, self._state, jnp.asarray(action), self.params
        )
        return _np(obs), float(r), bool(term), bool(trunc), _py_info(info)

    def render(self):
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode is None:
            gym.logger.warn(
                "render() with render_mode=None draws nothing; make the env with "
                "render_mode='rgb_array'"
            )
            return None
        return self.env.render(self._state, self.params)


class GymGoalEnv(GymEnv):
    """``GymEnv`` of a goal-dict world, with the goal-env ``compute_reward``."""

    def compute_reward(self, achieved_goal, desired_goal, info):
        """Goal-env reward for batches (the contract Stable-Baselines3's HER uses).

        A step into an obstacle is a collision whatever the goal, and only the step's
        ``info["is_collision"]`` tells it: ``info`` must hold one info dict per transition
        with that key. Without it a relabelled collision would score as a plain step or,
        on the rover's own cell, as reaching the goal, so it is refused. Stable-Baselines3's
        ``HerReplayBuffer`` passes empty dicts unless made with ``copy_info_dict=True``.
        """
        shape = np.shape(achieved_goal)[:-1]
        infos = [info] if isinstance(info, dict) else list(np.asarray(info, object).ravel())
        if (
            info is None
            or len(infos) != max(1, int(np.prod(shape)))
            or not all(isinstance(i, dict) and "is_collision" in i for i in infos)
        ):
            raise ValueError(
                "compute_reward needs each transition's info with 'is_collision' (one dict "
                "per goal); with Stable-Baselines3's HerReplayBuffer pass "
                "replay_buffer_kwargs={'copy_info_dict': True}"
            )
        collision = np.asarray([bool(i["is_collision"]) for i in infos]).reshape(shape)
        r = self.env.compute_reward(
            np.asarray(achieved_goal), np.asarray(desired_goal), collision, self.params
        )
        return np.asarray(r, np.float32)


def gym_env(env: Env, params: Any = None, render_mode: str | None = None) -> GymEnv:
    """The Gymnasium adapter of ``env``: ``GymGoalEnv`` where it has ``compute_reward``."""
    cls = GymGoalEnv if hasattr(env, "compute_reward") else GymEnv
    return cls(env, params=params, render_mode=render_mode)


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _seed_list(seed, n: int) -> list:
    """Gymnasium's vector seeding: None, an int (copy ``i`` gets ``seed + i``) or a list of
    ``n`` ints or Nones (None: a random seed for that copy)."""
    if seed is None:
        return [None] * n
    if _is_int(seed):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else None
    if seeds is None or len(seeds) != n:
        raise ValueError(f"seed must be None, an int or a list of {n} ints or Nones, got {seed!r}")
    for x in seeds:
        if x is not None and not _is_int(x):
            raise ValueError(f"seed list entries must be ints or None, got {x!r}")
    return [None if x is None else int(x) for x in seeds]


class GymVectorEnv(VectorEnv):
    """``num_envs`` copies as one ``gymnasium.vector.VectorEnv``, stepped in one jit call.

    Auto-reset happens in the same step (``AutoresetMode.SAME_STEP``), with Gymnasium's
    layout: a finished copy returns the first observation of its next episode; its last
    observation is ``infos["final_obs"][i]`` (an object array, None for copies that did not
    finish, masked by ``infos["_final_obs"]``) and the ending step's info is in
    ``infos["final_info"]`` (masked by ``infos["_final_info"]``). The top-level info is the
    step's info for every copy (``is_success`` etc. of the ending step, as in
    ``final_info``). ``reset(seed=s)`` seeds copy ``i`` with ``s + i``, and its first
    observation is that of ``gymnasium.make(id).reset(seed=s + i)``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, env: Env, num_envs: int, params: Any = None, render_mode: str | None = None):
        _check_render_mode(render_mode)
        if not _is_int(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.env = env
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.params = env.default_params if params is None else params
        self.single_observation_space = to_gym_space(env.observation_space(self.params))
        self.single_action_space = to_gym_space(env.action_space(self.params))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._venv = VmapEnv(AutoReset(env), self.num_envs)

        def reset_copies(keys, params):
            # Each copy as GymEnv.reset does it: split its seed's key, reset with one half.
            split = jax.vmap(jax.random.split)(keys)
            return jax.vmap(self._venv.env.reset, in_axes=(0, None))(split[:, 1], params)

        self._reset = jax.jit(reset_copies)
        self._step = jax.jit(self._venv.step)
        self._key = None
        self._state = None

    def reset(self, *, seed=None, options: dict | None = None):
        seeds = _seed_list(seed, self.num_envs)
        if _is_int(seed):
            super().reset(seed=int(seed))
        if all(x is not None for x in seeds):
            keys = jnp.stack([key_from_seed(x) for x in seeds])
            # The step stream: its own key, from the first copy's seed.
            self._key = jax.random.fold_in(keys[0], self.num_envs)
        else:
            # Unseeded copies continue the env's stream (random only before any reset), so
            # reset() after reset(seed=s) is reproducible, as in the single-env adapter.
            if self._key is None:
                self._key = key_from_seed(int(np.random.default_rng().integers(2**63)))
            self._key, sub = jax.random.split(self._key)
            drawn = jax.random.split(sub, self.num_envs)
            keys = jnp.stack(
                [drawn[i] if x is None else key_from_seed(x) for i, x in enumerate(seeds)]
            )
        obs, self._state = self._reset(keys, self.params)
        return _np(obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        _check_action(self.single_action_space, actions, self.num_envs)
        self._key, k = jax.random.split(self._key)
        obs, self._state, r, term, trunc, info = self._step(
            k, self._state, jnp.asarray(actions), self.params
        )
        info = _np(info)
        done = np.logical_or(np.asarray(term), np.asarray(trunc))
        final = info.pop("final_obs")
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = jax.tree.map(lambda x, i=i: x[i], final)
        step_info = dict(info)
        info["final_obs"], info["_final_obs"] = final_obs, done
        info["final_info"], info["_final_info"] = step_info, done
        return _np(obs), np.asarray(r), np.asarray(term), np.asarray(trunc), info

    def render(self):
        """One RGB frame per copy (a tuple), with ``render_mode="rgb_array"``."""
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode is None:
            return None
        return tuple(
            self.env.render(jax.tree.map(lambda x, i=i: x[i], self._state), self.params)
            for i in range(self.num_envs)
        )


@functools.cache
def _constructor_args(spec_id: str) -> frozenset[str]:
    """The keywords the functional env's constructor takes (static: shapes, options)."""
    cls = type(ENV_SPECS[spec_id].make())
    names = inspect.signature(cls.__init__).parameters
    return frozenset(k for k in names if k != "self")


def _env_and_params(spec_id: str, params: Any, kw: dict) -> tuple[Env, Any]:
    """``gymnasium.make(id, **kw)``: a keyword the env's constructor takes builds the env
    (``height``, ``n_goals``, ``obstacles`` ...); any other is one of its runtime params
    (``density``, ``max_steps`` ...), typed and validated by ``env.make_params`` as the CLI's
    ``--density`` and ``--env-set`` are. ``params=`` gives a whole params object instead."""
    if spec_id not in ENV_SPECS:
        raise KeyError(f"unknown env id {spec_id!r}")
    ctor = _constructor_args(spec_id)
    env = make_env(spec_id, **{k: v for k, v in kw.items() if k in ctor})
    runtime = {k: v for k, v in kw.items() if k not in ctor}
    if not runtime:
        return env, params
    if params is not None:
        raise ValueError(
            f"{spec_id}: give env parameters either as params= or as keywords "
            f"({', '.join(sorted(runtime))}), not both"
        )
    base = env.default_params
    unknown = sorted(set(runtime) - set(base.__dataclass_fields__))
    if unknown:
        settable = sorted(k for k in base.__dataclass_fields__ if getattr(base, k) is not None)
        raise TypeError(
            f"{spec_id}: unknown keyword {unknown[0]!r} (constructor: "
            f"{', '.join(sorted(ctor))}; env parameters: {', '.join(settable)})"
        )
    return env, env.make_params(**runtime)


def _gym_entry(spec_id: str, render_mode: str | None = None, params: Any = None, **kw):
    env, params = _env_and_params(spec_id, params, kw)
    return gym_env(env, params=params, render_mode=render_mode)


# gymnasium.make reads the entry point's render modes: with them it wraps the env for
# render_mode="human" (HumanRendering) and "rgb_array_list" (RenderCollection).
_gym_entry.metadata = GymEnv.metadata


def _gym_vector_entry(
    spec_id: str, num_envs: int = 1, params: Any = None, render_mode: str | None = None, **kw
):
    env, params = _env_and_params(spec_id, params, kw)
    return GymVectorEnv(env, num_envs=num_envs, params=params, render_mode=render_mode)
