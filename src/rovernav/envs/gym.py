"""Gymnasium adapters and the registry of every rovernav id.

``import rovernav`` registers the ids, so ``gymnasium.make("rovernav/Mars-10x10-v0")``
works; so does ``gymnasium.make("rovernav:rovernav/Mars-10x10-v0")`` without the import.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rovernav.envs.core import Env, to_gym_space
from rovernav.envs.wrappers import AutoReset, VmapEnv

NAMESPACE = "rovernav"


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


def _check_discrete(space: gym.Space, actions) -> None:
    """A ``Discrete(n)`` action (or batch of them) must be integers in ``[0, n)``: the jitted
    step would otherwise index out of range without a word (JAX clamps). Continuous
    actions are the env's to clip (see its docstring)."""
    if not isinstance(space, gym.spaces.Discrete):
        return
    a = np.asarray(actions)
    lo, n = int(space.start), int(space.n)
    if not (a.dtype.kind in "iu" and np.all((a >= lo) & (a < lo + n))):
        raise ValueError(f"action {actions!r} is not in {space} (an integer in [{lo}, {lo + n}))")


class GymEnv(gym.Env):
    """One functional env as a ``gymnasium.Env`` (jitted reset/step, numpy in and out)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, env: Env, params: Any = None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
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
            s = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
            self._key = jax.random.PRNGKey(s)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k, self.params)
        return _np(obs), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        _check_discrete(self.action_space, action)
        self._key, k = jax.random.split(self._key)
        obs, self._state, r, term, trunc, info = self._step(
            k, self._state, jnp.asarray(action), self.params
        )
        return _np(obs), float(r), bool(term), bool(trunc), _py_info(info)

    def render(self):
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        return self.env.render(self._state, self.params)

    def compute_reward(self, achieved_goal, desired_goal, info):
        """Goal-env reward for batches (the contract Stable-Baselines3's HER uses)."""
        collision = None
        if info is not None:
            infos = [info] if isinstance(info, dict) else list(np.asarray(info).ravel())
            if infos and all(isinstance(i, dict) and "is_collision" in i for i in infos):
                collision = np.asarray([bool(i["is_collision"]) for i in infos])
                collision = collision.reshape(np.shape(achieved_goal)[:-1])
        r = self.env.compute_reward(
            np.asarray(achieved_goal), np.asarray(desired_goal), collision, self.params
        )
        return np.asarray(r, np.float32)


class GymVectorEnv(VectorEnv):
    """``num_envs`` copies as one ``gymnasium.vector.VectorEnv``, stepped in one jit call.

    Auto-reset happens in the same step (``AutoresetMode.SAME_STEP``): a finished copy
    returns the first observation of its next episode; the last one is in
    ``infos["final_obs"]`` (masked by ``infos["_final_obs"]``).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, env: Env, num_envs: int, params: Any = None):
        self.env = env
        self.num_envs = int(num_envs)
        self.params = env.default_params if params is None else params
        self.single_observation_space = to_gym_space(env.observation_space(self.params))
        self.single_action_space = to_gym_space(env.action_space(self.params))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._venv = VmapEnv(AutoReset(env), self.num_envs)
        self._reset = jax.jit(self._venv.reset)
        self._step = jax.jit(self._venv.step)
        self._key = None
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._key is None:
            s = int(np.random.SeedSequence(seed).generate_state(1)[0] >> 1)
            self._key = jax.random.PRNGKey(s)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k, self.params)
        return _np(obs), {}

    def step(self, actions):
        _check_discrete(self.single_action_space, actions)
        self._key, k = jax.random.split(self._key)
        obs, self._state, r, term, trunc, info = self._step(
            k, self._state, jnp.asarray(actions), self.params
        )
        info = _np(info)
        done = np.logical_or(np.asarray(term), np.asarray(trunc))
        info["_final_obs"] = done
        return _np(obs), np.asarray(r), np.asarray(term), np.asarray(trunc), info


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


def make_env(env_id: str, **overrides) -> Env:
    """The functional env for a registered id (``overrides`` go to the constructor)."""
    if env_id not in ENV_SPECS:
        known = ", ".join(ENV_SPECS)
        raise KeyError(f"unknown env id {env_id!r} (known: {known})")
    return ENV_SPECS[env_id].make(**overrides)


def _gym_entry(spec_id: str, render_mode: str | None = None, params: Any = None, **kw):
    return GymEnv(make_env(spec_id, **kw), params=params, render_mode=render_mode)


def _gym_vector_entry(spec_id: str, num_envs: int = 1, params: Any = None, **kw):
    return GymVectorEnv(make_env(spec_id, **kw), num_envs=num_envs, params=params)


def register_all() -> None:
    """Register every id with Gymnasium (idempotent)."""
    for spec_id in ENV_SPECS:
        if spec_id in gym.registry:
            continue
        gym.register(
            id=spec_id,
            entry_point=_gym_entry,
            kwargs={"spec_id": spec_id},
            vector_entry_point=_gym_vector_entry,
            disable_env_checker=True,
        )


register_all()
