"""What the two levels of H-DQN / GDH-DQN do while they train (not a speed benchmark).

Trains one seed through the driver's programs and, after each chunk, reads the options
that ended in it from the high-level replay: how often the high level chose a task goal
(the rest are lattice waypoints), and how many options of each kind ended before their
step budget ran out (their cell reached, or a collision or the episode's end cut them
short), beside the chunk's training success. A low level that cannot reach the waypoints
next to it shows here long before it shows in the success rate.

Run: ``.venv/bin/python benchmarks/hdqn_options.py rovernav/Mars-20x20-MultiGoal-v0 h-dqn
--steps 200000 [--set KEY=VALUE ...]``
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from rovernav.agents.common.config import ConfigError, parse_overrides
from rovernav.agents.common.driver import Run, RunConfig


def new_options(buf, last_head: np.ndarray) -> dict[str, np.ndarray]:
    """The high-level replay's rows written since ``last_head`` (one seed's columns)."""
    head = np.asarray(buf.head)[0]
    cap = buf.data["action"].shape[1]
    out = {"action": [], "tau": []}
    for c in range(head.shape[0]):
        rows = (head[c] - 1 - np.arange((head[c] - last_head[c]) % cap)) % cap
        for k in out:
            out[k].append(np.asarray(buf.data[k][0, rows, c]))
    return {k: np.concatenate(v) for k, v in out.items()} | {"head": head}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("agent", choices=("h-dqn", "gdh-dqn"))
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    try:
        cfg = {"total_steps": args.steps} | parse_overrides(args.set)
    except ConfigError as e:
        ap.error(str(e))
    run = Run(RunConfig(env_id=args.env_id, agent=args.agent, agent_config=cfg)).prepare()
    agent = run.agent
    state = run.init(run.seed_keys())
    head = np.zeros(agent.cfg.num_envs, int)
    for i in range(agent.cfg.num_chunks):
        state, m = run.chunk(state)
        opts = new_options(jax.device_get(state.hi_buffer), head)
        head = opts["head"]
        goal = opts["action"] < agent.k_goals
        budget = np.where(goal, agent.goal_steps, agent.cfg.waypoint_steps)
        early = opts["tau"] < budget
        goal_early = early[goal].mean() if goal.any() else 0.0
        waypoint_early = early[~goal].mean() if (~goal).any() else 0.0
        episodes = int(np.asarray(m["episodes"]).sum())
        print(
            f"chunk {i + 1}/{agent.cfg.num_chunks}: {goal.size} options, task goals "
            f"{goal.mean():.3f} of them (ended early {goal_early:.3f}), waypoints ended "
            f"early {waypoint_early:.3f}; training success "
            f"{int(np.asarray(m['successes']).sum())} of {episodes} episodes",
            flush=True,
        )


if __name__ == "__main__":
    main()
