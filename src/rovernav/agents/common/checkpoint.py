"""Checkpoints as ``.npz`` (arrays only, loaded with ``allow_pickle=False``) plus JSON.

A checkpoint stores every leaf of a pytree under its index; loading needs a template of the
same structure (from the agent's ``init``), and every shape and dtype is checked against it,
so a file from another config or a damaged file is refused with a message, never half-used.
Writes go to a temporary file and are renamed into place, so a run killed mid-write keeps
its previous checkpoint.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt or does not fit the run."""


def save(path: str | Path, tree: Any, meta: dict[str, Any]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree.leaves(tree)
    arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load(path: str | Path, template: Any, sharding: Any = None) -> tuple[Any, dict[str, Any]]:
    """Restore a pytree shaped like ``template`` (arrays, or ``jax.eval_shape``'s shapes)
    and the saved metadata. Each array is placed with ``sharding`` where given, else where
    the template's leaf lives, else on the default device."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path}")
    leaves, treedef = jax.tree.flatten(template)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["__meta__"]).decode())
            arrays = [z[f"leaf_{i:05d}"] for i in range(len(leaves))]
            if len(z.files) != len(leaves) + 1:
                raise CheckpointError(
                    f"checkpoint {path} has {len(z.files) - 1} arrays, "
                    f"the run expects {len(leaves)}"
                )
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as e:
        raise CheckpointError(
            f"checkpoint {path} is corrupt or unreadable ({type(e).__name__})"
        ) from None
    for i, (a, t) in enumerate(zip(arrays, leaves, strict=True)):
        t = np.asarray(t) if not hasattr(t, "shape") else t
        if a.shape != tuple(t.shape) or a.dtype != t.dtype:
            raise CheckpointError(
                f"checkpoint {path} does not fit this run: array {i} is {a.dtype}{list(a.shape)}, "
                f"expected {t.dtype}{list(t.shape)}"
            )
    restored = []
    for a, t in zip(arrays, leaves, strict=True):
        where = sharding if sharding is not None else getattr(t, "sharding", None)
        restored.append(jax.numpy.asarray(a) if where is None else jax.device_put(a, where))
    return jax.tree.unflatten(treedef, restored), meta
