"""``make demo``: DQN-HER on Mars 10x10 with 4 seeds, compared with random and A*.

Trains (or resumes, or reuses a finished run in ``demo_out/``), evaluates the greedy policy
of every seed and the two baselines on the same 1,000 fresh scenes, prints the table and
writes a GIF of one episode.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax

from rovernav._compile import use_compilation_cache
from rovernav.agents.common.driver import RunConfig, UserError, evaluate_policy, load_run, train
from rovernav.cli import _ci_line, _print_table, episode_frames
from rovernav.controllers import make_controller
from rovernav.envs.mars.viewer import write_gif
from rovernav.evaluation.rollout import record_episode

ENV = "rovernav/Mars-10x10-v0"
OUT = Path("demo_out")


def main() -> int:
    run_dir = OUT / "dqn-her-10x10"
    rc = RunConfig(env_id=ENV, agent="dqn-her", seeds=4, eval_episodes=1000)
    use_compilation_cache()  # as a `rovernav` command does: a second `make demo` reuses it
    try:
        if (run_dir / "summary.json").exists():
            print(f"reusing the finished run in {run_dir}")
            summary = json.loads((run_dir / "summary.json").read_text())
        else:
            resume = (run_dir / "config.json").exists()  # a killed run, checkpoint or not
            print(("resuming" if resume else "training") + f" DQN-HER, 4 seeds -> {run_dir}")
            summary = train(rc, run_dir, resume=resume)
        run, state, _ = load_run(run_dir)
    except UserError as e:
        print(f"rovernav demo: error: {e}", file=sys.stderr)
        return 2
    env, params = run.env, run.eval_params
    rows = {"dqn-her x4": summary["mean"]}
    for name in ("random", "astar"):
        rows[name] = evaluate_policy(env, params, make_controller(name, env, params), None, 1000)
    title = "Mars 10x10, 1,000 fresh scenes (dqn-her: mean of 4 seeds; astar: full map)"
    _print_table(title, rows, _ci_line(summary["per_seed"]))
    print(f"training wall clock {summary['wall_clock_s']:.1f} s")
    policy = run.agent.policy()
    pparams = jax.tree.map(lambda x: x[0], state.params)
    rec = jax.device_get(record_episode(env, params, policy, pparams, jax.random.PRNGKey(3)))
    gif = write_gif(episode_frames(env, params, rec), OUT / "dqn-her-10x10.gif")
    print(f"wrote {gif}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
