"""Networks made symmetric under an env's reflection (``Env.mirror``), for ``mirror=True``.

Each network is averaged over the observation ``s`` and its mirror image ``M s``:

* DQN: ``Q(s, .) = (q(s, .) + P q(M s, .)) / 2``, ``P`` swapping the mirrored actions;
* DDPG's actor, equivariant: ``mu(s) = (f(s) + A f(M s)) / 2``, ``A`` the action's map;
* DDPG's critic, invariant: ``Q(s, u) = (q(s, u) + q(M s, A u)) / 2``.

With a gated map (``Mirror.gate``, ``mirror_gate=True``) the average is taken only where
the map holds (nothing sensed) and the plain network's output is used elsewhere.

So the learned functions respect the symmetry exactly, by construction rather than by
augmenting the replay (Ravindran and Barto 2001's MDP homomorphisms; van der Pol et al.
2020 build it into the layers instead, which costs nothing at run time but needs a layer
per symmetry). The price is one more pass of each network, made as one batched call on
the stacked pair. Why the Khepera agents want it: see ``agents/ddpg.py``'s module doc.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from rovernav.agents.common.config import ConfigError
from rovernav.envs.core import Box, Mirror


def env_mirror(env, env_params, space=None, gated: bool = False) -> Mirror:
    """The env's reflection, checked; ``space`` (a ``Box`` action space) must map onto
    itself, so that the map commutes with scaling actions to [-1, 1]. ``gated``: the
    reflection that holds only where nothing is sensed (``Env.mirror_unsensed``)."""
    m = env.mirror_unsensed(env_params) if gated else env.mirror(env_params)
    if m is None and gated:
        raise ConfigError(
            f"mirror_gate=true needs an env with a sensor-gated reflection; {env.name!r} has none"
        )
    if m is None:
        raise ConfigError(
            f"mirror=true needs a mirror-symmetric env; {env.name!r} with these parameters "
            "is not (an asymmetric obstacle layout, or an env without a reflection; "
            "mirror_gate=true asks for the symmetry only where nothing is sensed)"
        )
    try:
        m.check()
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if isinstance(space, Box):
        if len(m.act_sign) != len(m.act_perm):
            raise ConfigError(f"mirror: {env.name!r}'s reflection gives no action signs")
        lo = np.broadcast_to(np.asarray(space.low, np.float64), space.shape).reshape(-1)
        hi = np.broadcast_to(np.asarray(space.high, np.float64), space.shape).reshape(-1)
        perm, sign = np.asarray(m.act_perm), np.asarray(m.act_sign, np.float64)
        a, b = sign * lo[perm], sign * hi[perm]
        if not (np.allclose(np.minimum(a, b), lo) and np.allclose(np.maximum(a, b), hi)):
            raise ConfigError(f"mirror: {env.name!r}'s action box does not map onto itself")
    return m


def config_mirror(env, env_params, mirror: bool, gate: bool, space=None) -> Mirror | None:
    """The reflection an agent's ``mirror`` / ``mirror_gate`` options ask for (``env_mirror``),
    or None without ``mirror``; ``mirror_gate`` alone is refused."""
    if gate and not mirror:
        raise ConfigError("mirror_gate=true needs mirror=true")
    return env_mirror(env, env_params, space, gate) if mirror else None


def mirrored_apply(
    m: Mirror | None,
    apply: Callable[..., jax.Array],
    net_input: Callable[[jax.Array], jax.Array],
    obs: jax.Array,
    actions: tuple[jax.Array, ...] = (),
    out: str | None = None,
) -> jax.Array:
    """``apply(net_input(obs), *actions)``, made symmetric under ``m`` (``symmetrized``; the
    plain call when ``m`` is None): the image's observation is ``m.obs(obs)``, its actions
    ``m.action(a)``, its output mapped back by the ``Mirror`` method named ``out``
    (``"action"``, ``"q_row"``; None: invariant), and a gated ``m`` holds only where
    ``m.holds(obs)``."""
    x = net_input(obs)
    if m is None:
        return apply(x, *actions)
    images = (net_input(m.obs(obs)), *(m.action(a) for a in actions))
    out_map = getattr(m, out) if out else (lambda y: y)
    holds = m.holds(obs) if m.gate else None
    return symmetrized(apply, (x, *actions), images, out_map, holds)


def symmetrized(
    apply: Callable[..., jax.Array],
    args: tuple[jax.Array, ...],
    mirrored: tuple[jax.Array, ...],
    out_map: Callable[[jax.Array], jax.Array] = lambda y: y,
    holds: jax.Array | None = None,
) -> jax.Array:
    """``(apply(*args) + out_map(apply(*mirrored))) / 2``, both images in one call (each
    argument and its image stacked on a new leading axis).

    ``holds`` (``Mirror.holds`` of the observations, 1 or 0 per sample): where it is 0 the
    plain ``apply(*args)`` is returned instead, i.e. the symmetric part plus ``1 - holds``
    times the antisymmetric part ``(f - out_map(f_mirrored)) / 2``, so one network serves
    both regimes and its gradient reaches both."""
    out = apply(*(jnp.stack([a, b]) for a, b in zip(args, mirrored, strict=True)))
    plain, image = out[0], out_map(out[1])
    if holds is None:
        return 0.5 * (plain + image)
    h = jnp.asarray(holds, plain.dtype).reshape(holds.shape + (1,) * (plain.ndim - holds.ndim))
    return 0.5 * (plain + image) + (1.0 - h) * 0.5 * (plain - image)
