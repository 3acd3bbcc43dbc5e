"""Typed, frozen configs and their checked construction from user input."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config key or value a user gave that cannot be used (message names it)."""


def chunk_plan(total_steps: int, chunk_steps: int, steps_per_block: int) -> tuple[int, int]:
    """``(num_chunks, blocks_per_chunk)`` of a run: ``ceil(total / chunk)`` chunks of equal
    length, together the fewest whole blocks that reach ``total_steps``, rounded up to a
    multiple of the chunk count. A run trains ``total_steps`` env steps plus less than one
    block per chunk (before, a chunk was always ``chunk_steps`` long, and ``--steps 3000``
    with 20,000-step chunks trained 20,000); where ``chunk_steps`` divides ``total_steps``
    and ``steps_per_block`` divides ``chunk_steps`` the chunks are exactly ``chunk_steps``."""
    total_blocks = max(1, math.ceil(total_steps / steps_per_block))
    chunks = max(1, math.ceil(total_steps / chunk_steps))
    chunks = min(chunks, total_blocks)
    return chunks, math.ceil(total_blocks / chunks)


class ChunkedBudget:
    """``num_chunks`` and ``blocks_per_chunk`` of an agent config with ``total_steps``,
    ``chunk_steps`` and a ``steps_per_block`` property (``chunk_plan``), and its warm-up and
    update counts (with ``learning_starts`` and ``gradient_steps``)."""

    @property
    def num_chunks(self) -> int:
        return chunk_plan(self.total_steps, self.chunk_steps, self.steps_per_block)[0]

    @property
    def blocks_per_chunk(self) -> int:
        return chunk_plan(self.total_steps, self.chunk_steps, self.steps_per_block)[1]

    @property
    def learn_after_blocks(self) -> int:
        """Blocks of warm-up (``learning_starts`` env steps) before the first gradient step."""
        return math.ceil(self.learning_starts / self.steps_per_block)

    @property
    def gradient_updates(self) -> int:
        """Gradient steps of the whole run (of the main learner, ``gradient_steps`` a block)."""
        blocks = self.num_chunks * self.blocks_per_chunk
        return max(0, blocks - self.learn_after_blocks) * self.gradient_steps


def _coerce(name: str, typ: Any, value: Any) -> Any:
    origin = typing.get_origin(typ)
    if isinstance(typ, str):
        typ = eval(typ, {"tuple": tuple, "int": int, "float": float, "bool": bool, "str": str})
        origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin in (typing.Union, types.UnionType) and type(None) in args:  # X | None
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(name, inner, value)
    raw = value  # the value as given, for the error (a tuple's string is split below)
    try:
        if typ is bool:
            if isinstance(value, str):
                low = value.lower()
                if low not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(value)
                return low in ("true", "1", "yes")
            return bool(value)
        if typ is int:
            if isinstance(value, str) and not value.strip().lstrip("+-").isdigit():
                value = float(value)  # "1e6" or "2.0e5" steps: a whole number written so
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            return int(value)
        if typ is float:
            return float(value)
        if typ is str:
            return str(value)
        if origin is tuple:
            if isinstance(value, str):
                value = [v for v in value.replace("(", "").replace(")", "").split(",") if v]
            (inner, *_) = typing.get_args(typ)
            return tuple(_coerce(name, inner, v) for v in value)
        if origin is typing.Literal:
            if value not in typing.get_args(typ):
                raise ValueError(value)
            return value
    except (TypeError, ValueError):
        raise ConfigError(f"config key {name!r}: cannot use {raw!r} as {_type_name(typ)}") from None
    return value


def _type_name(typ: Any) -> str:
    """How a config key's type reads in an error: ``float``, ``tuple of int``, ``one of 'dqn',
    'shape', 'her'`` (not ``<class 'float'>`` or ``typing.Literal[...]``)."""
    origin, args = typing.get_origin(typ), typing.get_args(typ)
    if origin is typing.Literal:
        return "one of " + ", ".join(map(repr, args))
    if origin is tuple:
        return f"tuple of {_type_name(args[0])}" if args else "tuple"
    if origin in (typing.Union, types.UnionType):
        return " or ".join("none" if a is type(None) else _type_name(a) for a in args)
    return getattr(typ, "__name__", str(typ))


