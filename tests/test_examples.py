"""The Python example of the README (``examples/train_from_python.py``) runs as documented:
training chunks logged in order, and each policy's figures consistent (the three outcomes of
an episode sum to one; A* with the full map solves every scene on its shortest path)."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "train_from_python.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("train_from_python", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_from_python_trains_and_evaluates_beside_the_baselines(example):
    lines = []
    tiny = {"chunk_steps": 1_000, "learning_starts": 200, "buffer_size": 2_000, "hidden": (16,)}
    out = example.main(steps=2_000, seeds=2, size=6, episodes=100, config=tiny, log=lines.append)
    chunks = [x for x in lines if x.startswith("chunk ")]
    assert [x.split(":")[0] for x in chunks] == ["chunk 1/2", "chunk 2/2"]
    assert list(out) == ["dqn-her seed 0", "dqn-her seed 1", "astar", "random"]
    for name, r in out.items():
        assert r["episodes"] == 100, name
        total = r["success_rate"] + r["collision_rate"] + r["timeout_rate"]
        assert total == pytest.approx(1.0), (name, r)
    assert out["astar"]["success_rate"] == 1.0 and out["astar"]["spl"] == pytest.approx(1.0)
    assert out["random"]["success_rate"] < 0.5
    assert len(lines) == len(chunks) + len(out)  # and one line per policy
