"""Typed, frozen configs and their checked construction from user input."""

from __future__ import annotations

import dataclasses
import json
import typing
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config key or value a user gave that cannot be used (message names it)."""


def _coerce(name: str, typ: Any, value: Any) -> Any:
    origin = typing.get_origin(typ)
    if isinstance(typ, str):
        typ = eval(typ, {"tuple": tuple, "int": int, "float": float, "bool": bool, "str": str})
        origin = typing.get_origin(typ)
    try:
        if typ is bool:
            if isinstance(value, str):
                low = value.lower()
                if low not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(value)
                return low in ("true", "1", "yes")
            return bool(value)
        if typ is int:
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
        raise ConfigError(f"config key {name!r}: cannot use {value!r} as {typ}") from None
    return value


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
) -> None:
    """The range checks every agent config shares; raises ``ConfigError`` naming the field.

    ``positive``: > 0; ``nonnegative``: >= 0; ``unit``: in [0, 1]; ``discount``: in (0, 1].
    """
    import math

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