def config_from_dict(cls: type[T], values: dict[str, Any], base: T | None = None) -> T:
    """``cls`` (a frozen dataclass) with ``values`` applied; unknown keys fail by name."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in values if k not in fields]
    if unknown:
        raise ConfigError(
            f"unknown config key {unknown[0]!r} for {cls.__name__} (known: {', '.join(fields)})"
        )
    hints = typing.get_type_hints(cls)
    coerced = {k: _coerce(k, hints[k], v) for k, v in values.items()}
    obj = dataclasses.replace(base, **coerced) if base is not None else cls(**coerced)
    check = getattr(obj, "validate", None)
    if check is not None:
        check()
    return obj


def parse_overrides(items: typing.Sequence[str]) -> dict[str, str]:
    """``["lr=0.001", "hidden=64,64"]`` -> ``{"lr": "0.001", "hidden": "64,64"}``."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def config_to_json(cfg: Any) -> dict[str, Any]:
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def check_ranges(
    cfg: Any,
    positive: tuple[str, ...] = (),
    nonnegative: tuple[str, ...] = (),
    unit: tuple[str, ...] = (),
    discount: tuple[str, ...] = (),
    integer: tuple[str, ...] = (),
) -> None:
    """The range checks every agent config shares; raises ``ConfigError`` naming the field.

    ``positive``: > 0; ``nonnegative``: >= 0; ``unit``: in [0, 1]; ``discount``: in (0, 1];
    ``integer``: an ``int`` (not a bool), checked first.
    """
    import math

    for name in integer:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name} must be an integer, got {v!r}")

    for name in positive:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be > 0, got {v}")
    for name in nonnegative:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"{name} must be >= 0, got {v}")
    for name in unit:
        v = getattr(cfg, name)
        if not 0.0 <= v <= 1.0:
            raise ConfigError(f"{name} must be in [0, 1], got {v}")
    for name in discount:
        v = getattr(cfg, name)
        if not 0.0 < v <= 1.0:
            raise ConfigError(f"{name} must be in (0, 1], got {v}")


def check_widths(cfg: Any, *names: str) -> None:
    """Each named field lists one or more hidden-layer widths, all > 0 (``--set hidden=``
    with nothing after it would be an empty list: refused, not a linear network)."""
    for name in names:
        widths = getattr(cfg, name)
        if not widths or any(h <= 0 for h in widths):
            raise ConfigError(f"{name} needs one or more widths > 0, got {tuple(widths)}")


def check_replay(cfg: Any) -> None:
    """The replay buffer holds at least one vector step and at least one batch."""
    if cfg.buffer_size < cfg.num_envs:
        raise ConfigError(
            f"buffer_size ({cfg.buffer_size}) must be at least num_envs ({cfg.num_envs})"
        )
    if cfg.batch_size > cfg.buffer_size:
        raise ConfigError(
            f"batch_size ({cfg.batch_size}) must be at most buffer_size ({cfg.buffer_size})"
        )


def held_env(env: Any, env_params: Any, repeat: Any, gamma: float) -> tuple[Any, float]:
    """The env an agent with ``action_repeat = repeat`` acts on (``wrappers.ActionRepeat``
    when ``repeat > 1``, discounting the held sub-steps by ``gamma``) and its discount per
    decision, ``gamma ** repeat``.

    Raises ``ConfigError`` for a non-integer ``repeat`` or one that does not divide the
    env's step limit: a time limit inside a held step would bootstrap with
    ``gamma ** repeat`` where fewer sub-steps ran.
    """
    from rovernav.envs.wrappers import ActionRepeat

    if isinstance(repeat, bool) or not isinstance(repeat, int):
        raise ConfigError(f"action_repeat must be an integer, got {repeat!r}")
    if repeat == 1:
        return env, gamma
    limit = env.max_episode_steps(env_params)
    if limit % repeat:
        raise ConfigError(
            f"action_repeat {repeat} must divide the env's step limit ({limit} steps)"
        )
    return ActionRepeat(env, repeat, gamma), gamma**repeat
