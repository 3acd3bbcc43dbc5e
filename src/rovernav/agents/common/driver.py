"""The thin Python driver around an agent's pure ``init``/``train_chunk``.

It vmaps over seeds and jits once, loops over chunks with a progress bar, appends one row
per seed and chunk to ``metrics.csv``, checkpoints after every chunk, and ends with a greedy
evaluation on fresh scenes written to ``summary.json``. ``resume=True`` restarts a killed
run from its last checkpoint and gives the same result as an uninterrupted run.

Every check of the user's input happens before the output folder is touched.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
import zipfile
from dataclasses import dataclass, field
from functools import wraps
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from rovernav._compile import jit_once
from rovernav.agents import get_agent
from rovernav.agents.common import checkpoint
from rovernav.agents.common.config import ConfigError, config_from_dict, config_to_json
from rovernav.envs.gym import make_env
from rovernav.errors import UserError
from rovernav.evaluation.rollout import METRIC_KEYS, by_path_length, rollout, summarize

#: Key of the scenes every evaluation uses: all agents and controllers meet the same ones.
EVAL_KEY = 20240806
#: Bin width (steps of the shortest path) of ``summary.json``'s ``by_path_length`` on the
#: Mars worlds: the final evaluation's rates by trip length, pooled over seeds.
PATH_BIN = 10
#: Key of the training scene bank (disjoint draws from the evaluation scenes).
BANK_KEY = 7

METRICS_FIELDS = [
    "chunk",
    "env_steps",
    "seed",
    "episodes",
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "mean_episode_steps",
    "loss",
    "epsilon",
    "wall_clock_s",
]


#: Scene banks already generated in this process (see ``Run._bank``).
_BANKS: dict[tuple, object] = {}


@dataclass
class RunConfig:
    env_id: str
    agent: str
    seeds: int = 1
    agent_config: dict[str, Any] = field(default_factory=dict)
    env_params: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int = 1000
    #: A custom reward function, ``FILE.py:FUNCTION`` or ``module:FUNCTION`` (``envs/reward.py``)
    reward: str | None = None
    #: SHA-256 of the reward function's file when the run started (``--resume`` checks it)
    reward_sha256: str | None = None

    def to_json(self) -> dict[str, Any]:
        out = {
            "env_id": self.env_id,
            "agent": self.agent,
            "seeds": self.seeds,
            "agent_config": self.agent_config,
            "env_params": self.env_params,
            "eval_episodes": self.eval_episodes,
        }
        if self.reward is not None:
            out["reward"] = self.reward
            out["reward_sha256"] = self.reward_sha256
        return out


def build_env(env_id: str, env_params: dict[str, Any]):
    """The env and validated params for ``env_id`` with overrides (raises ``UserError``)."""
    try:
        env = make_env(env_id)
    except KeyError as e:
        raise UserError(e.args[0]) from None
    try:
        params = env.make_params(**env_params) if env_params else env.default_params
    except ValueError as e:
        raise UserError(str(e)) from None
    return env, params


def with_reward(env, params, spec: str):
    """``env`` with its reward replaced by the function ``spec`` names, checked on a traced
    step (``UserError`` with one line for a spec or function that does not work)."""
    from rovernav.envs import reward
    from rovernav.envs.wrappers import CustomReward

    try:
        wrapped = CustomReward(env, reward.load(spec), spec)
    except reward.RewardSpecError as e:
        raise UserError(str(e)) from None
    try:
        wrapped.check(params)
    except ValueError as e:
        raise UserError(f"--reward {e}") from None
    return wrapped


def seed_mesh(seeds: int, max_devices: int | None = None) -> Mesh | None:
    """A one-axis mesh (``"seeds"``) over the most devices, at most ``max_devices``, whose
    count divides ``seeds``; None where that is one device."""
    devices = jax.devices()
    limit = min(len(devices), seeds, max_devices or len(devices))
    d = max(k for k in range(1, limit + 1) if seeds % k == 0)
    return None if d == 1 else Mesh(np.array(devices[:d]), ("seeds",))


def over_seeds(fn, seeds: int, max_devices: int | None = None, once: bool = False, shared: int = 0):
    """``fn`` vmapped over a leading seed axis of ``seeds`` and jitted. Where there are
    several devices (one per CPU core by default, see ``rovernav._devices``), the seed axis
    is split over as many as divide ``seeds`` (``seed_mesh``), each device running its
    share on its own thread; every input and output leaf has the seed axis first, except
    the last ``shared`` positional arguments, which every seed reads whole (the scene bank:
    ``Run.prepare``; put them on the devices once with ``shared_placement``).

    Per seed the arithmetic is that of the plain ``jit(vmap(fn))`` up to float rounding:
    XLA sums a batched matrix product in an order that depends on the batch size, as it
    already does between ``--seeds 1`` and ``--seeds 2`` on one device. A run is
    reproducible on the same machine; across machines with other core counts it is
    reproducible in distribution, not bit for bit.

    ``once``: a program the run executes once or a few times (``init``, an evaluation),
    jitted by ``rovernav._compile.jit_once``."""
    mesh = seed_mesh(seeds, max_devices)
    jit = jit_once if once else jax.jit

    @wraps(fn)
    def call(*args):
        split = len(args) - shared
        vfn = jax.vmap(fn, in_axes=(0,) * split + (None,) * shared)
        if mesh is None:
            return vfn(*args)
        specs = (PartitionSpec("seeds"),) * split + (PartitionSpec(),) * shared
        sm = jax.shard_map(
            vfn, mesh=mesh, in_specs=specs, out_specs=PartitionSpec("seeds"), check_vma=False
        )
        return sm(*args)

    return jit(call)


def shared_placement(tree, seeds: int, max_devices: int | None = None):
    """``tree`` placed whole on every device that ``over_seeds`` splits ``seeds`` over (on
    the default device where that is one), so that each call does not copy it there."""
    mesh = seed_mesh(seeds, max_devices)
    if mesh is None:
        return jax.device_put(tree, jax.devices()[0])
    return jax.device_put(tree, jax.sharding.NamedSharding(mesh, PartitionSpec()))


class Run:
    """A configured training run: env, agent and the jitted seed-vmapped functions.

    ``max_devices`` caps how many devices the seeds are split over (None: all)."""

    max_devices: int | None = None

    def __init__(self, rc: RunConfig, reward: bool = True):
        """``reward=False`` does not load a custom reward (evaluating a run needs only the
        env, so an evaluation works without the reward function's file)."""
        if rc.seeds < 1:
            raise UserError(f"--seeds must be >= 1, got {rc.seeds}")
        if rc.eval_episodes < 1:
            raise UserError(f"--episodes must be >= 1, got {rc.eval_episodes}")
        self.rc = rc
        try:
            self.spec = get_agent(rc.agent)
        except KeyError as e:
            raise UserError(e.args[0]) from None
        self.env, self.eval_params = build_env(rc.env_id, rc.env_params)
        #: What the agent trains on: the env, or the env with a custom reward. Evaluation
        #: (``self.env``) reports the env's own return, comparable across reward functions.
        self.train_env = self.env
        if rc.reward is not None and reward:
            self.train_env = with_reward(self.env, self.eval_params, rc.reward)
        try:
            self.cfg = config_from_dict(
                self.spec.config_cls, rc.agent_config, self.spec.base_config
            )
            # The agent's own checks of the env (action space, goal form) before any folder
            # is looked at; building it is cheap, ``prepare`` builds it again on the bank.
            self.spec.make_train(self.cfg, self.train_env, self.eval_params)
        except ConfigError as e:
            raise UserError(str(e)) from None
        self.train_params = self.eval_params
        self._agent = None

    def prepare(self, bank_size: int | None = None):
        """Build the scene bank and the agent (slow part; after all checks)."""
        size = self.cfg.scene_bank if bank_size is None else bank_size
        params = self.eval_params
        bank = None
        if size and hasattr(self.env, "make_bank"):
            bank = self._bank(size, params)
            params = params.replace(bank=bank)
        self.train_params = params
        try:
            self._agent = self.spec.make_train(self.cfg, self.train_env, params)
        except ConfigError as e:
            raise UserError(str(e)) from None
        self.programs = self.bank = None
        if bank is None:
            self.init = self.over_seeds(self._agent.init, once=True)
            self.chunk = self.over_seeds(self._agent.train_chunk)
            return self

        # The bank goes into ``init`` and the chunk as an argument, not as a constant of
        # their programs: XLA copies a closed-over array into each program that reads it,
        # and into its entry of the compilation cache. GDH-DQN on multi-goal 20x30, 2 seeds
        # (32,768 scenes, 4,000 steps; 2-core AMD EPYC): the cache's entries 43 MiB against
        # 1.0 MiB, the process's peak RSS 1,002 MiB against 783 MiB on a warm cache and
        # 1,335-1,344 against 1,187-1,229 MiB on none; its time the same within the
        # machine's spread. The agent is built again in the trace, on the traced bank;
        # building one is cheap (``__init__`` above builds it twice). The same bits: the
        # checkpoint of ``make demo``'s run before and after; test_compile_options.py.
        def on_bank(method):
            def fn(x, b):
                agent = self.spec.make_train(self.cfg, self.train_env, params.replace(bank=b))
                return getattr(agent, method)(x)

            fn.__name__ = method  # the program's name: jit(init), jit(train_chunk)
            return fn

        # Waited for here, as a constant's value was before: the bank's generation stays
        # out of the training's wall clock (``wall_clock_s`` starts after ``init``).
        placed = jax.block_until_ready(shared_placement(bank, self.rc.seeds, self.max_devices))
        #: The jitted programs with the bank as their last argument, and that argument.
        self.programs = (
            self.over_seeds(on_bank("init"), once=True, shared=1),
            self.over_seeds(on_bank("train_chunk"), shared=1),
        )
        self.bank = placed
        self.init = lambda keys: self.programs[0](keys, placed)
        self.chunk = lambda state: self.programs[1](state, placed)
        return self

    def over_seeds(self, fn, once: bool = False, shared: int = 0):
        return over_seeds(fn, self.rc.seeds, self.max_devices, once, shared)

    def restore(self, run_dir: Path):
        """The run's last checkpoint, checked against the shapes of a fresh state, its arrays
        placed over the devices as a fresh state's are. The shapes come from ``eval_shape`` of
        ``init`` (traced, not compiled); the placement makes the restored state the same input
        to the jitted chunk as a fresh one, so that ``--resume`` runs the chunk program the run
        compiled before (found in the compilation cache) instead of compiling another."""
        self.prepare(bank_size=1)  # any bank gives the state's shapes; the smallest
        template = jax.eval_shape(self.init, self.seed_keys())
        try:
            return checkpoint.load(run_dir / "checkpoint.npz", template, self.state_sharding())
        except checkpoint.CheckpointError as e:
            raise UserError(str(e)) from None

    def state_sharding(self):
        """Where ``init`` puts the train state: the seed axis split over ``seed_mesh``'s
        devices, or the default device."""
        mesh = seed_mesh(self.rc.seeds, self.max_devices)
        if mesh is None:
            return jax.sharding.SingleDeviceSharding(jax.devices()[0])
        return jax.sharding.NamedSharding(mesh, PartitionSpec("seeds"))

    def _bank(self, size: int, params):
        """The training scene bank; cached per process, so the cells of a study that share
        an env (one per agent) generate it once."""
        key = (self.rc.env_id, json.dumps(self.rc.env_params, sort_keys=True), size)
        if key not in _BANKS:
            if len(_BANKS) >= 4:
                _BANKS.pop(next(iter(_BANKS)))
            _BANKS[key] = self.env.make_bank(jax.random.PRNGKey(BANK_KEY), size, params)
        return _BANKS[key]

    @property
    def agent(self):
        return self._agent

    def seed_keys(self):
        return jax.vmap(jax.random.PRNGKey)(np.arange(self.rc.seeds))

    def eval_episodes(self, state, episodes: int | None = None) -> dict[str, np.ndarray]:
        """``rollout``'s per-episode arrays of every seed's greedy policy (leading axis the
        seed) on the same fresh scenes."""
        n = self.rc.eval_episodes if episodes is None else episodes
        policy = self.agent.policy()
        key = jax.random.PRNGKey(EVAL_KEY)
        run = lambda p: rollout(self.env, self.eval_params, policy, p, key, n)  # noqa: E731
        fn = self.over_seeds(run, once=True)
        return jax.device_get(fn(state.params))

    def evaluate(self, state, episodes: int | None = None, res=None) -> list[dict[str, float]]:
        """Greedy evaluation of every seed on the same fresh scenes (``res``: the arrays of
        ``eval_episodes`` when already played)."""
        res = self.eval_episodes(state, episodes) if res is None else res
        out = []
        for s in range(self.rc.seeds):
            one = summarize(jax.tree.map(lambda x, s=s: x[s], res))
            out.append({"seed": s, **one})
        return out


def policy_episodes(env, params, policy, policy_params, episodes: int) -> dict[str, np.ndarray]:
    """``rollout``'s per-episode arrays of one policy on the evaluation scenes every agent
    and controller meets."""
    key = jax.random.PRNGKey(EVAL_KEY)
    return jax.device_get(rollout(env, params, policy, policy_params, key, episodes))


def evaluate_policy(env, params, policy, policy_params, episodes: int) -> dict[str, float]:
    """Metrics of one policy on the evaluation scenes every agent and controller meets."""
    return summarize(policy_episodes(env, params, policy, policy_params, episodes))


def mean_metrics(per_seed: list[dict[str, float]]) -> dict[str, float]:
    out = {}
    for k in METRIC_KEYS:
        vals = np.array([p[k] for p in per_seed], np.float64)
        if k == "episodes":
            out[k] = int(vals.sum())
        else:
            finite = vals[np.isfinite(vals)]
            out[k] = float(finite.mean()) if finite.size else float("nan")
    return out


def _metric_rows(chunk: int, m: dict[str, np.ndarray], seeds: int, wall: float):
    rows = []
    for s in range(seeds):
        eps = float(m["episodes"][s])
        div = eps if eps > 0 else float("nan")
        rows.append(
            {
                "chunk": chunk,
                "env_steps": int(m["env_steps"][s]),
                "seed": s,
                "episodes": int(eps),
                "success_rate": float(m["successes"][s]) / div,
                "collision_rate": float(m["collisions"][s]) / div,
                "timeout_rate": float(m["timeouts"][s]) / div,
                "mean_episode_steps": float(m["episode_steps"][s]) / div,
                "loss": float(m["loss"][s]),
                "epsilon": float(m["epsilon"][s]),
                "wall_clock_s": round(wall, 3),
            }
        )
    return rows


def json_safe(obj: Any) -> Any:
    """NaN (e.g. mean steps with no success) becomes null: strict JSON for every reader."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def _read_metrics(path: Path, last_chunk: int) -> list[dict[str, str]] | None:
    """The rows of ``metrics.csv`` for the chunks a checkpoint covers (None: no file);
    ``UserError`` for a file that is not one this driver wrote."""
    if not path.exists():
        return None
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != METRICS_FIELDS:
                raise ValueError(f"its header is not {','.join(METRICS_FIELDS)}")
            rows = []
            for r in reader:
                if None in r or None in r.values():
                    raise ValueError(f"line {reader.line_num} has not {len(METRICS_FIELDS)} fields")
                if int(r["chunk"]) <= last_chunk:
                    rows.append(r)
            return rows
    except (ValueError, TypeError, UnicodeDecodeError, csv.Error) as e:
        raise UserError(f"{path} is not a valid metrics file ({e})") from None


def _write_metrics(path: Path, rows: list[dict[str, str]]) -> None:
    """Rewrite ``metrics.csv`` with ``rows`` (atomically)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=METRICS_FIELDS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _append_curve(curve: dict | None, new: dict) -> dict:
    new = {k: np.asarray(v, np.int32) for k, v in new.items()}  # (seeds, blocks)
    if curve is None:
        return new
    # A run begun by an older rovernav lacks the newer counts (success_steps): it keeps
    # the counts it has for all its blocks rather than a column that starts halfway.
    return {k: np.concatenate([curve[k], new[k]], axis=1) for k in new if k in curve}


def _save_curve(path: Path, curve: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **curve)
    os.replace(tmp, path)


def _load_curve(path: Path, blocks: int | None) -> dict | None:
    """Per-block episode counts of the chunks a checkpoint covers (``blocks`` columns;
    None: all of them)."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            curve = {k: z[k][:, :blocks] for k in z.files}
    except (OSError, ValueError, KeyError, IndexError, EOFError, zipfile.BadZipFile) as e:
        raise UserError(f"{path} is not a valid training curve ({e})") from None
    return curve


#: Fields of ``config.json`` and the type each must have.
RUN_CONFIG_TYPES = {
    "env_id": str,
    "agent": str,
    "seeds": int,
    "agent_config": dict,
    "env_params": dict,
    "eval_episodes": int,
}


def read_run_config(run_dir: Path, missing: str) -> RunConfig:
    """The ``RunConfig`` saved in ``run_dir/config.json``; ``UserError`` (with ``missing``
    as the message when there is no such file) for a file that is not one."""
    path = run_dir / "config.json"
    if not path.exists():
        raise UserError(missing)
    try:
        saved = json.loads(path.read_text())
    except ValueError as e:
        raise UserError(f"{path} is not a valid run config (not JSON: {e})") from None
    if not isinstance(saved, dict):
        raise UserError(f"{path} is not a valid run config (not a JSON object)")
    for key, kind in RUN_CONFIG_TYPES.items():
        if key in saved and (not isinstance(saved[key], kind) or isinstance(saved[key], bool)):
            raise UserError(f"{path} is not a valid run config ({key!r} is not {kind.__name__})")
    for key in ("reward", "reward_sha256"):
        if saved.get(key) is not None and not isinstance(saved[key], str):
            raise UserError(f"{path} is not a valid run config ({key!r} is not str)")
    try:
        return RunConfig(**saved)
    except TypeError as e:  # a missing or unknown field
        raise UserError(f"{path} is not a valid run config ({e})") from None


def load_curve_counts(run_dir: Path) -> dict[str, np.ndarray]:
    """A run's per-block episode counts (``curve.npz``: episodes, successes, collisions,
    timeouts; each ``(seeds, blocks)``), every block it has trained so far."""
    path = run_dir / "curve.npz"
    if not path.exists():
        raise UserError(f"{run_dir} has no training curve yet (no chunk has finished)")
    curve = _load_curve(path, None)
    keys = ("episodes", "successes", "collisions", "timeouts")
    if any(k not in curve for k in keys) or len({curve[k].shape for k in keys}) != 1:
        raise UserError(
            f"{path} is not a valid training curve (needs {', '.join(keys)}, of one shape)"
        )
    if curve["episodes"].ndim != 2:
        raise UserError(f"{path} is not a valid training curve (not seeds x blocks)")
    return curve


def load_run(run_dir: str | Path) -> tuple[Run, Any, dict]:
    """Rebuild a run from its folder and restore its last checkpoint."""
    run_dir = Path(run_dir)
    rc = read_run_config(run_dir, f"{run_dir} is not a rovernav run (no config.json)")
    run = Run(rc, reward=False)
    state, meta = run.restore(run_dir)
    return run, state, meta


def _check_same_reward(saved: RunConfig) -> None:
    """On ``--resume``, the run's reward function file must be the one it started with."""
    if saved.reward is None or saved.reward_sha256 is None:
        return
    from rovernav.envs.reward import RewardSpecError, sha256, source_path

    try:
        path = source_path(saved.reward)
    except RewardSpecError:  # its module no longer imports
        path = None
    if path is None or not path.is_file():
        raise UserError(
            f"--resume: the run's reward function file {path or saved.reward} is missing (a "
            "copy is the run's reward.py); restore it, or start a new run in another --out"
        )
    if sha256(path) != saved.reward_sha256:
        raise UserError(
            f"--resume: the run's reward function file {path} has changed since the run "
            "started (a copy is the run's reward.py); restore it, or start a new run in "
            "another --out"
        )


