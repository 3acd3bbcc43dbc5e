"""Per-step episode counts every agent reports (one implementation for DQN, DDPG, H-DQN).

Each vector step ("block") of training reports how many episodes ended and how; the
driver sums them per chunk for ``metrics.csv`` and keeps the per-block counts of
``CURVE_KEYS`` in ``curve.npz``, from which ``evaluation/curves.py`` rebuilds the training
curve and its metrics.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: Per-block counts stored in ``curve.npz``. ``success_steps`` = the summed length of the
#: episodes that succeeded in the block (the training "steps to the target").
CURVE_KEYS = ("episodes", "successes", "collisions", "timeouts", "success_steps")


def episode_stats(done, trunc, success, collision, ep_len) -> dict[str, jax.Array]:
    """Counts of the episodes that ended this step (``done``; ``ep_len`` includes it)."""
    return {
        "episodes": done.sum(),
        "successes": (success & done).sum(),
        "collisions": (collision & done).sum(),
        "timeouts": trunc.sum(),
        "episode_steps": jnp.where(done, ep_len, 0).sum(),
        "success_steps": jnp.where(success & done, ep_len, 0).sum(),
    }


def curve_counts(stats: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """The per-block counts of a scanned chunk that ``curve.npz`` keeps."""
    return {k: stats[k].astype(jnp.int32) for k in CURVE_KEYS}
