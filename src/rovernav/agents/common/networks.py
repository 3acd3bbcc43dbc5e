"""Small Flax networks shared by the agents."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

#: The precisions a config may ask for the hidden layers' products (``MLP.compute_dtype``).
COMPUTE_DTYPES = ("float32", "bfloat16")


@jax.custom_vjp
def bf16_matmul(x: jax.Array, w: jax.Array) -> jax.Array:
    """``x @ w`` of bfloat16 operands with a float32 result, and a backward pass whose two
    products also take bfloat16 operands (the cotangent rounded to bfloat16).

    Why by hand: on this CPU (2-core Intel Xeon with AMX) XLA runs a 128^3 product of
    bfloat16 operands with a float32 result in 9 us, float32 in 31 us; but Flax's bfloat16
    ``Dense`` returns bfloat16 (a slow kernel: DQN's gradient step 629 us vs 417 in
    float32), and JAX's own transpose of the float32-result product multiplies a float32
    cotangent by a bfloat16 operand (about float32's speed: 329 vs 369 us).
    """
    return jnp.matmul(x, w, preferred_element_type=jnp.float32)


def _bf16_matmul_fwd(x, w):
    return bf16_matmul(x, w), (x, w)


def _bf16_matmul_bwd(res, g):
    x, w = res
    g = g.astype(jnp.bfloat16)
    dx = jnp.matmul(g, w.T, preferred_element_type=jnp.float32).astype(x.dtype)
    k, n = w.shape
    # dw contracts the batch axis, the leading one of both operands, and XLA's CPU runs
    # that form of bfloat16 product as slowly as float32: x is transposed into a real
    # (k, batch) array first (the barrier keeps XLA from folding the transpose back into
    # the product). Measured, MLP 52-128-128-4 at batch 128, forward and backward: 188-206
    # us without it, 80 with it, float32 232. The transpose goes through a (batch, k, 1)
    # view: a plain ``.T`` behind the barrier makes the 128^3 dw product 62 us, this 22.
    xt = jax.lax.optimization_barrier(jnp.swapaxes(x.reshape(-1, k)[:, :, None], 0, 1)[:, :, 0])
    dw = jnp.matmul(xt, g.reshape(-1, n), preferred_element_type=jnp.float32).astype(w.dtype)
    return dx, dw


bf16_matmul.defvjp(_bf16_matmul_fwd, _bf16_matmul_bwd)


def _bf16_dot_general(x, w, dimension_numbers, precision=None, preferred_element_type=None):
    """``nn.Dense``'s product (``x``'s last axis against ``w``'s first, the only form Dense
    asks for) through ``bf16_matmul``: Dense keeps its own float32 parameters, initialisers
    and float32 bias add."""
    return bf16_matmul(x.astype(jnp.bfloat16), w.astype(jnp.bfloat16))


class MLP(nn.Module):
    """ReLU MLP with a linear head of ``out`` units.

    ``compute_dtype="bfloat16"`` is mixed precision: the parameters, the optimizer, the
    biases, activations and the head stay float32; the hidden layers' products (forward
    and backward) take bfloat16 operands and accumulate in float32. On CPUs with AMX or
    AVX512-BF16 units that runs those products several times faster; elsewhere it may be
    slower. Measured figures: `docs/speed.md`. The parameter tree is the same either way.
    """

    hidden: Sequence[int]
    out: int
    compute_dtype: str = "float32"

    @nn.compact
    def __call__(self, x):
        if self.compute_dtype not in COMPUTE_DTYPES:
            raise ValueError(f"compute_dtype must be one of {COMPUTE_DTYPES}")
        dot = _bf16_dot_general if self.compute_dtype == "bfloat16" else None
        x = x.astype(jnp.float32)
        for h in self.hidden:
            x = nn.relu(nn.Dense(h, dot_general=dot)(x))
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
