"""The ``rovernav`` command line: list, train, eval, compare, render, plot, reproduce.

Bad input ends with one line ``rovernav: error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import io
import json
import os
import re
import sys
from contextlib import redirect_stderr
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from rovernav.agents.common.config import ConfigError, parse_overrides


@dataclass
class List:
    """List the registered env ids, agents and controllers."""

    json: bool = False
    """Print one JSON object with lists ``envs``, ``agents``, ``controllers``."""


@dataclass
class Train:
    """Train an agent on an env, several seeds at once, into an output folder."""

    env: tyro.conf.Positional[Annotated[str, tyro.conf.arg(metavar="ENV")]]
    """Env id, e.g. rovernav/Mars-10x10-v0 (see `rovernav list`)."""
    agent: tyro.conf.Positional[Annotated[str, tyro.conf.arg(metavar="AGENT")]]
    """Agent name, e.g. dqn-her."""
    seeds: int | None = None
    """Independent seeds, trained together (vmapped); default 1 (with --resume: the run's)."""
    steps: int | None = None
    """Environment steps per seed (default: the agent's total_steps)."""
    out: Path | None = None
    """Output folder (default runs/<env>-<agent>)."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint (with its saved seeds and config)."""
    density: float | None = None
    """Obstacle density of the Mars scenes, in [0, 1)."""
    env_set: tuple[str, ...] = ()
    """Env parameter overrides, key=value (e.g. --env-set min_goal_dist=8 max_steps=30)."""
    set: tuple[str, ...] = ()
    """Agent config overrides, key=value (e.g. --set lr=0.0005 hidden=64,64)."""
    config: Path | None = None
    """JSON file of agent config overrides (applied before --set)."""
    episodes: int | None = None
    """Fresh scenes for the final greedy evaluation; default 1000 (with --resume: the run's)."""
    reward: str | None = None
    """Your reward function instead of the env's: FILE.py:FUNCTION (or module:FUNCTION), a
    jax.numpy function of one RewardStep (obs, action, next_obs, reward, terminated,
    truncated, info, state, next_state, params) returning the step's reward."""
    quiet: bool = False
    """No progress bar."""


@dataclass
class Eval:
    """Evaluate a trained run (greedy) or a controller on fresh scenes (on the Khepera ids
    also on the paper's eight test targets: time, ISE, IAE, ITSE, ITAE)."""

    run: Path | None = None
    """A folder written by `rovernav train`."""
    env: str | None = None
    """Env id (with --controller)."""
    controller: str | None = None
    """Controller name (see `rovernav list`: random, astar, villela, ipc, ...)."""
    episodes: int = 1000
    """Fresh scenes to evaluate on (each seed of a run: the JSON's mean counts them all)."""
    density: float | None = None
    """Obstacle density (with --env)."""
    env_set: tuple[str, ...] = ()
    """Env parameter overrides, key=value (with --env)."""
    json: bool = False
    """Print JSON instead of a table."""
    by_path_length: int | None = None
    """Mars ids: also break the rates down by the scene's shortest path (A* steps; the
    shortest tour on the multi-goal ids), in bins of this many steps (JSON:
    ``by_path_length``, pooled over a run's seeds, which all meet the same scenes)."""


@dataclass
class Render:
    """Write a GIF, or PNG frames, of one episode of a trained run or a controller."""

    out: Path
    """The GIF to write (FILE.gif), or a new folder to write one PNG per frame into."""
    run: Path | None = None
    """A folder written by `rovernav train` (seed --seed of it acts)."""
    env: str | None = None
    """Env id (with --controller)."""
    controller: str | None = None
    """Controller name (see `rovernav list`: random, astar, villela, ipc, ...)."""
    seed: int = 0
    """Which trained seed acts, and the scene's key."""
    fps: float = 4.0
    """Frames per second of the GIF (> 0)."""
    env_set: tuple[str, ...] = ()
    """Env parameter overrides, key=value (with --env; e.g. ir_half_angle=20, the
    position study's IR beams)."""
    tour: bool = False
    """Khepera ids: drive the paper's TP1-TP3 tour from the centre (its test run) instead of
    an episode of the env."""
    target: float | None = None
    """Khepera ids: drive the single-target test run to the test target at this bearing
    (degrees: 178, 135, 45, 0, 90, 225, 270 or 315, 0.95 m out; from the centre, heading
    0, 100 s), the run `rovernav eval` times, instead of an episode of the env."""
    overwrite: bool = False
    """Replace an existing --out GIF (without it one is refused and left as it is)."""


@dataclass
class Plot:
    """Plot the training curves of one or more runs: mean over seeds with a 95 % band."""

    runs: tyro.conf.Positional[Annotated[tuple[Path, ...], tyro.conf.arg(metavar="RUN [RUN ...]")]]
    """Folders written by `rovernav train` (one panel per env id, one line per run)."""
    out: Path
    """The PNG to write."""
    metric: Literal["success", "collision", "timeout"] = "success"
    """Which rate of the training episodes to plot."""
    window: int = 100
    """Training episodes per point (a rolling window, as the paper's curves)."""
    overwrite: bool = False
    """Replace an existing --out PNG (without it one is refused and left as it is)."""


@dataclass
class Compare:
    """Compare two trained runs (or a run and a controller) on the same fresh scenes: the
    difference of each metric with a 95 % CI (scenes resampled paired, seeds per side) and
    the probability that a seed of A does better than a seed of B."""

    runs: tyro.conf.Positional[Annotated[tuple[Path, ...], tyro.conf.arg(metavar="RUN_A [RUN_B]")]]
    """Two folders written by `rovernav train` on the same env, or one with --controller."""
    controller: Annotated[str | None, tyro.conf.arg(metavar="NAME")] = None
    """Compare RUN_A with this controller (random, astar, ...) on RUN_A's env."""
    episodes: int = 1000
    """Fresh scenes (the same for both sides)."""
    json: bool = False
    """Print JSON instead of a table."""


@dataclass
class Reproduce:
    """Reproduce a paper's study: every table, with the paper's figures beside ours."""

    study: tyro.conf.Positional[Annotated[str, tyro.conf.arg(metavar="STUDY")]]
    """Study name: gdh-dqn or position-control (see `rovernav list`)."""
    quick: bool = False
    """Fewer seeds and steps, same code path (a few minutes)."""
    seeds: int | None = None
    """Seeds per cell (default 10; 2 with --quick)."""
    out: Path | None = None
    """Output folder (default results/<study>[-quick]); rerun to resume it."""
    ray: str | None = None
    """Run the cells as Ray tasks: `--ray` alone starts a local Ray instance, `--ray HOST:PORT`
    joins a cluster."""
    jobs: int | None = None
    """Cells trained at a time, each in a worker process of this machine (default: one per
    core with --quick, whose short cells are mostly compiling; 1 otherwise)."""
    quiet: bool = False
    """No progress bars."""


#: Studies ``rovernav reproduce`` knows: name -> (module, description).
STUDIES = {
    "gdh-dqn": ("rovernav.experiments.gdh_dqn", "Zhou et al. 2024: Mars single- and multi-goal"),
    "position-control": (
        "rovernav.experiments.position_control",
        "Quiroga et al. 2022: Khepera IV position control, DQN and DDPG vs classical",
    ),
}


class CliError(Exception):
    pass


def _env_overrides(density, env_set=()):
    try:
        values = parse_overrides(env_set)
    except ConfigError as e:
        raise CliError(str(e).replace("--set", "--env-set")) from None
    if density is not None:
        values["density"] = density
    return values


def cmd_list(a: List) -> int:
    from rovernav.agents import DESCRIPTIONS
    from rovernav.controllers import CONTROLLERS
    from rovernav.envs.registry import ENV_SPECS

    if a.json:
        print(
            json.dumps(
                {
                    "envs": list(ENV_SPECS),
                    "agents": list(DESCRIPTIONS),
                    "controllers": list(CONTROLLERS),
                    "studies": list(STUDIES),
                }
            )
        )
        return 0
    from rich.console import Console
    from rich.table import Table

    console = Console()
    sections = {
        "env ids (gymnasium.make, rovernav train ENV)": {
            k: s.description for k, s in ENV_SPECS.items()
        },
        "agents (rovernav train ENV AGENT)": DESCRIPTIONS,
        "controllers (rovernav eval --controller NAME)": dict(CONTROLLERS),
        "studies (rovernav reproduce STUDY)": {k: d for k, (_, d) in STUDIES.items()},
    }
    for title, rows in sections.items():
        t = Table(title=title, title_justify="left")
        # A name is what a user copies into a command: never cut; the description wraps.
        t.add_column("name", no_wrap=True)
        t.add_column("what")
        for k, d in rows.items():
            t.add_row(k, d)
        console.print(t)
    return 0


def _agent_overrides(a: Train) -> dict:
    values: dict = {}
    if a.config is not None:
        try:
            given = json.loads(Path(a.config).read_text())
        except FileNotFoundError:
            raise CliError(f"--config: no such file {a.config}") from None
        except (ValueError, UnicodeDecodeError) as e:
            raise CliError(f"--config: {a.config} is not valid JSON ({e})") from None
        if not isinstance(given, dict):
            names = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}
            kind = names.get(type(given), "a number")
            raise CliError(f"--config: {a.config} must hold a JSON object, not {kind}")
        values.update(given)
    try:
        values.update(parse_overrides(a.set))
    except ConfigError as e:
        raise CliError(str(e)) from None
    if a.steps is not None:
        if a.steps <= 0:
            raise CliError(f"--steps must be > 0, got {a.steps}")
        values["total_steps"] = a.steps
    return values


