"""The mixed-precision MLP: exact products where bfloat16 is exact, the float32 network's
parameters, outputs and gradients close to float32's, and unknown precisions refused."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common.config import ConfigError, config_from_dict
from rovernav.agents.common.networks import MLP, bf16_matmul
from rovernav.agents.dqn import DQNConfig
from rovernav.agents.hdqn import HDQNConfig


def _ints(key, shape):
    # Small integers are exact in bfloat16, and so are their products' sums in float32.
    return jax.random.randint(key, shape, -3, 4).astype(jnp.float32)


@pytest.mark.parametrize("lead", [(), (5,), (2, 3)])
def test_bf16_matmul_and_its_gradient_are_exact_on_small_integers(lead):
    kx, kw, kg = jax.random.split(jax.random.PRNGKey(0), 3)
    x = _ints(kx, (*lead, 7)) if lead else _ints(kx, (7,))
    w = _ints(kw, (7, 4))
    g = _ints(kg, (*lead, 4)) if lead else _ints(kg, (4,))
    bf = jnp.bfloat16
    y, vjp = jax.vjp(bf16_matmul, x.astype(bf), w.astype(bf))
    assert y.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(y), np.asarray(x) @ np.asarray(w))
    dx, dw = vjp(g)
    assert dx.dtype == bf and dw.dtype == bf
    xn, wn, gn = map(np.asarray, (x, w, g))
    np.testing.assert_array_equal(np.asarray(dx, np.float32), gn @ wn.T)
    np.testing.assert_array_equal(
        np.asarray(dw, np.float32), xn.reshape(-1, 7).T @ gn.reshape(-1, 4)
    )


def test_bf16_mlp_has_the_float32_parameters_and_close_outputs_and_gradients():
    x = jax.random.normal(jax.random.PRNGKey(1), (128, 52))
    f32, b16 = MLP((128, 128), 4), MLP((128, 128), 4, "bfloat16")
    p = f32.init(jax.random.PRNGKey(2), x)
    pb = b16.init(jax.random.PRNGKey(2), x)
    # Same tree, same values: a checkpoint loads into either precision.
    assert jax.tree.structure(p) == jax.tree.structure(pb)
    for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(pb), strict=True):
        assert b.dtype == jnp.float32
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    ya, yb = f32.apply(p, x), b16.apply(p, x)
    assert yb.dtype == jnp.float32
    assert float(jnp.abs(ya - yb).max() / jnp.abs(ya).max()) < 0.02
    assert not np.array_equal(np.asarray(ya), np.asarray(yb))  # the products did round
    # bfloat16 keeps 8 bits of mantissa: gradients agree in direction, not to the bit.
    for xs in (x, x.reshape(4, 32, 52), x[0]):
        ga = jax.grad(lambda q, xs=xs: (f32.apply(q, xs) ** 2).mean())(p)
        gb = jax.grad(lambda q, xs=xs: (b16.apply(q, xs) ** 2).mean())(p)
        for a, b in zip(jax.tree.leaves(ga), jax.tree.leaves(gb), strict=True):
            assert b.dtype == jnp.float32
            cos = float((a * b).sum() / (jnp.linalg.norm(a) * jnp.linalg.norm(b)))
            assert cos > 0.99, cos


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="compute_dtype"):
        MLP((8,), 2, "float16").init(jax.random.PRNGKey(0), jnp.zeros(3))
    for cls in (DQNConfig, HDQNConfig):
        with pytest.raises(ConfigError, match="compute_dtype"):
            config_from_dict(cls, {"compute_dtype": "float16"})
        assert config_from_dict(cls, {"compute_dtype": "bfloat16"}).compute_dtype == "bfloat16"
