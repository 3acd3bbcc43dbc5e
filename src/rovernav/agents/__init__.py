"""Learning agents, one file per algorithm family; shared pieces in ``common``.

``AGENTS`` maps each name the CLI accepts to its config class, starting config and
``make_train``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class AgentSpec:
    name: str
    config_cls: type
    base_config: Any
    make_train: Any
    description: str


def _dqn_specs() -> dict[str, AgentSpec]:
    from rovernav.agents import dqn

    desc = {
        "dqn": "DQN (target network, Huber loss, epsilon 1 -> 0)",
        "dqn-shape": "DQN with potential-based reward shaping (Ng et al. 1999)",
        "dqn-her": "DQN with hindsight experience replay, 'future' k = 4",
    }
    return {
        name: AgentSpec(name, dqn.DQNConfig, cfg, dqn.make_train, desc[name])
        for name, cfg in dqn.AGENTS.items()
    }


def _hdqn_specs() -> dict[str, AgentSpec]:
    from rovernav.agents import hdqn

    desc = {
        "h-dqn": "H-DQN: meta-controller + goal-conditioned controller (Kulkarni et al. 2016)",
        "gdh-dqn": "GDH-DQN: goal-driven two-layer DQN with hindsight in both layers",
    }
    return {
        name: AgentSpec(name, hdqn.HDQNConfig, cfg, hdqn.make_train, desc[name])
        for name, cfg in hdqn.AGENTS.items()
    }


AGENTS: dict[str, AgentSpec] = {**_dqn_specs(), **_hdqn_specs()}


def get_agent(name: str) -> AgentSpec:
    if name not in AGENTS:
        raise KeyError(f"unknown agent {name!r} (known: {', '.join(AGENTS)})")
    return AGENTS[name]
