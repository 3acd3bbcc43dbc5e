"""Learning agents, one file per algorithm family; shared pieces in ``common``.

``AGENTS`` maps each name the CLI accepts to its config class, starting config and
``make_train`` (built on first use).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class AgentSpec:
    name: str
    config_cls: type
    base_config: Any
    make_train: Any
    description: str


#: Every agent's name and one line on it, in ``AGENTS``'s order (``rovernav list`` reads
#: them without building ``AGENTS``, whose modules import JAX).
DESCRIPTIONS = {
    "dqn": "DQN (target network, Huber loss, epsilon 1 -> 0)",
    "dqn-shape": "DQN with potential-based reward shaping (Ng et al. 1999)",
    "dqn-her": "DQN with hindsight experience replay, 'future' k = 4",
    "h-dqn": "H-DQN: meta-controller + goal-conditioned controller (Kulkarni et al. 2016)",
    "gdh-dqn": "GDH-DQN: goal-driven two-layer DQN with hindsight in both layers",
    "ddpg": "DDPG: actor-critic, soft targets, OU noise (Lillicrap et al. 2016)",
    "dqn-khepera": "DQN of Quiroga et al. 2022 (Khepera position control): 512-512-256, lr 1.5e-4",
}


def _dqn_specs() -> dict[str, AgentSpec]:
    from rovernav.agents import dqn

    return {
        name: AgentSpec(name, dqn.DQNConfig, cfg, dqn.make_train, DESCRIPTIONS[name])
        for name, cfg in dqn.AGENTS.items()
    }


def _hdqn_specs() -> dict[str, AgentSpec]:
    from rovernav.agents import hdqn

    return {
        name: AgentSpec(name, hdqn.HDQNConfig, cfg, hdqn.make_train, DESCRIPTIONS[name])
        for name, cfg in hdqn.AGENTS.items()
    }


def _ddpg_specs() -> dict[str, AgentSpec]:
    from rovernav.agents import ddpg

    return {
        name: AgentSpec(name, ddpg.DDPGConfig, cfg, ddpg.make_train, DESCRIPTIONS[name])
        for name, cfg in ddpg.AGENTS.items()
    }


def _khepera_specs() -> dict[str, AgentSpec]:
    """DQN as Quiroga et al. (2022) trained it for Khepera IV position control.

    The network 12-512-512-256-3 is REFERENCE.md's (from the authors' public environment);
    the paper's text gives no other DQN setting, so the rest follows the authors' public
    training script (Fco-Quiroga/gym-kheperaposition, ``DQN_training.ipynb``, keras-rl):
    Adam lr 1.5e-4, replay 600,000, epsilon 1 -> 0.1 linearly over 600,000 of 800,000
    steps, 10,000 warm-up steps, and keras-rl's defaults gamma 0.99, batch 32, one gradient
    step per env step (16 per vector step of 16 envs). Its soft target update of rate 0.01
    per step becomes a hard copy every 100 gradient steps (the same time constant): this
    DQN has hard copies only. The loss stays this DQN's Huber loss.
    """
    from rovernav.agents import dqn

    cfg = dqn.DQNConfig(
        variant="dqn",
        hidden=(512, 512, 256),
        total_steps=800_000,
        num_envs=16,
        buffer_size=600_000,
        batch_size=32,
        lr=1.5e-4,
        gamma=0.99,
        eps_start=1.0,
        eps_end=0.1,
        exploration_fraction=0.75,
        learning_starts=10_000,
        train_freq=1,
        gradient_steps=16,
        target_update_interval=100,
        scene_bank=0,
    )
    desc = DESCRIPTIONS["dqn-khepera"]
    return {"dqn-khepera": AgentSpec("dqn-khepera", dqn.DQNConfig, cfg, dqn.make_train, desc)}


@functools.cache
def _agents() -> dict[str, AgentSpec]:
    return {**_dqn_specs(), **_hdqn_specs(), **_ddpg_specs(), **_khepera_specs()}


def __getattr__(name: str):
    # ``AGENTS`` is built on first use: it imports the agents' modules, and with them JAX,
    # which the command line's parsing and ``agents.common.config`` do not need.
    if name == "AGENTS":
        return _agents()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_agent(name: str) -> None:
    """``KeyError`` naming the known agents where ``name`` is not one (no JAX)."""
    if name not in DESCRIPTIONS:
        raise KeyError(f"unknown agent {name!r} (known: {', '.join(DESCRIPTIONS)})")


def get_agent(name: str) -> AgentSpec:
    check_agent(name)
    return _agents()[name]
