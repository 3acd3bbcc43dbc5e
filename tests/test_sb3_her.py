"""Stable-Baselines3's DQN + HerReplayBuffer train on a Mars id through the adapter.

A contract test with a tiny budget: it checks the goal-dict spaces, ``compute_reward`` on
SB3's batched calls, and that training and prediction run; it does not check learning.
"""

import gymnasium as gym
import numpy as np
import pytest

import rovernav  # noqa: F401

sb3 = pytest.importorskip("stable_baselines3", reason="bench extra not installed")


def test_sb3_dqn_her_runs_on_mars():
    from stable_baselines3 import DQN, HerReplayBuffer
    from stable_baselines3.common.logger import Logger

    env = gym.make("rovernav/Mars-10x10-v0")
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    # The goal-env contract SB3 relies on: batched compute_reward with infos.
    base = env.unwrapped
    ach = np.stack([obs["achieved_goal"]] * 3)
    des = np.stack([obs["achieved_goal"], obs["desired_goal"], obs["desired_goal"]])
    r = base.compute_reward(ach, des, np.array([{"is_collision": False}] * 3))
    assert r.shape == (3,) and r[0] == 0.0 and r[1] == -1.0
    # SB3's default (copy_info_dict=False) hands over empty infos: a relabelled collision
    # would score as a step or a success, so the adapter refuses it by name.
    with pytest.raises(ValueError, match="copy_info_dict"):
        base.compute_reward(ach, des, [{} for _ in range(3)])
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": 4,
            "goal_selection_strategy": "future",
            "copy_info_dict": True,
        },
        learning_starts=100,
        buffer_size=2_000,
        batch_size=32,
        policy_kwargs={"net_arch": [32]},
        seed=0,
        verbose=0,
    )
    # A logger with no outputs: SB3's default makes an empty /tmp/SB3-<time> folder per learn().
    model.set_logger(Logger(None, []))
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 400
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
