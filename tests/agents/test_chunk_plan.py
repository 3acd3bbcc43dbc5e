"""How a run's env-step budget is cut into jitted chunks (``config.chunk_plan``)."""

import pytest

from rovernav.agents.common.config import chunk_plan
from rovernav.agents.ddpg import DDPGConfig
from rovernav.agents.dqn import DQNConfig
from rovernav.agents.hdqn import HDQNConfig


def test_chunk_plan_by_hand():
    # 200,000 steps, 20,000-step chunks, 16 env steps a block: 10 chunks of 1,250 blocks.
    assert chunk_plan(200_000, 20_000, 16) == (10, 1250)
    # A budget below one chunk is one chunk of the budget: 3,000 / 16 = 187.5 -> 188 blocks.
    assert chunk_plan(3_000, 20_000, 16) == (1, 188)
    # 30,000 in 20,000-step chunks: 2 chunks; 1,875 blocks -> 938 a chunk (30,016 steps).
    assert chunk_plan(30_000, 20_000, 16) == (2, 938)
    # Fewer blocks than chunks: one block per chunk.
    assert chunk_plan(40, 10, 16) == (3, 1)


@pytest.mark.parametrize("total", [1, 15, 16, 100, 3_000, 30_000, 123_457, 400_000])
@pytest.mark.parametrize("chunk", [10, 1_000, 20_000])
@pytest.mark.parametrize("per_block", [1, 4, 16, 64])
def test_a_run_trains_its_budget_and_less_than_a_block_per_chunk_more(total, chunk, per_block):
    n, blocks = chunk_plan(total, chunk, per_block)
    trained = n * blocks * per_block
    assert n >= 1 and blocks >= 1
    assert total <= trained < total + (n + 1) * per_block
    assert blocks * per_block < chunk + 2 * per_block or n == 1  # chunks near the size asked


@pytest.mark.parametrize(
    "cfg",
    [
        DQNConfig(total_steps=3_000, chunk_steps=20_000, num_envs=16),
        DDPGConfig(total_steps=3_000, chunk_steps=20_000),
        HDQNConfig(total_steps=3_000, chunk_steps=20_000),
    ],
)
def test_agents_train_the_steps_asked_not_a_whole_chunk(cfg):
    trained = cfg.num_chunks * cfg.blocks_per_chunk * cfg.steps_per_block
    assert 3_000 <= trained < 3_000 + cfg.steps_per_block
