"""Time-ordered replay for vectorised envs, with in-JAX hindsight relabelling.

Storage is ``(capacity_t, num_envs, ...)``: row ``t`` holds the transitions every copy made
at vector step ``t``. Keeping time order per copy is what HER's 'future' strategy needs: the
episode of a sampled transition continues down its column, so the future achieved goals are
found by looking ahead at most ``max_episode_steps`` rows (episodes never run longer), with
no episode bookkeeping at write time. The same look-ahead gives DDPG's n-step returns
(``n_step``): rewards down the column until the episode's ``done``.

Why not flashbax: its trajectory buffer would serve the look-ahead, but it gathers whole
sequences of every field; HER needs only the ``done`` flags and achieved goals of the
sequence, which this buffer gathers alone (about 10x fewer bytes per sampled transition).
For plain DQN and one-step DDPG the buffer is an ordinary uniform replay.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class ReplayState:
    data: Any  # pytree, each leaf (capacity_t, num_envs, ...)
    head: jax.Array  # int32 (): next row to write
    size: jax.Array  # int32 (): rows written so far, at most capacity_t


def init(example: Any, capacity_t: int) -> ReplayState:
    """Empty buffer for transitions shaped like ``example`` (leaves ``(num_envs, ...)``)."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity_t, *x.shape), x.dtype), example)
    return ReplayState(data=data, head=jnp.int32(0), size=jnp.int32(0))


def add(buf: ReplayState, transition: Any) -> ReplayState:
    """Write one vector step of transitions (leaves ``(num_envs, ...)``)."""
    cap = jax.tree.leaves(buf.data)[0].shape[0]
    data = jax.tree.map(lambda d, x: d.at[buf.head].set(x), buf.data, transition)
    return ReplayState(data=data, head=(buf.head + 1) % cap, size=jnp.minimum(buf.size + 1, cap))


def _dims(buf: ReplayState) -> tuple[int, int]:
    leaf = jax.tree.leaves(buf.data)[0]
    return leaf.shape[0], leaf.shape[1]


def sample_indices(buf: ReplayState, key: jax.Array, batch: int) -> tuple[jax.Array, jax.Array]:
    """Uniform ``(rows, cols)`` over the filled part of the buffer."""
    cap, n_envs = _dims(buf)
    k1, k2 = jax.random.split(key)
    oldest = (buf.head - buf.size) % cap
    rel = jax.random.randint(k1, (batch,), 0, jnp.maximum(buf.size, 1))
    rows = (oldest + rel) % cap
    cols = jax.random.randint(k2, (batch,), 0, n_envs)
    return rows, cols


def take(d: jax.Array, rows: jax.Array, cols: jax.Array) -> jax.Array:
    """``d[rows, cols]`` for a ``(capacity_t, num_envs, ...)`` array, as one gather on the
    flattened leading axes (``rows``/``cols`` in range, any broadcastable shapes).

    Why not ``d[rows, cols]``: inside a training loop that also writes the buffer, XLA on the
    CPU copies the whole buffer every step for the two-index gather and not for this one.
    Measured (``benchmarks/ddpg_training_speed.py``'s setting: one seed, replay 100,000, batch
    64): DDPG 729 env steps/s with ``d[rows, cols]``, 2,619 with this.
    """
    n = d.shape[1]
    flat = d.reshape(d.shape[0] * n, *d.shape[2:])
    return jnp.take(flat, rows * n + cols, axis=0, mode="clip")


def gather(buf: ReplayState, rows: jax.Array, cols: jax.Array) -> Any:
    return jax.tree.map(lambda d: take(d, rows, cols), buf.data)