def _check_same_env_params(rc: RunConfig, saved: RunConfig, have) -> None:
    """On ``--resume``, an env parameter given again must equal the run's saved one (the
    given ones applied over the saved ones, so that settings valid only together pass)."""
    if not rc.env_params:
        return
    _, given = build_env(saved.env_id, {**saved.env_params, **rc.env_params})
    for key in rc.env_params:
        a, b = getattr(given, key), getattr(have, key)
        if not np.array_equal(np.asarray(a), np.asarray(b)):
            raise UserError(f"--resume: {key}={a!r} conflicts with the run's saved {key}={b!r}")


def _check_empty(out: Path) -> None:
    if out.exists() and any(out.iterdir()):
        raise UserError(
            f"output folder {out} is not empty; pass --resume to continue its run "
            "or choose another --out"
        )


def train(
    rc: RunConfig,
    out_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    max_chunks: int | None = None,
) -> dict[str, Any]:
    """Train (or resume) into ``out_dir``; returns the summary. ``max_chunks`` stops early
    after that many chunks in this call (for tests of ``resume``). One process at a time
    writes a run folder (``rovernav._folder_lock``): a second is refused."""
    from rovernav._folder_lock import FolderLock

    with FolderLock("training into it") as lock:
        return _train(rc, Path(out_dir), resume, progress, max_chunks, lock)


