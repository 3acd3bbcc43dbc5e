"""The resumable cell runner behind every ``rovernav reproduce`` study.

A study is a list of independent *cells* (one env, one agent, N seeds). Each cell is an
ordinary training run (``agents/common/driver.py``) in ``OUT/cells/<cell>/``; a cell is
finished when its ``summary.json`` exists. A killed reproduction restarts at the first
unfinished cell: finished cells are reused, and an unfinished in-process cell resumes from
its last checkpoint.

Cells run in this process one after another; with ``jobs`` > 1, that many at a time in
worker processes of this machine, each in its own folder as in this process; or, with
``ray_address``, as Ray tasks (a local Ray instance for ``"local"``, a cluster otherwise).
A Ray task trains in a scratch folder on its worker and returns the cell's result files
(its checkpoint among them: the position study's test runs load the trained policies),
which this process writes into ``OUT/cells``; so Ray's workers need no shared filesystem,
and a cell interrupted on one is run again from its start.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import jax

from rovernav._compile import MIN_COMPILE_TIME, apply_cache_settings, cache_settings
from rovernav._folder_lock import FolderLock
from rovernav.agents.common.driver import RunConfig, UserError, train

#: Files of a finished cell that a Ray task sends back (the checkpoint is large, 170 MB for
#: a 4-seed Khepera cell, but the position study's test runs need its trained policies).
RESULT_FILES = (
    "config.json",
    "metrics.csv",
    "curve.npz",
    "checkpoint.npz",  # the trained policies: the position study's test runs load them
    "summary.json",
    "eval_episodes.npz",  # the final evaluation scene by scene: the report's paired differences
    "cell_wall.json",
)


@dataclass(frozen=True)
class Cell:
    table: str  # which table of the study the cell belongs to
    env_id: str  # registered env id
    agent: str  # agent name
    seeds: int  # seeds, trained together
    agent_config: dict[str, Any] = field(default_factory=dict)  # config overrides
    eval_episodes: int = 1000  # fresh scenes of the final greedy evaluation
    env_params: dict[str, Any] = field(default_factory=dict)  # env parameter overrides

    @property
    def name(self) -> str:
        env = self.env_id.split("/")[-1]
        return f"{self.table}__{env}__{self.agent}"

    def run_config(self) -> RunConfig:
        return RunConfig(
            env_id=self.env_id,
            agent=self.agent,
            seeds=self.seeds,
            agent_config=dict(self.agent_config),
            env_params=dict(self.env_params),
            eval_episodes=self.eval_episodes,
        )


def cell_done(out: Path, cell: Cell) -> bool:
    return (out / "cells" / cell.name / "summary.json").exists()


def _check_summary(cell_dir: Path) -> None:
    """A finished cell's ``summary.json`` must be one the driver wrote: the study reads it
    (reusing the cell) and would otherwise fail after training the other cells."""
    path = cell_dir / "summary.json"
    if not path.exists():
        return
    try:
        summary = json.loads(path.read_text())
        ok = isinstance(summary, dict) and isinstance(summary.get("per_seed"), list)
    except (ValueError, UnicodeDecodeError):
        ok = False
    if not ok:
        raise UserError(
            f"{path} is not a run summary; delete the folder {cell_dir} to train that cell again"
        )


def _as_json(value: Any) -> Any:
    return json.loads(json.dumps(value))


def check_cells(out: Path, cells: list[Cell]) -> None:
    """Refuse a folder whose cells were trained with other settings than these cells'
    (say, by an older rovernav with another budget): reusing them would mix budgets in
    one table, rerunning them would discard finished work. Checked before anything runs."""
    for c in cells:
        path = out / "cells" / c.name / "config.json"
        if not path.exists():
            continue
        try:
            have = json.loads(path.read_text())
        except ValueError:
            raise UserError(f"{path} is not valid JSON; choose another --out") from None
        if not isinstance(have, dict):
            raise UserError(f"{path} is not a run config (not a JSON object); choose another --out")
        _check_summary(out / "cells" / c.name)
        want = _as_json(c.run_config().to_json())
        saved_agent = have.get("agent_config", {})
        diff = sorted(k for k, v in want["agent_config"].items() if saved_agent.get(k) != v)
        top = ("env_id", "agent", "seeds", "eval_episodes", "env_params")
        diff += sorted(k for k in top if have.get(k) != want[k])
        if diff:
            raise UserError(
                f"cell {c.name} in {out} was trained with other settings ({', '.join(diff)}); "
                "choose another --out"
            )


def check_output(out: Path, settings: dict[str, Any]) -> None:
    """Refuse an output folder that holds something else (before anything is written)."""
    marker = out / "study.json"
    if marker.exists():
        try:
            have = json.loads(marker.read_text())
        except ValueError:
            raise UserError(f"{marker} is not valid JSON; choose another --out") from None
        if have != settings:
            diff = sorted(k for k in set(have) | set(settings) if have.get(k) != settings.get(k))
            raise UserError(
                f"{out} holds a reproduction with other settings ({', '.join(diff)}); "
                "choose another --out or repeat the same options to resume it"
            )
    elif out.exists() and any(out.iterdir()):
        raise UserError(f"output folder {out} is not empty and holds no reproduction")


def check_ray_address(address: str) -> None:
    """A quick TCP check so that an unreachable cluster fails in seconds, in one line."""
    if address in ("local", "auto"):
        return
    host_port = address.split("://")[-1]
    host, _, port = host_port.rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--ray: {address!r} is not HOST:PORT (or 'local')")
    try:
        with socket.create_connection((host, int(port)), timeout=3.0):
            pass
    except OSError as e:
        raise UserError(f"--ray: cannot reach a Ray cluster at {address} ({e})") from None
    if not address.startswith("ray://"):  # Ray Client's server is not the GCS: no probe
        _probe_gcs(address, f"{host}:{port}")


#: A gRPC method of Ray's GCS (the head node's control service) that ``ray.init`` itself
#: calls first; any answer from that service, even "unauthenticated", means a Ray head.
GCS_PROBE = "/ray.rpc.NodeInfoGcsService/GetClusterId"


def _probe_gcs(address: str, target: str, timeout: float = 5.0) -> None:
    """Refuse an address that accepts TCP but is not a Ray head (an HTTP server, a proxy):
    ``ray.init`` would wait there for minutes, printing warnings, before it gave up."""
    try:
        import grpc  # installed with ray
    except ImportError:
        return
    channel = grpc.insecure_channel(target)
    try:
        channel.unary_unary(GCS_PROBE)(b"", timeout=timeout)
    except grpc.RpcError as e:
        code = e.code()
        if code in (
            grpc.StatusCode.UNAVAILABLE,
            grpc.StatusCode.UNIMPLEMENTED,
            grpc.StatusCode.DEADLINE_EXCEEDED,
        ):
            raise UserError(
                f"--ray: {address} answers, but not as a Ray cluster's head ({code.name})"
            ) from None
    finally:
        channel.close()


@contextlib.contextmanager
def ray_session(address: str | None):
    """Ray started (``"local"``) or joined (HOST:PORT) for the ``with`` body and shut down
    after; nothing for ``None``. Every failure to get there is a ``UserError``, raised
    before the body runs, so a study writes nothing into its folder when Ray is not there."""
    if address is None:
        yield
        return
    check_ray_address(address)
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs the ray package (pip install ray)") from None
    try:
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise UserError(f"--ray: cannot start or join Ray at {address} ({e})") from None
    try:
        yield
    finally:
        ray.shutdown()


def _train_cell_files(cell_dict: dict[str, Any]) -> dict[str, bytes]:
    """Train one cell in a scratch folder; its result files as bytes (the Ray task)."""
    cell = Cell(**cell_dict)
    with tempfile.TemporaryDirectory(prefix="rovernav-cell-") as tmp:
        run_dir = Path(tmp) / "run"
        t0 = time.perf_counter()
        train(cell.run_config(), run_dir, progress=False)
        _write_wall(run_dir, time.perf_counter() - t0)
        return {name: (run_dir / name).read_bytes() for name in RESULT_FILES}


def _write_wall(run_dir: Path, seconds: float) -> None:
    """Whole-cell wall-clock (scene bank, compile, training, evaluation), beside the
    training-loop time that ``summary.json`` holds."""
    (run_dir / "cell_wall.json").write_text(json.dumps({"wall_clock_s": seconds}) + "\n")


def cell_wall(run_dir: Path) -> float:
    """Seconds the cell took (this attempt), or its training loop's if not recorded."""
    p = run_dir / "cell_wall.json"
    if p.exists():
        return float(json.loads(p.read_text())["wall_clock_s"])
    return float(json.loads((run_dir / "summary.json").read_text())["wall_clock_s"])


