"""Loading a user's reward function: ``rovernav train ENV AGENT --reward FILE.py:FUNCTION``.

The function takes one ``rovernav.envs.wrappers.RewardStep`` (the step's observations,
action, the env's own reward, terminations, ``info`` and states) and returns the step's
reward, in ``jax.numpy`` so that it runs inside the jitted training step. For example, on
the Mars worlds, the sparse reward plus a penalty for each cell farther from the goal::

    import jax.numpy as jnp

    def closer(s):
        before = jnp.abs(s.state.pos - s.state.goal).sum()
        after = jnp.abs(s.next_state.pos - s.next_state.goal).sum()
        return s.reward - 0.1 * (after - before)

``SPEC`` is ``path/to/file.py:function`` (a file, loaded as its own module) or
``package.module:function`` (importable). The run keeps the spec (a file's path made
absolute) and the file's SHA-256 in its ``config.json``, and a copy of the file as
``reward.py``; ``--resume`` loads the same spec and refuses a file that has changed.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


class RewardSpecError(ValueError):
    """A ``--reward`` spec that names no usable function (message: one line)."""


def _split(spec: str) -> tuple[str, str]:
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name:
        raise RewardSpecError(f"--reward {spec}: expected FILE.py:FUNCTION or module:FUNCTION")
    return where, name


def _is_file(where: str) -> bool:
    return where.endswith(".py") or "/" in where or "\\" in where


def canonical(spec: str) -> str:
    """The spec with a file's path made absolute, so that a run resumed from another
    directory loads the same file (a module spec is returned as it is)."""
    where, name = _split(spec)
    if _is_file(where):
        return f"{Path(where).resolve()}:{name}"
    return spec


def source_path(spec: str) -> Path | None:
    """The Python file a spec's function lives in (None if it is not a file on disk)."""
    where, _ = _split(spec)
    if _is_file(where):
        return Path(where)
    origin = getattr(_module(spec), "__file__", None)
    return Path(origin) if origin else None


def sha256(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def first_line(e: BaseException) -> str:
    """``Type: first line of the message`` of an exception from a user's code."""
    text = str(e).strip()
    line = text.splitlines()[0] if text else ""
    if isinstance(e, SyntaxError) and e.lineno:
        line = f"{e.msg} (line {e.lineno})"
    return f"{type(e).__name__}: {line}" if line else type(e).__name__


def _module(spec: str):
    where, _ = _split(spec)
    if _is_file(where):
        path = Path(where)
        if not path.is_file():
            raise RewardSpecError(f"--reward {spec}: no such file {path}")
        name = f"rovernav_user_reward_{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:12]}"
        loader_spec = importlib.util.spec_from_file_location(name, path)
        if loader_spec is None or loader_spec.loader is None:
            raise RewardSpecError(f"--reward {spec}: {path} is not a Python file")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module
        try:
            loader_spec.loader.exec_module(module)
        except Exception as e:  # the user's file: whatever it raises, say it in one line
            del sys.modules[name]
            raise RewardSpecError(
                f"--reward {spec}: {path} does not load ({first_line(e)})"
            ) from None
        return module
    try:
        return importlib.import_module(where)
    except Exception as e:
        raise RewardSpecError(f"--reward {spec}: cannot import {where} ({first_line(e)})") from None


def load(spec: str) -> Callable[[Any], Any]:
    """The function a spec names (``RewardSpecError`` with one line if there is none)."""
    _, name = _split(spec)
    module = _module(spec)
    fn = getattr(module, name, None)
    if fn is None:
        raise RewardSpecError(f"--reward {spec}: {_split(spec)[0]} has no {name}")
    if not callable(fn):
        raise RewardSpecError(f"--reward {spec}: {name} is not callable ({type(fn).__name__})")
    return fn