def _train(rc: RunConfig, out: Path, resume, progress, max_chunks, lock) -> dict[str, Any]:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    start_chunk = 0
    if rc.reward is not None:
        from rovernav.envs.reward import RewardSpecError, canonical

        try:
            rc.reward = canonical(rc.reward)
        except RewardSpecError as e:
            raise UserError(str(e)) from None
    if resume:
        if out.is_dir():
            lock.acquire(out)  # before anything of the run is read
        saved = read_run_config(out, f"--resume: {out} holds no run to resume (no config.json)")
        for name, given, have in [
            ("env", rc.env_id, saved.env_id),
            ("agent", rc.agent, saved.agent),
            ("seeds", rc.seeds, saved.seeds),
            ("episodes", rc.eval_episodes, saved.eval_episodes),
            ("reward", rc.reward, saved.reward),
        ]:
            if given is not None and given != have:  # None: not given, the saved one
                raise UserError(f"--resume: the run in {out} has {name} {have!r}, not {given!r}")
        _check_same_reward(saved)
        run = Run(saved)
        _check_same_env_params(rc, saved, run.eval_params)
        if rc.agent_config:
            import dataclasses

            try:
                given = config_from_dict(run.spec.config_cls, rc.agent_config, run.cfg)
            except ConfigError as e:
                raise UserError(str(e)) from None
            for f in dataclasses.fields(given):
                if getattr(given, f.name) != getattr(run.cfg, f.name):
                    raise UserError(
                        f"--resume: {f.name}={getattr(given, f.name)!r} conflicts with the "
                        f"run's saved {f.name}={getattr(run.cfg, f.name)!r}"
                    )
        rc = saved
        started = (out / "checkpoint.npz").exists()
        if started:
            state, meta = run.restore(out)
            start_chunk = int(meta["chunk"]) + 1
            elapsed0 = float(meta.get("wall_clock_s", 0.0))
        run.prepare()
        if not started:  # killed before its first checkpoint: nothing trained, start over
            state, elapsed0 = run.init(run.seed_keys()), 0.0
    else:
        run = Run(rc)  # validates env, agent and config before the folder is looked at
        if out.is_dir():
            lock.acquire(out)
        _check_empty(out)
        # Config is now fully validated; only now write anything.
        rc.agent_config = config_to_json(run.cfg)
        reward_file = None  # the reward function's source file, kept with the run
        if rc.reward is not None:
            from rovernav.envs.reward import sha256, source_path

            reward_file = source_path(rc.reward)  # loaded by Run: it exists
            rc.reward_sha256 = sha256(reward_file) if reward_file else None
        run.prepare()
        out.mkdir(parents=True, exist_ok=True)
        if not lock.held:  # a new folder: lock it, and look again (another run may be here)
            lock.acquire(out)
            _check_empty(out)
        _write_json(out / "config.json", rc.to_json())
        if reward_file is not None:
            shutil.copyfile(reward_file, out / "reward.py")
        state = run.init(run.seed_keys())
        elapsed0 = 0.0

    cfg = run.cfg
    n_chunks = cfg.num_chunks
    metrics_path = out / "metrics.csv"
    curve_path = out / "curve.npz"
    # Every file of a resumed run is read and checked before any of them is written.
    kept = _read_metrics(metrics_path, start_chunk - 1) if resume else None
    curve = _load_curve(curve_path, start_chunk * cfg.blocks_per_chunk) if start_chunk else None
    want = (rc.seeds, start_chunk * cfg.blocks_per_chunk)
    if curve is not None and any(v.shape != want for v in curve.values()):
        shapes = sorted({v.shape for v in curve.values()})
        raise UserError(
            f"{curve_path} is not this run's training curve (shapes {shapes}, not {want})"
        )
    if kept is not None:
        _write_metrics(metrics_path, kept)  # drop rows of chunks the checkpoint lacks
    if not metrics_path.exists():
        with open(metrics_path, "w", newline="") as f:
            csv.DictWriter(f, fieldnames=METRICS_FIELDS).writeheader()

    t0 = time.perf_counter()
    stop = n_chunks if max_chunks is None else min(n_chunks, start_chunk + max_chunks)
    # Into a log file (a cluster job, `> log 2>&1`) a bar is drawn once, at the end, cut to
    # 80 columns; there each chunk gets one whole line instead.
    log_lines = progress and not console.is_terminal
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} chunks"),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=console,
        disable=not progress or log_lines,
        transient=False,
    ) as bar:
        task = bar.add_task(
            f"{rc.agent} on {rc.env_id}", total=n_chunks, completed=start_chunk, info=""
        )
        for c in range(start_chunk, stop):
            state, m = run.chunk(state)
            m = jax.device_get(m)
            wall = elapsed0 + time.perf_counter() - t0
            rows = _metric_rows(c, m, rc.seeds, wall)
            with open(metrics_path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=METRICS_FIELDS).writerows(rows)
            if "curve" in m:
                curve = _append_curve(curve, m["curve"])
                _save_curve(curve_path, curve)
            checkpoint.save(out / "checkpoint.npz", state, {"chunk": c, "wall_clock_s": wall})
            rates = [r["success_rate"] for r in rows if np.isfinite(r["success_rate"])]
            sr = np.mean(rates) if rates else float("nan")  # nan: no episode ended
            bar.update(task, advance=1, info=f"train success {sr:.2f}")
            if log_lines:
                print(
                    f"{rc.agent} on {rc.env_id}: chunk {c + 1}/{n_chunks}, "
                    f"train success {sr:.2f}, {wall:.1f} s",
                    file=sys.stderr,
                    flush=True,
                )
    wall = elapsed0 + time.perf_counter() - t0
    if stop < n_chunks:
        return {"stopped_at_chunk": stop - 1, "wall_clock_s": wall}
    res = run.eval_episodes(state)
    per_seed = run.evaluate(state, res=res)
    summary = {
        "env_id": rc.env_id,
        "agent": rc.agent,
        "env_steps_per_seed": int(cfg.num_chunks * cfg.blocks_per_chunk * cfg.steps_per_block),
        "per_seed": per_seed,
        "mean": mean_metrics(per_seed),
        "wall_clock_s": wall,
    }
    if np.isfinite(np.asarray(res["shortest"], np.float64)).all():  # the Mars worlds
        summary["by_path_length"] = by_path_length(res, PATH_BIN)
    save_eval_episodes(out / EVAL_FILE, res)
    _write_json(out / "summary.json", summary)  # last: the run is finished
    return summary


#: The final evaluation's per-episode arrays in a run folder (``save_eval_episodes``).
EVAL_FILE = "eval_episodes.npz"
#: The arrays it keeps, each ``(seeds, episodes)``.
EVAL_KEYS = ("success", "collision", "timeout", "steps", "shortest")


def save_eval_episodes(path: Path, res: dict[str, Any]) -> None:
    """The final greedy evaluation episode by episode (``Run.eval_episodes``: every seed on
    the same scenes), so that a study can compare two agents scene by scene
    (``evaluation.compare``) without playing them again. Plain arrays, no pickle."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{k: np.asarray(res[k]) for k in EVAL_KEYS})
    os.replace(tmp, path)


def load_eval_episodes(path: Path) -> dict[str, np.ndarray] | None:
    """``save_eval_episodes``'s arrays, or None where the file is missing (runs finished
    before it was written) or is not such a file."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in EVAL_KEYS}
    except (OSError, ValueError, KeyError, EOFError):
        return None
    shapes = {v.shape for v in out.values()}
    return out if len(shapes) == 1 and len(next(iter(shapes))) == 2 else None