def _write_cell_files(out: Path, cell: Cell, files: dict[str, bytes]) -> None:
    """Put a cell's files in place; ``summary.json`` last, so a cell is whole or absent."""
    final = out / "cells" / cell.name
    tmp = out / "cells" / (cell.name + ".incoming")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, data in files.items():
        (tmp / name).write_bytes(data)
    if final.exists():
        shutil.rmtree(final)  # an unfinished attempt of the same cell
    os.replace(tmp, final)


def run_cells(
    cells: list[Cell],
    out: Path,
    ray_address: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    jobs: int = 1,
) -> dict[str, float]:
    """Run every unfinished cell; returns the wall-clock of the cells run now. ``jobs`` > 1
    (without Ray): that many cells at a time, each in a worker process of this machine."""
    check_cells(out, cells)
    todo = [c for c in cells if not cell_done(out, c)]
    for c in cells:
        if c not in todo:
            log(f"  reuse   {c.name} (finished earlier)")
    walls: dict[str, float] = {}
    if not todo:
        return walls
    if ray_address is not None:
        return _run_cells_ray(todo, out, ray_address, log)
    with _shared_compilation_cache():
        if jobs > 1 and len(todo) > 1:
            _run_in_workers(todo, out, min(jobs, len(todo)), log, walls)
        else:
            _run_in_process(todo, out, progress, log, walls)
    return walls


