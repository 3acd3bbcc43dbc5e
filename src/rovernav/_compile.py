"""XLA options for the programs a run executes once or a few times.

A train state's ``init``, a greedy evaluation over fresh scenes, the position study's test
runs: each is compiled, run once or a handful of times, and thrown away, so their compile
time is nearly all of their cost. On the CPU, XLA hands every program to LLVM at
optimisation level 3 (``xla_backend_optimization_level``); at level 1 these programs
compile two to three times faster, run as fast (their time is in Eigen's matrix products
and in loops that level 1 already compiles well) and give the same bits. Measured on a
2-core AMD EPYC, one program at a time, level 3 against level 1:

=============================================  ===============  ==========  ==========
program                                        compile (s)      run (s)     same bits
=============================================  ===============  ==========  ==========
DDPG ``init``, 2 seeds, position env           4.57 -> 1.59     0.002       yes
GDH-DQN ``init``, 2 seeds, Mars 5x5            7.56 -> 3.11     0.01        yes
DQN greedy evaluation, 1,000 Mars 10x10 eps    3.36 -> 2.13     0.53 -> 0.47  yes
=============================================  ===============  ==========  ==========

Training chunks keep level 3: they run for minutes, and level 1 changes their rounding
(a DQN chunk's results were not bit-identical), which would move every measured figure.
The Mars scene bank keeps it too: level 1 halves its compile but runs the generator 40 %
slower, a loss for the default banks of 16,384-32,768 scenes. ``tests/agents/
test_compile_options.py`` checks the same-bits claim on GDH-DQN's and DDPG's ``init`` and
greedy evaluation; the CLI's tiny DQN-HER, GDH-DQN and DDPG runs, an A* evaluation and a
tiny position-control study gave equal checkpoints, summaries and results rows.

Other backends (GPU) get their defaults: ``once_options`` is None there.
"""

from __future__ import annotations

from functools import wraps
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