def _check_writable(path: Path, folder: bool, overwrite: bool = False) -> None:
    """Refuse an output path that cannot be written, before any work: a folder that is a
    file, a file that is a folder, a parent on the way that is a file, or (unless
    ``overwrite``) a file that is already there."""
    path = Path(path)
    if path.exists():
        if folder and not path.is_dir():
            raise CliError(f"--out {path} is a file, not a folder")
        if not folder and path.is_dir():
            raise CliError(f"--out {path} is a folder, not a file")
        if not folder and not overwrite:
            raise CliError(f"--out {path} exists; name a new file, or give --overwrite")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise CliError(f"--out {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK):
        raise CliError(f"--out {path}: {parent} is not writable")


def cmd_train(a: Train) -> int:
    from rovernav.agents.common.driver import RunConfig, train

    out = a.out or Path("runs") / f"{a.env.replace('/', '_')}-{a.agent}"
    _check_writable(out, folder=True)
    # On --resume an option not given is None: the run's saved value (one given must match).
    rc = RunConfig(
        env_id=a.env,
        agent=a.agent,
        seeds=a.seeds if a.seeds is not None or a.resume else 1,
        agent_config=_agent_overrides(a),
        env_params=_env_overrides(a.density, a.env_set),
        eval_episodes=a.episodes if a.episodes is not None or a.resume else 1000,
        reward=a.reward,
    )
    summary = train(rc, out, resume=a.resume, progress=not a.quiet)
    per_seed = summary["per_seed"]
    title = f"{a.agent} on {a.env}: greedy evaluation"
    _print_table(title, _seed_rows(a.agent, per_seed, summary["mean"]), _ci_line(per_seed))
    print(f"wrote {out}/summary.json  (wall clock {summary['wall_clock_s']:.1f} s)")
    return 0


#: Metrics whose spread over seeds ``rovernav eval`` / ``train`` report (95 % CI).
CI_METRICS = ("success_rate", "collision_rate", "timeout_rate", "spl")


def seed_cis(per_seed: list[dict]) -> dict[str, list[float]]:
    """95 % bootstrap CI of the mean over seeds (``evaluation.stats.aggregate``: rliable's
    percentile bootstrap) of each of ``CI_METRICS``; empty for a single seed."""
    from rovernav.evaluation.stats import aggregate

    if len(per_seed) < 2:
        return {}
    out = {}
    for k in CI_METRICS:
        vals = [p[k] for p in per_seed if p[k] is not None]
        agg = aggregate(vals)
        if agg["n"]:
            out[k] = [agg["ci_low"], agg["ci_high"]]
    return out


def _seed_rows(label: str, per_seed: list[dict], mean: dict) -> dict[str, dict]:
    """Table rows of a run: one per seed and their ``mean`` (``driver.mean_metrics``, as
    the caller already has it), or the one seed."""
    if len(per_seed) == 1:
        return {label: per_seed[0]}
    return {**{f"seed {p['seed']}": p for p in per_seed}, "mean": mean}


def _ci_line(per_seed: list[dict], ci: dict[str, list[float]] | None = None) -> str | None:
    """One line under a run's table: the 95 % CI of each mean over its seeds (``ci``:
    ``seed_cis(per_seed)`` when already computed)."""
    ci = seed_cis(per_seed) if ci is None else ci
    if not ci:
        return None
    names = {"success_rate": "success", "collision_rate": "collision", "timeout_rate": "timeout"}
    parts = [f"{names.get(k, k.upper())} [{lo:.3f}, {hi:.3f}]" for k, (lo, hi) in ci.items()]
    return f"95 % CI of the mean over {len(per_seed)} seeds (bootstrap): " + ", ".join(parts)


def _print_table(
    title: str, rows: dict[str, dict], note: str | None = None, first: str = "policy"
) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    for c in [first, "success", "collision", "timeout", "steps to goal", "SPL", "episodes"]:
        t.add_column(c, justify="right" if c != first else "left", overflow="fold")

    def num(v, fmt):
        return "-" if v is None or v != v else format(v, fmt)

    for name, m in rows.items():
        t.add_row(
            name,
            num(m["success_rate"], ".3f"),
            num(m["collision_rate"], ".3f"),
            num(m["timeout_rate"], ".3f"),
            num(m["mean_steps"], ".2f"),
            num(m["spl"], ".3f"),
            str(m["episodes"]),
        )
    console = Console()
    console.print(t)
    if note:
        console.print(note)


def _check_source(run, controller, env) -> None:
    """A command acts either from a trained run or from a named controller on an env."""
    if (run is None) == (controller is None):
        raise CliError("give either --run DIR or --env ENV --controller NAME")
    if controller is not None and env is None:
        raise CliError("--controller needs --env")


def _check_run_env(env: str | None, run_dir: Path, run_env: str) -> None:
    """A --run acts on the env it was trained on; an --env beside it must be that one."""
    if env is not None and env != run_env:
        raise CliError(
            f"--env {env} is not the env of the run in {run_dir} ({run_env}); a --run is "
            "played on the env it was trained on (--env goes with --controller)"
        )


def _controller(env_id: str, name: str, overrides: dict):
    """(env, params, policy) for a controller on ``env_id``."""
    from rovernav.agents.common.driver import build_env
    from rovernav.controllers import make_controller

    env, params = build_env(env_id, overrides)
    try:
        return env, params, make_controller(name, env, params)
    except (KeyError, ValueError) as e:  # unknown name, or an env it does not drive
        raise CliError(e.args[0]) from None


def cmd_eval(a: Eval) -> int:
    from rovernav.agents.common.driver import json_safe, load_run, mean_metrics, policy_episodes
    from rovernav.evaluation.rollout import by_path_length, summarize

    if a.episodes < 1:
        raise CliError(f"--episodes must be >= 1, got {a.episodes}")
    if a.by_path_length is not None and a.by_path_length < 1:
        raise CliError(f"--by-path-length must be >= 1 step, got {a.by_path_length}")
    _check_source(a.run, a.controller, a.env)
    if a.run is not None and (a.density is not None or a.env_set):
        raise CliError("--density and --env-set go with --env; a --run is evaluated on its own env")
    if a.run is not None:
        run, state, _ = load_run(a.run)
        _check_run_env(a.env, a.run, run.rc.env_id)
        _check_path_length_env(a, run.env, a.run)
        run.rc.eval_episodes = a.episodes
        res = run.eval_episodes(state)
        per_seed = run.evaluate(state, res=res)
        result = {**mean_metrics(per_seed), "per_seed": per_seed}
        if len(per_seed) > 1:
            result["ci95"] = seed_cis(per_seed)
        label = run.rc.agent
        env, protocol_args = run.env, (run.agent.policy(), state.params, run.rc.seeds)
        params = run.eval_params
    else:
        env, params, pol = _controller(a.env, a.controller, _env_overrides(a.density, a.env_set))
        _check_path_length_env(a, env, a.env)
        res = policy_episodes(env, params, pol, None, a.episodes)
        result = summarize(res)
        label = a.controller
        protocol_args = (pol, None, 1)
    if a.by_path_length is not None:
        result["by_path_length"] = by_path_length(res, a.by_path_length)
    if _is_position_env(env):
        from rovernav.experiments.position_control import run_test_protocol

        # The protocol's env has the run's (or --env-set's) IR beam.
        beam = float(params.ir_half_angle)
        result["test_targets"] = run_test_protocol(env, *protocol_args, ir_half_angle=beam)
    if a.json:
        print(json.dumps(json_safe(result), allow_nan=False))
    else:
        if a.run is not None:
            title = f"{label} on {run.rc.env_id}: greedy evaluation on fresh scenes"
            note = _ci_line(per_seed, result.get("ci95", {}))
            _print_table(title, _seed_rows(label, per_seed, result), note)
        else:
            _print_table(f"{label} on {a.env}: evaluation on fresh scenes", {label: result})
        if "test_targets" in result:
            _print_protocol(label, result["test_targets"])
        if "by_path_length" in result:
            bins = result["by_path_length"]
            rows = {f"{b['path_length'][0]}-{b['path_length'][1] - 1}": b for b in bins}
            title = f"{label}: by shortest path (all seeds' episodes pooled)"
            _print_table(title, rows, first="shortest path (steps)")
    return 0


def _check_path_length_env(a: Eval, env, source) -> None:
    """``--by-path-length`` needs episodes with a shortest path: the Mars worlds."""
    if a.by_path_length is not None and _is_position_env(env):
        raise CliError(f"--by-path-length: {source} has no shortest path (only the Mars ids do)")


def _is_position_env(env) -> bool:
    from rovernav.envs.position import PositionEnv

    return isinstance(env, PositionEnv)


def _print_protocol(label: str, res: dict) -> None:
    """The Khepera test protocol (``position_control.run_test_protocol``) as a table."""
    from rich.console import Console
    from rich.table import Table

    t = Table(
        title="test targets (Quiroga et al. 2022): each of the 8 at 0.95 m, from the centre, "
        "heading 0; time and indices: mean over the targets reached"
    )
    t.add_column("policy", no_wrap=True)
    for c in ["reached", "time (s)", "ISE", "IAE", "ITSE", "ITAE"]:
        t.add_column(c, justify="right", overflow="fold")

    def row(name, m):
        def num(k):
            return "-" if m[k] != m[k] else f"{m[k]:.2f}"

        keys = ("time", "ise", "iae", "itse", "itae")
        t.add_row(name, f"{100 * m['reached']:.1f} %", *(num(k) for k in keys))

    per = res["per_seed"]
    names = [f"seed {p['seed']}" for p in per] + ["mean"] if len(per) > 1 else [label]
    entries = [*per, res["mean"]] if len(per) > 1 else per
    for name, m in zip(names, entries, strict=True):
        row(name, m)
    console = Console()
    console.print(t)
    tp = ", ".join(f"{b:g}" for b in res["tour_deg"])
    t = Table(
        title=f"TP1-TP3 in one run (bearings {tp}): times in s; indices: mean over the legs",
        show_edge=False,
        padding=(0, 0, 0, 1),
    )
    t.add_column("policy", no_wrap=True)
    for c in ["done", "TP1", "TP2", "TP3", "ISE", "IAE", "ITSE", "ITAE"]:
        t.add_column(c, justify="right", overflow="fold")
    for name, m in zip(names, entries, strict=True):
        tour = m["tour"]
        done = f"{100 * float(tour['done']):.0f}%"
        keys = ("time_tp1", "time_tp2", "time_tp3", "ise", "iae", "itse", "itae")
        cells = [tour[k] for k in keys]
        t.add_row(name, done, *("-" if v != v else f"{v:.2f}" for v in cells))
    console.print(t)


def cmd_render(a: Render) -> int:
    import jax

    from rovernav.agents.common.driver import load_run
    from rovernav.envs.media import frame_ms, write_frames, write_gif
    from rovernav.evaluation.rollout import record_episode

    suffix = Path(a.out).suffix.lower()
    as_gif = suffix == ".gif"
    if not as_gif and suffix:
        raise CliError(f"--out must name a .gif file or a folder for PNG frames, got {a.out}")
    try:
        frame_ms(a.fps)
    except ValueError as e:
        raise CliError(f"--{e}") from None
    _check_writable(Path(a.out), folder=not as_gif, overwrite=a.overwrite)
    if not as_gif and Path(a.out).exists() and any(Path(a.out).iterdir()):
        raise CliError(f"--out {a.out} is not empty; name a new or empty folder for the frames")
    _check_source(a.run, a.controller, a.env)
    target = _test_target(a.target, a.tour)
    if a.run is not None and a.env_set:
        raise CliError("--env-set goes with --env; a --run is rendered on its own env")
    if a.run is not None:
        run, state, _ = load_run(a.run)
        _check_run_env(a.env, a.run, run.rc.env_id)
        if not 0 <= a.seed < run.rc.seeds:
            raise CliError(f"--seed must be in [0, {run.rc.seeds - 1}] for this run")
        env, params = run.env, run.eval_params
        policy = run.agent.policy()
        seed_params, n_seeds, which = state.params, run.rc.seeds, a.seed
    else:
        env, params, policy = _controller(a.env, a.controller, _env_overrides(None, a.env_set))
        seed_params, n_seeds, which = None, 1, 0
    if a.tour or target is not None:
        if not _is_position_env(env):
            flag = "--tour" if a.tour else "--target"
            raise CliError(f"{flag} is for the Khepera position ids, not {env.name}")
        from rovernav.experiments.position_control import recorded_test_run

        # The run `rovernav eval` times, in its program (every seed batched as there).
        beam = float(params.ir_half_angle)
        env, params, rec = recorded_test_run(
            env, policy, seed_params, n_seeds, which, target, ir_half_angle=beam
        )
    else:
        pparams = None if seed_params is None else jax.tree.map(lambda x: x[which], seed_params)
        rec = record_episode(env, params, policy, pparams, jax.random.PRNGKey(a.seed))
    rec = jax.device_get(rec)
    frames = episode_frames(env, params, rec)
    if as_gif:
        write_gif(frames, a.out, fps=a.fps)
    else:
        write_frames(frames, a.out)
    outcome = "success" if rec["success"] else ("collision" if rec["collision"] else "timeout")
    print(f"wrote {a.out} ({len(frames)} frames, {outcome} in {int(rec['steps'])} steps)")
    return 0


def _test_target(bearing: float | None, tour: bool) -> int | None:
    """The index of ``render --target``'s test target (None without one)."""
    if bearing is None:
        return None
    if tour:
        raise CliError("--target and --tour are two different test runs; give one of them")
    from rovernav.envs.position import TEST_BEARINGS_DEG

    if bearing not in TEST_BEARINGS_DEG:
        names = ", ".join(f"{b:g}" for b in TEST_BEARINGS_DEG)
        raise CliError(f"--target must be a test target's bearing ({names}), got {bearing:g}")
    return TEST_BEARINGS_DEG.index(bearing)


def episode_frames(env, params, rec) -> list:
    """RGB frames of a recorded episode: the start, then one per step until it ended (the
    Khepera position worlds: one per 10 steps, half a second of robot time)."""
    import jax

    from rovernav.envs.position import PositionEnv

    first = rec["first_state"]
    n = int(rec["steps"])
    if isinstance(env, PositionEnv):
        from rovernav.envs.position.viewer import episode_frames as position_frames

        states = jax.tree.map(lambda x: x[:n], rec["states"])
        return position_frames(env, params, first, states)
    states = [first] + [jax.tree.map(lambda x, i=i: x[i], rec["states"]) for i in range(n)]
    path = []
    frames = []
    for s in states:
        path.append(tuple(int(v) for v in s.pos))
        frames.append(
            env.render_path(s, params, path)
            if hasattr(env, "render_path")
            else env.render(s, params)
        )
    return frames


def cmd_plot(a: Plot) -> int:
    import numpy as np

    from rovernav.agents.common.driver import load_curve_counts, read_run_config
    from rovernav.evaluation.curves import (
        COLLISION,
        SUCCESS,
        TIMEOUT,
        rolling_rate,
        seed_outcomes,
    )
    from rovernav.experiments.report import plot_curves

    if Path(a.out).suffix.lower() != ".png":
        raise CliError(f"--out must name a .png file, got {a.out}")
    if a.window < 1:
        raise CliError(f"--window must be >= 1, got {a.window}")
    if not a.runs:
        raise CliError("name one or more run folders")
    _check_writable(Path(a.out), folder=False, overwrite=a.overwrite)
    code = {"success": SUCCESS, "collision": COLLISION, "timeout": TIMEOUT}[a.metric]
    configs = [
        read_run_config(Path(r), f"{r} is not a rovernav run (no config.json)") for r in a.runs
    ]
    names = [rc.agent for rc in configs]
    panels: dict[str, dict[str, list]] = {}
    for i, (run, rc, name) in enumerate(zip(a.runs, configs, names, strict=True)):
        if names.count(name) > 1:
            name = f"{name} ({Path(run).name})"
        if name in panels.get(rc.env_id, {}):  # the same folder name twice
            name = f"{name} [{i + 1}]"
        counts = load_curve_counts(Path(run))
        try:
            outcomes = seed_outcomes(counts)
        except ValueError as e:  # more outcomes than episodes in a block
            raise CliError(f"{run}/curve.npz is not a valid training curve ({e})") from None
        curves = [rolling_rate(o == code, a.window) for o in outcomes]
        if not any(len(c) for c in curves):
            n = int(counts["episodes"].sum(axis=1).max())
            raise CliError(
                f"{run} has {n} training episodes per seed, fewer than --window {a.window}"
            )
        panels.setdefault(rc.env_id, {})[name] = curves
        last = np.mean([c[-1] for c in curves if len(c)])
        print(f"{name} on {rc.env_id}: {len(curves)} seeds, last {a.metric} rate {last:.3f}")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    title = f"training {a.metric} rate (mean over seeds, 95 % CI)"
    plot_curves(Path(a.out), panels, title, f"{a.metric} rate (last {a.window} episodes)", a.window)
    print(f"wrote {a.out}")
    return 0


def _same_params(p, q) -> bool:
    import jax
    import numpy as np

    la, lb = jax.tree.leaves(p), jax.tree.leaves(q)
    return len(la) == len(lb) and all(
        np.shape(x) == np.shape(y) and np.array_equal(x, y, equal_nan=True)
        for x, y in zip(la, lb, strict=True)
    )


def _side_label(rc, folder: Path, other: str | None) -> str:
    return f"{rc.agent} ({folder.name})" if rc.agent == other else rc.agent


def cmd_compare(a: Compare) -> int:
    from rovernav.agents.common.driver import json_safe, load_run, policy_episodes
    from rovernav.evaluation.compare import METRICS, REPS, compare, verdict

    if a.episodes < 1:
        raise CliError(f"--episodes must be >= 1, got {a.episodes}")
    want = 1 if a.controller is not None else 2
    if len(a.runs) != want:
        raise CliError(
            "name one run folder with --controller"
            if a.controller is not None
            else f"name two run folders to compare, got {len(a.runs)}"
        )
    # Every check before anything is played.
    run_a, state_a, _ = load_run(a.runs[0])
    if a.controller is not None:
        from rovernav.controllers import make_controller

        try:
            pol = make_controller(a.controller, run_a.env, run_a.eval_params)
        except (KeyError, ValueError) as e:  # unknown name, or an env it does not drive
            raise CliError(e.args[0]) from None
        names = (run_a.rc.agent, a.controller)
        seeds_b = 1
    else:
        run_b, state_b, _ = load_run(a.runs[1])
        if run_b.rc.env_id != run_a.rc.env_id or not _same_params(
            run_a.eval_params, run_b.eval_params
        ):
            raise CliError(
                f"{a.runs[0]} and {a.runs[1]} were trained on different envs "
                f"({run_a.rc.env_id} {run_a.rc.env_params} and {run_b.rc.env_id} "
                f"{run_b.rc.env_params}): only runs on the same scenes can be compared"
            )
        names = (
            _side_label(run_a.rc, Path(a.runs[0]), run_b.rc.agent),
            _side_label(run_b.rc, Path(a.runs[1]), run_a.rc.agent),
        )
        seeds_b = run_b.rc.seeds
    res_a = run_a.eval_episodes(state_a, a.episodes)
    if a.controller is not None:
        res_b = policy_episodes(run_a.env, run_a.eval_params, pol, None, a.episodes)
    else:
        res_b = run_b.eval_episodes(state_b, a.episodes)
    try:
        result = compare(res_a, res_b)
    except ValueError as e:  # not the same scenes after all
        raise CliError(str(e)) from None
    result["a"], result["b"] = names
    result["env"] = run_a.rc.env_id
    if a.json:
        print(json.dumps(json_safe(result), allow_nan=False))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(
        title=f"A = {names[0]} ({run_a.rc.seeds} seeds), B = {names[1]} ({seeds_b} "
        f"{'seed' if seeds_b == 1 else 'seeds'}) on {run_a.rc.env_id}: "
        f"the same {result['episodes']} fresh scenes"
    )
    for c in ["metric", "A", "B", "A - B", "95 % CI", "P(A better)", "better at 95 %"]:
        t.add_column(c, justify="left" if c == "metric" else "right", no_wrap=c == "95 % CI")
    for k, m in result["metrics"].items():
        t.add_row(
            k.removesuffix("_rate"),
            f"{m['a']:.3f}",
            f"{m['b']:.3f}",
            f"{m['difference']:+.3f}",
            f"[{m['ci_low']:+.3f}, {m['ci_high']:+.3f}]",
            f"{m['p_a_better']:.2f}",
            verdict(m, METRICS[k]) or "neither",
        )
    console = Console()
    console.print(t)
    sc = result["scenes"]
    console.print(
        f"scenes by success over seeds: A more often {sc['a_better']}, B more often "
        f"{sc['b_better']}, tied {sc['tied']}. CI: percentile bootstrap ({REPS:,} "
        "replicates), the scenes resampled together (paired), each side's seeds apart; "
        "P(A better): rliable's probability of improvement over seeds."
    )
    return 0


def _check_reproduce(a: Reproduce) -> None:
    if a.study not in STUDIES:
        raise CliError(f"unknown study {a.study!r} (known: {', '.join(STUDIES)})")
    if a.seeds is not None and a.seeds < 1:
        raise CliError(f"--seeds must be >= 1, got {a.seeds}")
    if a.jobs is not None and a.jobs < 1:
        raise CliError(f"--jobs must be >= 1, got {a.jobs}")


def cmd_reproduce(a: Reproduce) -> int:
    import importlib

    # Its study, --seeds and --jobs were checked before JAX came in (check_names).
    module = importlib.import_module(STUDIES[a.study][0])
    out = a.out or Path("results") / (a.study + ("-quick" if a.quick else ""))
    _check_writable(out, folder=True)
    module.reproduce(out, a.seeds, a.quick, a.ray, progress=not a.quiet, jobs=a.jobs)
    return 0


COMMANDS = {
    "list": (List, cmd_list),
    "train": (Train, cmd_train),
    "eval": (Eval, cmd_eval),
    "compare": (Compare, cmd_compare),
    "render": (Render, cmd_render),
    "plot": (Plot, cmd_plot),
    "reproduce": (Reproduce, cmd_reproduce),
}


def check_names(args) -> None:
    """Refuse an unknown env id, agent, controller or study, and a study's bad counts,
    before JAX is imported (the registries' own messages; ``make_env``, ``get_agent`` and
    ``make_controller`` check the same again for callers outside the command line)."""
    from rovernav.agents import check_agent
    from rovernav.controllers import check_controller
    from rovernav.envs.registry import check_env_id

    checks = (("env", check_env_id), ("agent", check_agent), ("controller", check_controller))
    try:
        for field, check in checks:
            if getattr(args, field, None) is not None:
                check(getattr(args, field))
    except KeyError as e:
        raise CliError(e.args[0]) from None
    if isinstance(args, Reproduce):
        _check_reproduce(args)


def _ray_flag(argv: list[str]) -> list[str]:
    """``--ray`` may come without a value (a local Ray instance): give it ``local``."""
    out = list(argv)
    for i, tok in enumerate(out):
        if tok == "--ray" and (i + 1 == len(out) or out[i + 1].startswith("-")):
            out.insert(i + 1, "local")
            break
    return out


#: Flags that take several values; repeating one adds to it instead of replacing it.
LIST_FLAGS = ("--set", "--env-set")


def _merge_repeated(argv: list[str]) -> list[str]:
    """``--set a=1 --set b=2`` means ``--set a=1 b=2`` (argparse would keep only the last)."""
    values: dict[str, list[str]] = {}  # flag -> its values, in order, from every occurrence
    out: list[str | list[str]] = []  # tokens; each list flag's values sit at its first use
    i = 0
    while i < len(argv):
        flag, eq, first = argv[i].partition("=")
        i += 1
        if flag not in LIST_FLAGS:
            out.append(argv[i - 1])
            continue
        if flag not in values:
            values[flag] = []
            out += [flag, values[flag]]
        if eq:
            values[flag].append(first)
        while i < len(argv) and not argv[i].startswith("-"):
            values[flag].append(argv[i])
            i += 1
    return [t for tok in out for t in (tok if isinstance(tok, list) else [tok])]


def _parse(argv):
    from tyro.extras import subcommand_cli_from_dict

    err = io.StringIO()
    try:
        with redirect_stderr(err):
            return subcommand_cli_from_dict(
                {k: v for k, (v, _) in COMMANDS.items()}, args=argv, prog="rovernav"
            )
    except SystemExit as e:
        if e.code in (0, None):
            raise
        text = " ".join(err.getvalue().split())
        raise CliError(_short_tyro_error(text, argv[0] if argv else None)) from None


def _short_tyro_error(text: str, command: str | None = None) -> str:
    """tyro draws a box of several lines; keep the sentence that names the problem."""
    text = re.sub(r"[│╭╮╰╯─━┃┏┓┗┛]+", " ", text)
    text = re.sub(r"(?<!\S)-{3,}(?!\S)", " ", text)  # the rules of its ASCII boxes
    text = " ".join(text.split())
    for short in (_bad_typed_value, _missing, _misplaced, _unrecognized):
        said = short(text, command)
        if said:
            return said
    for marker in (
        "Unrecognized options:",
        "Required options",
        "Missing",
        "Error parsing",
        "invalid",
    ):
        i = text.find(marker)
        if i >= 0:
            return text[i : i + 200].split(" For full helptext")[0].strip()
    return text[:200] or "invalid arguments (see rovernav --help)"


#: tyro's names of the value types our options take, and how a message names them.
_TYPE_WORDS = {"INT": "a whole number", "FLOAT": "a number", "PATH": "a path", "STR": "a string"}


def _bad_typed_value(text: str, command: str | None) -> str | None:
    """``--steps 1e5``: tyro's "Error parsing --steps: no type matching {None}|INT could be
    instantiated from ['1e5']. Got errors: ..." becomes "--steps takes a whole number, got
    '1e5' (write 100000)"."""
    m = re.search(r"Error parsing (--[\w-]+): (.*)", text)
    if not m:
        return None
    flag, rest = m.groups()
    kind = re.search(r"\b(INT|FLOAT|PATH|STR)\b", rest)
    if kind:
        kind = kind.group(1)
    elif "invalid literal for int()" in rest:
        kind = "INT"
    elif "could not convert string to float" in rest:
        kind = "FLOAT"
    else:
        return None
    said = f"{flag} takes {_TYPE_WORDS[kind]}"
    value = re.search(r"from \[(.*?)\]", rest) or re.search(r": ('[^']*')", rest)
    if not value:
        return said
    got = value.group(1)
    try:
        number = float(got.strip("'"))
    except ValueError:
        number = None
    whole = kind == "INT" and number is not None and number.is_integer()
    hint = f" (write {int(number)})" if whole else ""
    return f"{said}, got {got}{hint}"


def _missing(text: str, command: str | None) -> str | None:
    """ "rovernav render needs --out PATH (see rovernav render --help)", "--steps needs a
    value": tyro's missing-argument messages without the help text after them."""
    m = re.search(r"Required options Missing from (rovernav \w+): (.*)", text)
    if m:
        cmd, rest = m.groups()
        names = []
        for entry in rest.split("(required)"):
            words = entry.split()
            if not words or not re.fullmatch(r"--[\w-]+|[A-Z][A-Z_]*", words[0]):
                continue
            metavar = len(words) > 1 and words[0].startswith("--") and words[1].isupper()
            names.append(" ".join(words[:2]) if metavar else words[0])
        if names:
            return f"{cmd} needs {', '.join(names)} (see {cmd} --help)"
    m = re.search(r"Missing value for argument '(--[\w-]+)'", text)
    return f"{m.group(1)} needs a value" if m else None


def _misplaced(text: str, command: str | None) -> str | None:
    """Another command's option: "rovernav eval takes no --seed (rovernav render does; see
    rovernav eval --help)"."""
    m = re.search(r"Unrecognized or misplaced options: (.*?) Arguments are applied", text)
    given = re.findall(r"(--[\w-]+) \(applied to rovernav (\w+)\)", m.group(1)) if m else []
    if not given:
        return None
    flag, cmd = given[0]
    takers = [f"rovernav {c}" for f, c in _suggested_flags(text) if f == flag]
    note = ""
    if takers:
        who = takers[0] if len(takers) == 1 else ", ".join(takers[:-1]) + " and " + takers[-1]
        note = f"{who} {'does' if len(takers) == 1 else 'do'}; "
    return f"rovernav {cmd} takes no {flag} ({note}see rovernav {cmd} --help)"


def _unrecognized(text: str, command: str | None) -> str | None:
    """ "Unrecognized option --jsn (did you mean --json?)" with this command's nearest flag,
    and "unknown command 'trian' (commands: ...)"."""
    m = re.search(
        r"Unrecognized options: (.*?)(?= Perhaps you meant| Available subcommands| For full|$)"
        r"(?: Available subcommands: (.*?)(?= For full|$))?",
        text,
    )
    if not m:
        return None
    given = [o for o in m.group(1).split(", ") if o]
    if m.group(2):  # the first word is no command
        return f"unknown command {given[0]!r} (commands: {m.group(2).strip()})"
    said = f"Unrecognized option{'s' if len(given) > 1 else ''} {', '.join(given)}"
    bare = [o for o in given if not o.startswith("-")]
    if command in ("eval", "render") and len(bare) == len(given) == 1:
        # `rovernav eval RUN` as `plot` and `compare` take their runs: say the flag.
        return f"{said} (rovernav {command} takes a run folder as --run {bare[0]})"
    near = [f for f, c in _suggested_flags(text) if c == command]
    return said + (f" (did you mean {near[0]}?)" if near else "")


def _suggested_flags(text: str) -> list[tuple[str, str]]:
    """(flag, command) pairs of tyro's "Perhaps you meant:" block, which lists near names
    of every subcommand, each entry ending "in rovernav CMD --help" (an entry that starts
    with no flag is the previous flag's, in another command), first seen first."""
    block = text.partition("Perhaps you meant:")[2].split(" For full helptext")[0]
    parts = re.split(r" in rovernav (\w+) --help", block)
    pairs, flag = [], None
    for chunk, cmd in zip(parts[0:-1:2], parts[1::2], strict=True):
        m = re.match(r"\s*(--[\w-]+)", chunk)
        flag = m.group(1) if m else flag
        if flag and (flag, cmd) not in pairs:
            pairs.append((flag, cmd))
    return pairs


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush into a closed pipe
    does not print a second error (Python's documented way, `signal` docs, SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, io.UnsupportedOperation):
        pass  # stdout is not a file descriptor (captured in a test): nothing to flush


def main(argv: list[str] | None = None) -> int:
    from rovernav.errors import UserError

    argv = sys.argv[1:] if argv is None else argv
    try:
        args = _parse(_merge_repeated(_ray_flag(argv)))
        # JAX comes in here, after the arguments parsed and the names checked: --help,
        # usage errors, unknown names and `list` go without it (envs/registry.py).
        check_names(args)
        if not isinstance(args, List):
            from rovernav._compile import use_compilation_cache

            use_compilation_cache()
        for cls, fn in COMMANDS.values():
            if isinstance(args, cls):
                return fn(args)
        raise CliError("no command given (see rovernav --help)")
    except (CliError, UserError) as e:
        print(f"rovernav: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `rovernav list | head`: the reader left; say nothing more
        _silence_stdout()
        return 141
    except OSError as e:  # a file system error the checks above did not foresee
        where = f": {e.filename}" if e.filename else ""
        print(f"rovernav: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rovernav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