def _worker_init(settings: dict[str, Any]) -> None:
    """A worker process shares this process's compilation cache (the study's temporary one,
    ``_shared_compilation_cache``, or the command's, ``_compile.use_compilation_cache``)."""
    apply_cache_settings(settings)


def _run_in_workers(todo: list[Cell], out: Path, jobs: int, log, walls) -> None:
    """The cells ``jobs`` at a time in worker processes (``spawn``: a fresh JAX each), each
    trained in its own folder as in this process (``_train_cell_in_place``: resumed from its
    checkpoint, ``summary.json`` written last). Compiling is single-threaded, so short cells
    (``--quick``) gain from the second core; a worker's arithmetic is this process's, so the
    results are the same."""
    import concurrent.futures as cf
    import multiprocessing as mp

    cache = cache_settings()
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(jobs, ctx, _worker_init, (cache,)) as pool:
        futures = {pool.submit(_train_cell_in_place, asdict(c), str(out)): c for c in todo}
        log(f"  {len(todo)} cells, {jobs} at a time in worker processes")
        for n, f in enumerate(cf.as_completed(futures), 1):
            c = futures[f]
            try:
                walls[c.name] = f.result()
            except Exception as e:  # noqa: BLE001 - a failed cell: report it in one line
                for other in futures:
                    other.cancel()
                msg = str(e).splitlines()[0] if str(e) else type(e).__name__
                raise UserError(f"cell {c.name} failed in a worker process: {msg}") from None
            log(f"  done    {c.name} ({n}/{len(todo)}, {walls[c.name]:.0f} s)")


def train_study(
    name: str,
    make_cells: Callable[[int, bool], list[Cell]],
    out: Path,
    seeds: int | None,
    quick: bool,
    ray_address: str | None,
    progress: bool = True,
    jobs: int | None = None,
) -> tuple[dict[str, Any], list[Cell], dict[str, float], float]:
    """The training half of ``rovernav reproduce STUDY``, the same for every study.

    Seeds per cell default to 10 (2 with ``quick``); every check (seeds, jobs, the folder's
    settings and cells, the Ray address) runs before anything is written; ``study.json``
    marks the folder as this reproduction; then the unfinished cells run (``run_cells``).
    ``jobs`` cells run at a time, each in a worker process; by default one per usable core
    with ``quick`` (its short cells are mostly compiling, one core each) and 1 otherwise
    (a full cell's training already uses every core: its seeds are split over them).
    Returns ``(settings, cells, wall-clock of the cells run now, start time)``."""
    n = seeds if seeds is not None else (2 if quick else 10)
    if n < 1:
        raise UserError(f"--seeds must be >= 1, got {n}")
    if jobs is not None and jobs < 1:
        raise UserError(f"--jobs must be >= 1, got {jobs}")
    if jobs is not None and jobs > 1 and ray_address is not None:
        raise UserError("--jobs runs cells in processes of this machine; with --ray, Ray does")
    if jobs is None:
        from rovernav._devices import usable_cpus

        jobs = usable_cpus() if quick else 1
    settings = {"study": name, "quick": quick, "seeds": n}
    # One process trains a study's cells at a time (its report is rewritten from them).
    with FolderLock("reproducing a study in it") as lock:
        if out.is_dir():
            lock.acquire(out)
        check_output(out, settings)
        cell_list = make_cells(n, quick)
        check_cells(out, cell_list)
        t0 = time.perf_counter()
        with ray_session(ray_address):  # Ray up (or refused) before the folder is written
            out.mkdir(parents=True, exist_ok=True)
            if not lock.held:  # a new folder: lock it, and look again under the lock
                lock.acquire(out)
                check_output(out, settings)
            if not (out / "study.json").exists():
                (out / "study.json").write_text(json.dumps(settings) + "\n")
            ran = run_cells(cell_list, out, ray_address, progress=progress, jobs=jobs)
    return settings, cell_list, ran, t0


