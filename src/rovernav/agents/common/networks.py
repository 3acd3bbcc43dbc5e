"""Small Flax networks shared by the agents."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp
import optax


class MLP(nn.Module):
    """ReLU MLP with a linear head of ``out`` units."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x):
        x = x.astype(jnp.float32)
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


def clipped_adam(lr: float, max_grad_norm: float) -> optax.GradientTransformation:
    """Adam after a global-norm clip, on the parameters flattened into one vector.

    The same update as ``optax.chain(clip_by_global_norm, adam)`` on the parameter tree
    (up to float rounding of the norm's sum), but one fused elementwise kernel instead of
    several per leaf: on the CPU the small kernels' dispatch dominated the optimizer's cost.
    Measured (DQN, MLP 128-128, batch 128, one update on a fixed batch, 2-core CPU):
    588 -> 540 us per update.
    """
    return optax.flatten(optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr)))
