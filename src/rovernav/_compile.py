"""XLA options for the programs a run executes once or a few times.

A train state's ``init``, a greedy evaluation over fresh scenes, the position study's test
runs: each is compiled, run once or a handful of times, and thrown away, so their compile
time is nearly all of their cost. On the CPU, XLA hands every program to LLVM at
optimisation level 3 (``xla_backend_optimization_level``); at level 1 these programs
compile two to three times faster, run as fast and give the same bits. Measured on a
2-core AMD EPYC, one program at a time, level 3 against level 1:

* DDPG ``init``, 2 seeds, position env: compile 4.57 -> 1.59 s, run 2 ms; same bits.
* GDH-DQN ``init``, 2 seeds, Mars 5x5: compile 7.56 -> 3.11 s, run 13 / 9 ms; same bits.
* DQN greedy evaluation, 1,000 episodes, Mars 10x10: compile 3.36 -> 2.13 s, run 0.53 /
  0.47 s; same bits.

Training chunks keep level 3: they run for minutes, and level 1 changes their rounding
(DQN's and GDH-DQN's chunks were not bit-identical; DDPG's was), which would move every
measured figure. The Mars scene bank keeps it too: level 1 compiled the generator 30-50 %
faster but ran 2,048 scenes 12-41 % slower, a loss for the default banks of 16,384 to
32,768 scenes.

``tests/agents/test_compile_options.py`` checks the same-bits claim on GDH-DQN's and
DDPG's ``init`` and greedy evaluation; the CLI's tiny DQN-HER, GDH-DQN and DDPG runs, an
A* evaluation and a tiny position-control study gave equal checkpoints, summaries and
results rows at both levels. Other backends (GPU) keep their defaults: ``once_options``
is None there.

``use_compilation_cache`` turns on JAX's persistent compilation cache for the ``rovernav``
commands and ``make demo``, so that a program compiled by one command is loaded by the
next (``tests/test_compile_cache.py``).
"""

from __future__ import annotations

import os
import tempfile
from functools import wraps
from pathlib import Path
from typing import Any

import jax

#: LLVM's optimisation level for run-once programs on the CPU.
ONCE_LEVEL = 1


def once_options() -> dict[str, Any] | None:
    """``compiler_options`` for ``jax.jit`` of a run-once program on this backend."""
    if jax.default_backend() != "cpu":
        return None
    return {"xla_backend_optimization_level": ONCE_LEVEL}


def _top_level() -> bool:
    """Whether nothing is being traced (JAX takes ``compiler_options`` only there). Asks
    JAX's trace context; where that is not there, says no (the plain ``jit``)."""
    try:
        from jax._src import core

        return isinstance(core.trace_ctx.trace, core.EvalTrace)
    except (ImportError, AttributeError):
        return False


def jit_once(fun=None, **jit_kwargs):
    """``jax.jit(fun, **jit_kwargs)`` with ``once_options`` where it is called outside any
    trace, the plain ``jax.jit`` inside one (its program is then part of the caller's);
    usable as a decorator. The backend is asked on the first call, not at import, so that
    importing rovernav does not start JAX before ``ROVERNAV_CPU_DEVICES`` is applied."""
    if fun is None:
        return lambda f: jit_once(f, **jit_kwargs)
    plain = jax.jit(fun, **jit_kwargs)
    once = []

    @wraps(fun)
    def call(*args, **kwargs):
        if not _top_level():
            return plain(*args, **kwargs)
        if not once:
            once.append(jax.jit(fun, compiler_options=once_options(), **jit_kwargs))
        return once[0](*args, **kwargs)

    return call


#: The command line's persistent compilation cache: where it lives, and its size cap.
CACHE_ENV = "ROVERNAV_XLA_CACHE"
CACHE_MAX_BYTES = 2 * 2**30
#: JAX's config key: programs that took less than this many seconds to compile are not
#: written to the persistent compilation cache (default 1).
MIN_COMPILE_TIME = "jax_persistent_cache_min_compile_time_secs"
#: What makes up a process's compilation-cache setting: the folder, the least compile time
#: kept, the size cap.
CACHE_SETTINGS = ("jax_compilation_cache_dir", MIN_COMPILE_TIME, "jax_compilation_cache_max_size")


def cache_settings() -> dict[str, Any]:
    """This process's compilation-cache setting (``CACHE_SETTINGS``), for another process
    to take over with ``apply_cache_settings`` (a study's ``--jobs`` workers)."""
    return {key: getattr(jax.config, key) for key in CACHE_SETTINGS}


def apply_cache_settings(settings: dict[str, Any]) -> None:
    """Take over ``cache_settings()`` of another process (nothing where it had no cache)."""
    if settings["jax_compilation_cache_dir"]:
        for key, value in settings.items():
            jax.config.update(key, value)


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/rovernav/xla``, or ``~/.cache/rovernav/xla``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rovernav" / "xla"


def use_compilation_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for a ``rovernav`` command; returns its
    folder, or None where it stays off.

    A command compiles its training, evaluation and rendering programs afresh in every
    process: ``rovernav eval --env rovernav/Mars-10x10-v0 --controller astar`` took 9.2 s
    each time, 4.9 s once its programs were in the cache (2-core AMD EPYC). The cache keeps
    the programs that took 1 s or more to compile (JAX's default), at most
    ``CACHE_MAX_BYTES``, the least recently used dropped first; a cached program is the
    compiled one, so results are the same bits.

    ``ROVERNAV_XLA_CACHE`` picks the folder; ``off`` (or ``0``, or empty) turns it off.
    A cache the user set for JAX (``JAX_COMPILATION_CACHE_DIR``) is left as it is. A folder
    that cannot be made or written leaves the cache off, silently: it is a speed-up, not
    something a command needs. A study's ``--jobs`` workers take the settings over from
    this process (``runner._worker_init``); JAX's environment variables are set as well
    for the processes that only inherit the environment (``--ray local``'s workers).
    """
    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    choice = os.environ.get(CACHE_ENV)
    if choice is not None and choice.strip().lower() in ("", "0", "off", "false", "no"):
        return None
    folder = (Path(choice).expanduser() if choice else default_cache_dir()).absolute()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-")
        probe.close()
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
    if "JAX_COMPILATION_CACHE_MAX_SIZE" not in os.environ:  # else JAX has read the user's
        jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
        os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] = str(CACHE_MAX_BYTES)
    return str(folder)