@contextlib.contextmanager
def _shared_compilation_cache():
    """Cells of one study compile several identical programs (the scene generator and the
    test scenes of a scene size are the same for every agent); JAX's persistent compilation
    cache in a temporary folder lets the later cells load them instead of compiling again.
    Left alone where the user has set a cache folder of their own.

    JAX opens its cache once, at the first compile, and keeps it open whatever the config
    says later: without ``reset_cache`` on the way out, every compile after the study's
    cells (the test runs, another study in the same process) warned that it could not write
    into the deleted folder, and on the way in a cache already checked (and found off)
    would not be opened at all.

    The temporary cache keeps every program, not only those over JAX's default 1 s of
    compiling: the cells' small programs (evaluation, the test runs' rollouts, eager code's
    primitives) are the same too, and loading one costs milliseconds."""
    from jax.experimental.compilation_cache import compilation_cache

    if jax.config.jax_compilation_cache_dir:
        yield
        return
    min_s = getattr(jax.config, MIN_COMPILE_TIME)
    with tempfile.TemporaryDirectory(prefix="rovernav-xla-") as tmp:
        jax.config.update("jax_compilation_cache_dir", tmp)
        jax.config.update(MIN_COMPILE_TIME, 0.0)
        compilation_cache.reset_cache()
        try:
            yield
        finally:
            jax.config.update("jax_compilation_cache_dir", None)
            jax.config.update(MIN_COMPILE_TIME, min_s)
            compilation_cache.reset_cache()


def _run_in_process(todo, out, progress, log, walls) -> None:
    for i, c in enumerate(todo):
        resume = (out / "cells" / c.name / "checkpoint.npz").exists()
        log(f"  [{i + 1}/{len(todo)}] {c.name}{' (resume)' if resume else ''}")
        walls[c.name] = _train_cell_in_place(asdict(c), str(out), progress)


def _train_cell_in_place(cell_dict: dict[str, Any], out: str, progress: bool = False) -> float:
    """Train one cell in its folder of ``out``, resuming from its checkpoint if it has one;
    its wall-clock (also written beside it). In this process, or in a worker's."""
    cell = Cell(**cell_dict)
    cell_dir = Path(out) / "cells" / cell.name
    resume = (cell_dir / "checkpoint.npz").exists()
    t0 = time.perf_counter()
    if cell_dir.exists() and not resume:
        shutil.rmtree(cell_dir)  # started but no checkpoint yet: nothing to keep
    train(cell.run_config(), cell_dir, resume=resume, progress=progress)
    wall = time.perf_counter() - t0
    _write_wall(cell_dir, wall)
    return wall


def _run_cells_ray(todo: list[Cell], out: Path, address: str, log) -> dict[str, float]:
    """The cells as Ray tasks, in the caller's ``ray_session`` or in one of their own."""
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs the ray package (pip install ray)") from None
    own = contextlib.nullcontext() if ray.is_initialized() else ray_session(address)
    walls: dict[str, float] = {}
    with own:
        task = ray.remote(num_cpus=1, max_retries=1)(_train_cell_files)
        t0 = time.perf_counter()
        refs = {task.remote(asdict(c)): c for c in todo}
        log(f"  {len(refs)} cells sent to Ray at {address}")
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            c = refs[ready[0]]
            try:
                files = ray.get(ready[0])
            except Exception as e:  # a failed task: keep the others, report this one
                raise UserError(f"cell {c.name} failed on Ray: {str(e).splitlines()[0]}") from None
            _write_cell_files(out, c, files)
            walls[c.name] = time.perf_counter() - t0
            log(f"  done    {c.name} ({len(todo) - len(pending)}/{len(todo)})")
    return walls
