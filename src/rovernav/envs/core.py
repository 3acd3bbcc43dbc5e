"""The environment contract and spaces.

An env is a stateless object holding only *static* structure (shapes, map size); everything
that may change between runs without recompiling lives in a frozen ``EnvParams`` pytree, and
everything that changes during an episode lives in an ``EnvState`` pytree. ``reset`` and
``step`` are pure functions of their arguments, so they can be jitted, vmapped and scanned.

``terminated`` (goal, collision) and ``truncated`` (time limit) are kept apart: learners
bootstrap through truncation and not through termination.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

TState = TypeVar("TState")
TParams = TypeVar("TParams")


class Space(ABC):
    """A JAX-side space: ``sample(key)`` and ``contains(x)`` work inside jit."""

    @abstractmethod
    def sample(self, key: jax.Array) -> Any: ...

    @abstractmethod
    def contains(self, x: Any) -> jax.Array: ...


@dataclass(frozen=True)
class Discrete(Space):
    """Integers ``0 .. n-1``."""

    n: int
    shape: tuple[int, ...] = ()
    dtype: Any = jnp.int32

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, self.shape, 0, self.n, dtype=self.dtype)

    def contains(self, x: Any) -> jax.Array:
        x = jnp.asarray(x)
        return jnp.logical_and(x >= 0, x < self.n).all()


@dataclass(frozen=True)
class Box(Space):
    """A box ``[low, high]`` of the given shape (bounds broadcast)."""

    low: Any
    high: Any
    shape: tuple[int, ...]
    dtype: Any = jnp.float32

    def sample(self, key: jax.Array) -> jax.Array:
        low = jnp.broadcast_to(jnp.asarray(self.low, jnp.float32), self.shape)
        high = jnp.broadcast_to(jnp.asarray(self.high, jnp.float32), self.shape)
        x = jax.random.uniform(key, self.shape, minval=low, maxval=high)
        return x.astype(self.dtype)

    def contains(self, x: Any) -> jax.Array:
        x = jnp.asarray(x)
        ok = jnp.logical_and(x >= self.low, x <= self.high).all()
        return jnp.logical_and(ok, x.shape == self.shape)


@dataclass(frozen=True)
class Dict(Space):
    """A mapping of named sub-spaces (for goal-conditioned observations)."""

    spaces: dict[str, Space]

    def sample(self, key: jax.Array) -> dict[str, Any]:
        keys = jax.random.split(key, len(self.spaces))
        return {k: s.sample(kk) for (k, s), kk in zip(self.spaces.items(), keys, strict=True)}

    def contains(self, x: Any) -> jax.Array:
        return jnp.all(jnp.stack([s.contains(x[k]) for k, s in self.spaces.items()]))


def to_gym_space(space: Space):
    """Convert a rovernav space into the equivalent ``gymnasium.spaces`` object."""
    import gymnasium as gym

    if isinstance(space, Discrete):
        return gym.spaces.Discrete(space.n)
    if isinstance(space, Box):
        dtype = np.dtype(space.dtype)
        low = np.broadcast_to(np.asarray(space.low, dtype), space.shape).copy()
        high = np.broadcast_to(np.asarray(space.high, dtype), space.shape).copy()
        return gym.spaces.Box(low=low, high=high, shape=space.shape, dtype=dtype)
    if isinstance(space, Dict):
        return gym.spaces.Dict({k: to_gym_space(s) for k, s in space.spaces.items()})
    raise TypeError(f"cannot convert space {space!r} to a Gymnasium space")


@dataclass(frozen=True)
class Mirror:
    """A reflection that maps the env's dynamics onto themselves, as signed permutations.

    The mirrored observation is ``obs_sign * obs[..., obs_perm]``; a ``Box`` action (env
    units) is mirrored as ``act_sign * a[..., act_perm]`` and a ``Discrete`` one as
    ``act_perm[a]`` (so a row of Q-values is mirrored by ``q[..., act_perm]``). A reflection
    is its own inverse: ``check`` refuses maps that are not.
    """

    obs_perm: tuple[int, ...]
    obs_sign: tuple[float, ...]
    act_perm: tuple[int, ...]
    act_sign: tuple[float, ...] = ()
    gate: tuple[int, ...] = ()
    """Observation indices that must all read 0 for the reflection to hold (``()``: it
    holds everywhere). ``Env.mirror_unsensed`` gives such a map: the robot's own frame is
    mirror-symmetric wherever its range sensors sense nothing, whatever lies beyond them."""

    def check(self) -> None:
        for perm, sign, what in (
            (self.obs_perm, self.obs_sign, "observation"),
            (self.act_perm, self.act_sign or (1.0,) * len(self.act_perm), "action"),
        ):
            n = len(perm)
            if sorted(perm) != list(range(n)) or len(sign) != n or {*sign} - {1.0, -1.0}:
                raise ValueError(f"mirror: the {what} map is not a signed permutation")
            if any(perm[perm[i]] != i or sign[i] * sign[perm[i]] != 1.0 for i in range(n)):
                raise ValueError(f"mirror: the {what} map is not its own inverse")
        if any(not 0 <= i < len(self.obs_perm) for i in self.gate):
            raise ValueError("mirror: a gate index is outside the observation")

    def holds(self, x: jax.Array) -> jax.Array:
        """1.0 where the reflection holds for observation ``x`` (every gate reading 0), else
        0.0; shape ``x.shape[:-1]``."""
        x = jnp.asarray(x)
        if not self.gate:
            return jnp.ones(x.shape[:-1], jnp.float32)
        return jnp.all(x[..., jnp.asarray(self.gate)] == 0, axis=-1).astype(jnp.float32)

    def obs(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        return jnp.asarray(self.obs_sign, x.dtype) * x[..., jnp.asarray(self.obs_perm)]

    def action(self, a: jax.Array) -> jax.Array:
        """A ``Box`` action (or any vector in its coordinates) mirrored."""
        a = jnp.asarray(a)
        return jnp.asarray(self.act_sign, a.dtype) * a[..., jnp.asarray(self.act_perm)]

    def q_row(self, q: jax.Array) -> jax.Array:
        """Q-values of the ``Discrete`` actions, reindexed to the mirrored actions."""
        return q[..., jnp.asarray(self.act_perm)]


class Env(ABC, Generic[TState, TParams]):
    """Base class of every rovernav world (the gymnax 1.0 shape).

    Subclasses implement ``reset_env`` / ``step_env`` and the spaces. ``step`` returns the
    raw step; auto-reset is a wrapper (``rovernav.envs.wrappers.AutoReset``) so that the
    final observation of an episode is never lost.
    """

    #: Name used in ids and reports.
    name: str = "env"

    @property
    @abstractmethod
    def default_params(self) -> TParams: ...

    def reset(self, key: jax.Array, params: TParams | None = None) -> tuple[Any, TState]:
        params = self.default_params if params is None else params
        return self.reset_env(key, params)

    def step(
        self, key: jax.Array, state: TState, action: Any, params: TParams | None = None
    ) -> tuple[Any, TState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        params = self.default_params if params is None else params
        return self.step_env(key, state, action, params)

    @abstractmethod
    def reset_env(self, key: jax.Array, params: TParams) -> tuple[Any, TState]: ...

    @abstractmethod
    def step_env(
        self, key: jax.Array, state: TState, action: Any, params: TParams
    ) -> tuple[Any, TState, jax.Array, jax.Array, jax.Array, dict[str, Any]]: ...

    @abstractmethod
    def observation_space(self, params: TParams) -> Space: ...

    @abstractmethod
    def action_space(self, params: TParams) -> Space: ...

    @abstractmethod
    def max_episode_steps(self, params: TParams) -> int:
        """Upper bound on episode length (used to size HER look-ahead and evaluation)."""

    @abstractmethod
    def render(self, state: TState, params: TParams) -> np.ndarray:
        """An ``(H, W, 3)`` uint8 picture of one (unbatched) state."""

    def mirror(self, params: TParams) -> Mirror | None:
        """The reflection the env is symmetric under (``Mirror``), or None (the default).

        Agents with ``mirror=True`` build it into their networks (``agents/common/mirror.py``).
        """
        return None

    def mirror_unsensed(self, params: TParams) -> Mirror | None:
        """A reflection that holds only where some sensors read nothing (``Mirror.gate``), for
        scenes that are not their own mirror image; None (the default) where there is none.

        Agents with ``mirror=True, mirror_gate=True`` use it.
        """
        return None


def coerce_overrides(
    base: Any,
    overrides: dict[str, Any],
    error: type[Exception],
    raw: tuple[str, ...] = (),
    env: Any = None,
) -> dict[str, Any]:
    """``overrides`` for the params dataclass ``base``, typed like its defaults.

    Unknown keys, values that do not fit a bool / int / float field, and non-finite
    floats (NaN, inf) raise ``error`` naming the key (strings from the command line are
    accepted). Keys in ``raw`` are passed through for the env to check. A field of any
    other type (e.g. the scene bank the driver attaches) is internal: setting it raises.
    A key that is an argument of ``env``'s constructor (the map size, the window) is
    refused as such: it makes another env (another id, or the class in Python).
    """
    fields = base.__dataclass_fields__
    settable = [k for k in fields if k in raw or type(getattr(base, k)) in (bool, int, float)]
    unknown = set(overrides) - set(fields)
    if unknown:
        known = ", ".join(sorted(settable))
        key = sorted(unknown)[0]
        if env is not None and key in inspect.signature(type(env)).parameters:
            name = type(env).__name__
            raise error(
                f"{key!r} is fixed by the env id (a constructor argument of {name}: another "
                f"id, or {name}({key}=...) in Python); its runtime parameters: {known}"
            )
        raise error(f"unknown env parameter {key!r} (known: {known})")
    typed = {}
    for k, v in overrides.items():
        kind = type(getattr(base, k))
        if k not in settable:
            raise error(f"env parameter {k!r} is internal and cannot be set")
        if k in raw:
            typed[k] = v
        elif kind is bool:
            if isinstance(v, str) and v.lower() in ("true", "false", "1", "0"):
                typed[k] = v.lower() in ("true", "1")
            elif isinstance(v, bool | np.bool_) or v in (0, 1):
                typed[k] = bool(v)
            else:
                raise error(f"env parameter {k!r}: cannot use {v!r} as bool")
        elif kind in (int, float):
            try:
                fv = float(v)
                if kind is int and not fv.is_integer():
                    raise ValueError(v)
                typed[k] = kind(fv)
            except (TypeError, ValueError, OverflowError):
                raise error(f"env parameter {k!r}: cannot use {v!r} as {kind.__name__}") from None
            if not np.isfinite(fv):
                raise error(f"env parameter {k!r} must be finite, got {v!r}")
    return typed
