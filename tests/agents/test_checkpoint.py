"""Checkpoints: round trip, and refusal of damaged or mismatched files."""

import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common import checkpoint


def _tree():
    return {"a": jnp.arange(6.0).reshape(2, 3), "b": (jnp.int32(7), jnp.ones(4, bool))}


def test_round_trip(tmp_path):
    p = tmp_path / "ck.npz"
    checkpoint.save(p, _tree(), {"chunk": 3})
    tree, meta = checkpoint.load(p, _tree())
    assert meta == {"chunk": 3}
    np.testing.assert_array_equal(tree["a"], _tree()["a"])
    assert int(tree["b"][0]) == 7 and tree["b"][1].dtype == bool
    # No temporary file is left behind.
    assert [f.name for f in tmp_path.iterdir()] == ["ck.npz"]


def test_corrupt_file_is_refused(tmp_path):
    p = tmp_path / "ck.npz"
    checkpoint.save(p, _tree(), {"chunk": 0})
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.load(p, _tree())
    p.write_bytes(b"not a checkpoint at all")
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.load(p, _tree())


def test_mismatched_template_is_refused(tmp_path):
    p = tmp_path / "ck.npz"
    checkpoint.save(p, _tree(), {"chunk": 0})
    other = {"a": jnp.zeros((3, 3)), "b": (jnp.int32(0), jnp.ones(4, bool))}
    with pytest.raises(checkpoint.CheckpointError, match="does not fit"):
        checkpoint.load(p, other)
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load(tmp_path / "missing.npz", _tree())