def episode_window(
    done: jax.Array,
    rows: jax.Array,
    cols: jax.Array,
    head: jax.Array,
    size: jax.Array,
    horizon: int,
) -> tuple[jax.Array, jax.Array]:
    """The look-ahead down each sample's column that HER and n-step returns share.

    ``done``: a ``(capacity_t, num_envs)`` flag array (episode ended after the
    transition); ``head`` and ``size``: the buffer's, scalars or one per sample (a buffer
    with a head per column). Returns ``look``, the rows ``rows + j`` for ``j < horizon``
    (``(B, horizon)``, wrapped), and ``stop``, the offset of the sample's episode's last
    transition among them: its first ``done`` at or after the sample, else the newest row
    written, at most ``horizon - 1``.
    """
    cap = done.shape[0]
    size = jnp.asarray(size)
    rel = (rows - (head - size) % cap) % cap  # age rank of each sample's row
    j = jnp.arange(horizon)
    look = (rows[:, None] + j[None, :]) % cap
    valid = rel[:, None] + j[None, :] < size[..., None]
    ended = take(done, look, cols[:, None]) & valid
    last_valid = jnp.minimum(size - 1 - rel, horizon - 1)
    # The first done (never past the last valid row, since invalid rows are masked).
    stop = jnp.where(ended.any(axis=1), jnp.argmax(ended, axis=1), last_valid)
    return look, stop


def future_offsets(
    buf: ReplayState, key: jax.Array, rows: jax.Array, cols: jax.Array, horizon: int
) -> jax.Array:
    """HER 'future': an offset ``f`` uniform in ``[0, end]`` per sample, where ``end`` is the
    offset of the last transition of the sample's episode (or of the newest row written, for
    an episode still running). ``horizon`` bounds episode length.

    Needs ``buf.data["done"]`` (bool, episode ended after this transition).
    """
    _, end = episode_window(buf.data["done"], rows, cols, buf.head, buf.size, horizon)
    u = jax.random.uniform(key, rows.shape)
    return jnp.floor(u * (end + 1)).astype(jnp.int32)


def her_goals(
    buf: ReplayState,
    key: jax.Array,
    rows: jax.Array,
    cols: jax.Array,
    horizon: int,
    future_p: float,
    achieved_key: tuple[str, str] = ("next_obs", "achieved_goal"),
) -> tuple[jax.Array, jax.Array]:
    """Relabelled goals for a sampled batch and the mask of which samples were relabelled.

    With probability ``future_p`` (k / (k + 1) for HER's ratio k), a sample's goal becomes
    the goal achieved after a uniformly chosen later transition of the same episode
    (inclusive of itself). The caller recomputes reward and termination for the new goals.
    """
    k_off, k_mask = jax.random.split(key)
    cap, _ = _dims(buf)
    off = future_offsets(buf, k_off, rows, cols, horizon)
    ach = buf.data[achieved_key[0]][achieved_key[1]]
    goals = take(ach, (rows + off) % cap, cols)
    relabel = jax.random.uniform(k_mask, rows.shape) < future_p
    return goals, relabel


def n_step(
    buf: ReplayState,
    rows: jax.Array,
    cols: jax.Array,
    n: int,
    gamma: float | jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Uncorrected n-step returns (Sutton 1988; Rainbow, D4PG) of sampled transitions.

    Per sample: ``ret = sum_{j <= k} gamma^j r_{t+j}``, the bootstrap's ``discount``
    (``gamma^(k + 1)``, or 0 where step ``k`` terminated) and the row of step ``k``, whose
    ``next_obs`` is the state to bootstrap from; ``k`` is the first step of the sample's
    column with ``done`` (its episode's end: termination or truncation), the newest row
    written, or ``n - 1``, whichever comes first. Needs ``buf.data["reward"]``,
    ``["terminated"]`` and ``["done"]``; ``n = 1`` is the one-step target.
    """
    look, stop = episode_window(buf.data["done"], rows, cols, buf.head, buf.size, n)
    j = jnp.arange(n)
    powers = jnp.asarray(gamma, jnp.float32) ** j.astype(jnp.float32)
    reward = take(buf.data["reward"], look, cols[:, None])
    ret = jnp.sum(jnp.where(j[None, :] <= stop[:, None], powers * reward, 0.0), axis=1)
    last = jnp.take_along_axis(look, stop[:, None], axis=1)[:, 0]
    term = take(buf.data["terminated"], last, cols)
    discount = jnp.where(term, 0.0, jnp.asarray(gamma, jnp.float32) ** (stop + 1.0))
    return ret, discount, last
