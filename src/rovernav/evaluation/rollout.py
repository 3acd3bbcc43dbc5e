"""One rollout path for every policy, learned or classical.

``rollout`` plays ``num_episodes`` independent episodes (vmapped, one scene each, no
auto-reset) to the end or the time limit and returns per-episode arrays; ``summarize``
turns them into the metrics every command reports.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rovernav._compile import jit_once
from rovernav.evaluation.policy import Policy

METRIC_KEYS = ("success_rate", "collision_rate", "timeout_rate", "mean_steps", "spl", "episodes")


def _episode(env, env_params, policy: Policy, policy_params, key, record: bool, max_steps: int):
    k_reset, k_init, k_run = jax.random.split(key, 3)
    obs, state = env.reset(k_reset, env_params)
    carry = policy.init(k_init, policy_params)
    if policy.begin is not None:
        carry = policy.begin(carry, obs, state)
    first = state
    zero = jnp.bool_(False)

    def body(c, k):
        obs, state, carry, alive, succ, coll, tout, steps, ret = c
        action, carry2 = policy.act(carry, obs, state, k)
        obs2, state2, r, term, trunc, info = env.step(k, state, action, env_params)
        done = term | trunc
        succ = succ | (alive & info.get("is_success", zero))
        coll = coll | (alive & info.get("is_collision", zero))
        tout = tout | (alive & trunc)
        steps = steps + alive.astype(jnp.int32)
        ret = ret + jnp.where(alive, r, 0.0)
        # A finished episode freezes: later steps neither move nor count.
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, old)
        obs, state, carry = keep(obs2, obs), keep(state2, state), keep(carry2, carry)
        alive = alive & ~done
        out = state if record else None
        return (obs, state, carry, alive, succ, coll, tout, steps, ret), out

    init = (obs, state, carry, jnp.bool_(True), zero, zero, zero, jnp.int32(0), jnp.float32(0))
    keys = jax.random.split(k_run, max_steps)
    final, states = jax.lax.scan(body, init, keys)
    _, _, _, _, succ, coll, tout, steps, ret = final
    shortest = getattr(first, "shortest", jnp.float32(jnp.nan))
    res = {
        "success": succ,
        "collision": coll,
        "timeout": tout,
        "steps": steps,
        "return": ret,
        "shortest": jnp.asarray(shortest, jnp.float32),
    }
    if record:
        res["first_state"] = first
        res["states"] = states
    return res


def rollout(
    env,
    env_params,
    policy: Policy,
    policy_params: Any,
    key: jax.Array,
    num_episodes: int,
) -> dict[str, jax.Array]:
    """Per-episode ``success``, ``collision``, ``timeout``, ``steps``, ``return``, ``shortest``.

    Compiled as one program (``env``, ``policy`` and ``num_episodes`` static), also when
    called outside ``jit``: run op by op, a 2,000-episode random rollout on a 5x5 Mars
    scene took 36 s, nearly all of it compiling each operation, and 12.5 s jitted (2-core
    AMD EPYC, two other jobs running, both times)."""
    n = env.max_episode_steps(env_params)
    return _rollout(env, policy, int(num_episodes), n, env_params, policy_params, key)


@jit_once(static_argnums=(0, 1, 2, 3))
def _rollout(env, policy: Policy, num_episodes: int, max_steps, env_params, policy_params, key):
    keys = jax.random.split(key, num_episodes)
    fn = lambda k: _episode(env, env_params, policy, policy_params, k, False, max_steps)
    return jax.vmap(fn)(keys)


def record_episode(env, env_params, policy: Policy, policy_params, key) -> dict[str, Any]:
    """One episode with the state after every step (``states``, leading axis = time);
    one compiled program, as ``rollout``."""
    n = env.max_episode_steps(env_params)
    return _record(env, policy, n, env_params, policy_params, key)


@jit_once(static_argnums=(0, 1, 2))
def _record(env, policy: Policy, max_steps, env_params, policy_params, key):
    return _episode(env, env_params, policy, policy_params, key, True, max_steps)


def episode_spl(success, steps, shortest) -> np.ndarray:
    """Each episode's SPL term, success * shortest / max(steps, shortest) (Anderson et al.
    2018), as float64 arrays shaped like ``success``."""
    succ = np.asarray(success, bool)
    steps = np.asarray(steps, np.float64)
    shortest = np.asarray(shortest, np.float64)
    return np.where(succ, shortest / np.maximum(np.maximum(steps, shortest), 1e-9), 0.0)


def summarize(res: dict[str, Any]) -> dict[str, float]:
    """Rates over episodes; ``mean_steps`` over successful episodes (steps to the goal);
    ``spl`` = the mean of ``episode_spl``."""
    succ = np.asarray(res["success"], bool)
    steps = np.asarray(res["steps"], np.float64)
    shortest = np.asarray(res["shortest"], np.float64)
    n = succ.size
    spl = episode_spl(succ, steps, shortest)
    return {
        "success_rate": float(succ.mean()) if n else float("nan"),
        "collision_rate": float(np.asarray(res["collision"], bool).mean()) if n else float("nan"),
        "timeout_rate": float(np.asarray(res["timeout"], bool).mean()) if n else float("nan"),
        "mean_steps": float(steps[succ].mean()) if succ.any() else float("nan"),
        "spl": float(spl.mean()) if n and np.isfinite(shortest).all() else float("nan"),
        "episodes": int(n),
    }


def by_path_length(res: dict[str, Any], width: int) -> list[dict[str, Any]]:
    """``summarize`` of the episodes binned by their scene's shortest path (``shortest``:
    the A* / BFS path or tour length in steps), bins ``[lo, lo + width)`` from 0 up to the
    longest; empty bins left out. Where a success rate falls with the path length, the
    failures are on the long trips (e.g. a policy that loops there), not spread evenly.

    ``res`` may carry a leading seed axis: every seed of a run meets the same scenes, so the
    pooled rates of a bin are the mean over seeds of each seed's rate there. Raises
    ``ValueError`` for ``width < 1`` or episodes without a finite shortest path (the
    Khepera worlds have none)."""
    if int(width) < 1:
        raise ValueError(f"the bin width must be >= 1 step, got {width}")
    shortest = np.asarray(res["shortest"], np.float64).ravel()
    if shortest.size == 0 or not np.isfinite(shortest).all():
        raise ValueError("these episodes have no shortest path length (only the Mars worlds do)")
    flat = {k: np.asarray(res[k]).ravel() for k in ("success", "collision", "timeout", "steps")}
    flat["shortest"] = shortest
    which = (shortest // int(width)).astype(np.int64)
    out = []
    for b in np.unique(which):
        m = which == b
        lo = int(b) * int(width)
        one = summarize({k: v[m] for k, v in flat.items()})
        out.append({"path_length": [lo, lo + int(width)], **one})
    return out
