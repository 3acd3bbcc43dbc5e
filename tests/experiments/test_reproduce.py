"""The study runner: resumable cells, Ray equals in-process, the report's files."""

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rovernav.agents.common.driver import EVAL_FILE, load_eval_episodes
from rovernav.experiments.runner import Cell, run_cells

TINY = {
    "total_steps": 2000,
    "chunk_steps": 1000,
    "scene_bank": 64,
    "hidden": [16],
    "learning_starts": 200,
    "buffer_size": 2000,
}
CELLS = [
    Cell("single", "rovernav/Mars-10x10-v0", "dqn-her", 2, TINY, eval_episodes=40),
    Cell("multi", "rovernav/Mars-10x10-MultiGoal-v0", "gdh-dqn", 2, TINY, eval_episodes=40),
]


def results(out, cell):
    d = out / "cells" / cell.name
    summary = json.loads((d / "summary.json").read_text())
    with np.load(d / "curve.npz") as z:
        curve = {k: z[k] for k in z.files}
    return summary["per_seed"], curve


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("inproc")
    run_cells(CELLS, out, progress=False, log=lambda s: None)
    return out


def assert_same_cells(a_dir, b_dir, also: str):
    """Every cell of ``b_dir`` has ``a_dir``'s per-seed summaries, curves and evaluation
    episodes, and ``also``."""
    for c in CELLS:
        a, ca = results(a_dir, c)
        b, cb = results(b_dir, c)
        assert a == b
        for k in ca:
            np.testing.assert_array_equal(ca[k], cb[k])
        ea, eb = (load_eval_episodes(d / "cells" / c.name / EVAL_FILE) for d in (a_dir, b_dir))
        assert ea is not None and sorted(ea) == sorted(eb)
        for k in ea:
            np.testing.assert_array_equal(ea[k], eb[k])
        assert (b_dir / "cells" / c.name / also).exists()


def test_ray_matches_in_process(in_process, tmp_path):
    pytest.importorskip("ray")
    run_cells(CELLS, tmp_path, ray_address="local", log=lambda s: None)
    # The trained policies come back too (the position study's test runs load them).
    assert_same_cells(in_process, tmp_path, also="checkpoint.npz")


def test_worker_processes_match_in_process(in_process, tmp_path):
    logs = []
    walls = run_cells(CELLS, tmp_path, log=logs.append, jobs=2)
    assert sorted(walls) == sorted(c.name for c in CELLS) and min(walls.values()) > 0
    assert any("2 at a time in worker processes" in line for line in logs)
    assert_same_cells(in_process, tmp_path, also="cell_wall.json")


def test_finished_cells_are_reused_and_unfinished_rerun(in_process, tmp_path):
    import shutil

    out = tmp_path / "study"
    shutil.copytree(in_process, out)
    first = out / "cells" / CELLS[0].name / "summary.json"
    stamp = first.stat().st_mtime_ns
    # The second cell "was killed": no summary, only what a run leaves before its end.
    (out / "cells" / CELLS[1].name / "summary.json").unlink()
    logs = []
    walls = run_cells(CELLS, out, progress=False, log=logs.append)
    assert list(walls) == [CELLS[1].name]
    assert first.stat().st_mtime_ns == stamp
    assert any("reuse" in line and CELLS[0].name in line for line in logs)
    assert results(out, CELLS[1])[0] == results(in_process, CELLS[1])[0]


def test_cells_trained_with_other_settings_are_refused_untouched(in_process, tmp_path):
    import shutil

    from rovernav.agents.common.driver import UserError

    out = tmp_path / "study"
    shutil.copytree(in_process, out)
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    # The same study after an upgrade that changed the budget of one cell.
    changed = [CELLS[0], dataclasses.replace(CELLS[1], agent_config={**TINY, "hidden": [32]})]
    with pytest.raises(UserError, match=f"cell {CELLS[1].name} .* other settings \\(hidden\\)"):
        run_cells(changed, out, progress=False, log=lambda s: None)
    after = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert before == after
    # Or the world of one cell (its env parameters).
    changed = [dataclasses.replace(CELLS[0], env_params={"density": 0.3}), CELLS[1]]
    with pytest.raises(UserError, match=f"cell {CELLS[0].name} .* other settings \\(env_params\\)"):
        run_cells(changed, out, progress=False, log=lambda s: None)
    assert before == {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    # The unchanged cells pass the check: nothing to run.
    assert run_cells(CELLS, out, progress=False, log=lambda s: None) == {}


@pytest.mark.parametrize(
    "args, needle, as_command",
    [
        (["reproduce", "no-such-study"], "unknown study 'no-such-study'", False),
        (["reproduce", "gdh-dqn", "--seeds", "0"], "--seeds must be >= 1", False),
        (["reproduce", "gdh-dqn", "--quick", "--jobs", "0"], "--jobs must be >= 1", False),
        (["reproduce", "gdh-dqn", "--quick", "--jobs", "2", "--ray"], "--ray, Ray does", False),
        # Ray's client in a process of its own, as the user meets it (and not in this one).
        (["reproduce", "gdh-dqn", "--quick", "--ray", "127.0.0.1:1"], "cannot reach a Ray", True),
        (["reproduce", "gdh-dqn", "--quick", "--ray", "nonsense"], "is not HOST:PORT", True),
    ],
)
def test_bad_input_one_line_exit_2(cli, cli_main, tmp_path, args, needle, as_command):
    out = tmp_path / "out"
    if as_command:
        r = cli(*args, "--out", out)
        code, err = r.returncode, r.stderr
    else:
        code, _, err = cli_main(*args, "--out", out)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rovernav: error:") and needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_partly_finished_folder_keeps_its_cells(cli, in_process, tmp_path):
    import shutil

    out = tmp_path / "study"
    shutil.copytree(in_process, out)
    (out / "study.json").write_text(json.dumps({"study": "gdh-dqn", "quick": True, "seeds": 2}))
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    # Other settings than the folder's: refused; unreachable Ray: refused; nothing changes.
    for args in (["--seeds", "3"], ["--seeds", "2", "--ray", "127.0.0.1:1"]):
        r = cli("reproduce", "gdh-dqn", "--quick", "--out", out, *args)
        assert r.returncode == 2 and r.stderr.startswith("rovernav: error:"), r.stderr
    after = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert before == after


def test_a_study_folder_has_one_writer_at_a_time(cli_main, in_process, tmp_path):
    import shutil

    from rovernav._folder_lock import FolderLock

    out = tmp_path / "study"
    shutil.copytree(in_process, out)
    (out / "study.json").write_text(json.dumps({"study": "gdh-dqn", "quick": True, "seeds": 2}))
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    with FolderLock() as held:
        held.acquire(out)  # as a `reproduce` running in it would
        code, _, err = cli_main("reproduce", "gdh-dqn", "--quick", "--out", out)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert "is in use: another rovernav process is reproducing a study in it" in lines[0]
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before


def test_results_csv_long_form(tmp_path):
    from rovernav.experiments import gdh_dqn

    cells = [Cell("single-goal", "rovernav/Mars-10x10-v0", "dqn-her", 2, TINY, eval_episodes=40)]
    run_cells(cells, tmp_path, progress=False, log=lambda s: None)
    rows, panels, walls = gdh_dqn.collect(tmp_path, cells)
    from rovernav.experiments import report

    report.write_results_csv(tmp_path / "results.csv", rows)
    with open(tmp_path / "results.csv") as f:
        got = list(csv.DictReader(f))
    assert list(got[0]) == ["table", "env", "agent", "metric", "seed", "value"]
    metrics = {r["metric"] for r in got}
    assert {"highest", "average", "greedy_success", "greedy_spl", "wall_clock_s"} <= metrics
    assert {r["seed"] for r in got if r["metric"] == "highest"} == {"0", "1"}
    text = gdh_dqn.write_report(tmp_path, {"quick": True}, cells, rows, panels, walls, 1.0)
    assert "single-goal" in text and (tmp_path / "curves-single-goal.png").exists()
    assert "**Quick run**" in text  # a quick run says it proves nothing
    # The by-path-length table: its cells' episodes add up to 2 seeds x 40 scenes.
    section = text.split("## Greedy success by the shortest path's length")[1].split("## ")[0]
    row = next(line for line in section.splitlines() if line.startswith("| DQN-HER |"))
    assert sum(int(c.split("(")[1].rstrip(") ")) for c in row.split("|")[2:-1] if "(" in c) == 80


def test_path_length_tables_by_hand(tmp_path):
    from rovernav.experiments import gdh_dqn

    def cell(agent, bins):
        c = Cell("single-goal", "rovernav/Mars-10x10-v0", agent, 2, TINY)
        d = tmp_path / "cells" / c.name
        d.mkdir(parents=True)
        rows = [
            {"path_length": [lo, lo + 10], "success_rate": r, "episodes": n} for lo, r, n in bins
        ]
        (d / "summary.json").write_text(json.dumps({"by_path_length": rows}))
        return c

    her = cell("dqn-her", [(0, 0.95, 20), (10, 0.5, 4)])
    dqn = cell("dqn", [(0, 0.1, 20), (20, 0.0, 1)])
    old = Cell("single-goal", "rovernav/Mars-10x10-v0", "dqn-shape", 2, TINY)  # no summary
    assert gdh_dqn.path_length_tables(tmp_path, [her, dqn, old]) == [
        "single-goal 10x10:",
        "",
        "| agent | 0-9 | 10-19 | 20-29 |\n"
        "|---|---|---|---|\n"
        "| DQN-HER | 95.0 (20) | 50.0 (4) | - |\n"
        "| DQN | 10.0 (20) | - | 0.0 (1) |",
        "",
    ]
    assert gdh_dqn.path_length_tables(tmp_path, [old]) == []


def test_difference_lines_by_hand(tmp_path):
    from rovernav.agents.common.driver import save_eval_episodes
    from rovernav.experiments import gdh_dqn

    def cell(table, env, agent, success, shortest=None):
        c = Cell(table, env, agent, 1, TINY)
        d = tmp_path / "cells" / c.name
        d.mkdir(parents=True, exist_ok=True)
        success = np.asarray(success, bool)
        shortest = np.full(success.shape, 8.0) if shortest is None else shortest
        save_eval_episodes(
            d / EVAL_FILE,
            {
                "success": success,
                "collision": np.zeros_like(success),
                "timeout": ~success,
                "steps": np.full(success.shape, 8),
                "shortest": shortest,
            },
        )
        return c

    ten, multi = "rovernav/Mars-10x10-v0", "rovernav/Mars-10x10-MultiGoal-v0"
    # One seed each on the same 20 scenes: HER solves all, SHAPE and DQN none. Every
    # replicate then gives the same difference: CIs of zero width.
    cells = [
        cell("single-goal", ten, "dqn-her", [[1] * 20]),
        cell("single-goal", ten, "dqn-shape", [[0] * 20]),
        cell("single-goal", ten, "dqn", [[0] * 20]),
        # Multi-goal: H-DQN met other scenes (another shortest path), so no pair is made;
        # the DQN-HER cell has no file (trained before it was written).
        cell("multi-goal", multi, "gdh-dqn", [[1] * 20]),
        cell("multi-goal", multi, "h-dqn", [[1] * 20], np.full((1, 20), 9.0)),
        Cell("multi-goal", multi, "dqn-her", 1, TINY),
    ]
    assert gdh_dqn.difference_lines(tmp_path, cells, reps=100) == [
        "- single-goal 10x10: DQN-HER - DQN-SHAPE +100.0 points, 95 % CI [+100.0, +100.0], "
        "P(DQN-HER seed better) 1.00: DQN-HER above",
        "- single-goal 10x10: DQN-HER - DQN +100.0 points, 95 % CI [+100.0, +100.0], "
        "P(DQN-HER seed better) 1.00: DQN-HER above",
        "- single-goal 10x10: DQN-SHAPE - DQN +0.0 points, 95 % CI [+0.0, +0.0], "
        "P(DQN-SHAPE seed better) 0.50: no difference shown",
    ]
    # DQN solving everything as well: SHAPE, before it in the paper's order, is below it.
    cell("single-goal", ten, "dqn", [[1] * 20])
    assert gdh_dqn.difference_lines(tmp_path, cells[:3], reps=100)[2] == (
        "- single-goal 10x10: DQN-SHAPE - DQN -100.0 points, 95 % CI [-100.0, -100.0], "
        "P(DQN-SHAPE seed better) 0.00: DQN-SHAPE **below**"
    )


def test_paper_claims_checked_by_hand():
    from rovernav.experiments import gdh_dqn

    def rows(table, size, values):
        out = []
        for agent, metrics in values.items():
            for metric, per_seed in metrics.items():
                for s, v in enumerate(per_seed):
                    out.append(
                        {
                            "table": table,
                            "env": size,
                            "agent": agent,
                            "metric": metric,
                            "seed": s,
                            "value": v,
                        }
                    )
        return out

    # Single-goal 10x10: HER 0.9 > SHAPE (0.8 + 0.9) / 2 = 0.85 > DQN 0.1 on highest; a tie
    # on average (strict ordering: does not hold). Multi-goal 20x20: GDH 0.8 >= H-DQN 0.8
    # (a tie holds) >= DQN-HER 0.5; GDH's collisions 0.01 above DQN-HER's 0; no H-DQN
    # greedy success, so that metric is skipped; greedy 0.75 against the paper's 93 %.
    r = rows(
        "single-goal",
        "10x10",
        {
            "dqn-her": {"highest": [0.9, 0.9], "average": [0.5]},
            "dqn-shape": {"highest": [0.8, 0.9], "average": [0.4, 0.6]},
            "dqn": {"highest": [0.1], "average": [0.1]},
        },
    ) + rows(
        "multi-goal",
        "20x20",
        {
            "gdh-dqn": {"highest": [0.8], "collision_at_best": [0.01], "greedy_success": [0.75]},
            "h-dqn": {"highest": [0.8], "collision_at_best": [0.2]},
            "dqn-her": {"highest": [0.5], "collision_at_best": [0.0], "greedy_success": [0.6]},
        },
    )
    cl = [c for c in gdh_dqn.cells(1, True) if c.env_id.split("Mars-")[1][:5] in ("10x10", "20x20")]
    lines = gdh_dqn.ordering_lines(r, cl)
    assert lines == [
        "- single-goal 10x10, highest: DQN-HER 90.0 > DQN-SHAPE 85.0 > DQN 10.0: holds",
        # The failing pair with its CI: DQN-SHAPE's seeds (0.4, 0.6) resampled give means
        # 0.4, 0.5, 0.6 (chances 1/4, 1/2, 1/4), DQN-HER's one seed is held.
        "- single-goal 10x10, average: DQN-HER 50.0 > DQN-SHAPE 50.0 > DQN 10.0: **does not hold** "
        "(DQN-HER - DQN-SHAPE +0.0 points, 95 % CI over the seeds [-10.0, +10.0])",
        "- multi-goal 20x20, highest: GDH-DQN 80.0 >= H-DQN 80.0 >= DQN-HER 50.0: holds",
        "- multi-goal 20x20, collision_at_best: GDH-DQN 1.0, H-DQN 20.0, DQN-HER 0.0: "
        "GDH-DQN lowest **does not hold** (DQN-HER - GDH-DQN -1.0 points, 95 % CI over the "
        "seeds [-1.0, -1.0])",
        "- multi-goal 20x20: GDH-DQN greedy success 75.0 % against the paper's highest 93 %: "
        "short by 18.0 points",
        # Of the two claims that hold, the single-goal highest does not clear the spread
        # (DQN-SHAPE's seeds 0.8, 0.9 against DQN-HER's 0.9: +5 points [+0, +10], not > 0);
        # multi-goal highest does (+0 [0, 0] is >= 0, and +30 [30, 30]).
        "- Beyond the seeds' spread? Of the 2 orderings above that hold, 1 hold with the 95 % "
        "bootstrap CI over the seeds of every difference on the claimed side of 0; of the 2 "
        "that do not, 1 fail within the spread (the CI of each failing difference, printed "
        "beside it, includes 0).",
    ]


def test_study_compilation_cache_is_used_and_closed_after(tmp_path):
    # A user's reproduction (no cache folder of their own) shares one temporary cache
    # between its cells. It must be the one written to, and once it is deleted nothing may
    # try to write there: JAX keeps the cache it opened at the first compile, and the study's
    # test runs after its cells warned "Error writing persistent compilation cache entry".
    import warnings

    import jax
    import jax.numpy as jnp
    from jax.experimental.compilation_cache import compilation_cache

    from rovernav.experiments.runner import _shared_compilation_cache

    before = {
        k: getattr(jax.config, k)
        for k in (
            "jax_compilation_cache_dir",
            "jax_persistent_cache_min_compile_time_secs",
            "jax_persistent_cache_min_entry_size_bytes",
        )
    }
    x = jnp.arange(7.0)
    jax.jit(lambda v: v + 1)(x)  # the suite's own cache is open (conftest), as a user's is
    try:
        jax.config.update("jax_compilation_cache_dir", None)
        # JAX's default: only programs that took 1 s to compile are kept. The study's cache
        # keeps every one (this tiny program too), and the default is back after it.
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        with _shared_compilation_cache():
            tmp = jax.config.jax_compilation_cache_dir
            assert tmp
            assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.0
            jax.jit(lambda v: jnp.sin(v) * 3.25 + 0.5)(x).block_until_ready()
            assert any(p.name.endswith("-cache") for p in Path(tmp).iterdir())
        assert jax.config.jax_compilation_cache_dir is None
        assert jax.config.jax_persistent_cache_min_compile_time_secs == 1.0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            jax.jit(lambda v: jnp.cos(v) * 1.75 - 0.25)(x).block_until_ready()
        assert not [w for w in caught if "compilation cache" in str(w.message)]
    finally:
        for k, v in before.items():
            jax.config.update(k, v)
        compilation_cache.reset_cache()


def test_gdh_console_tables_cut_nothing(capsys):
    # 80 columns (a log file): the multi-goal headers were cut to "collisio…", "greedy_s…".
    from rovernav.experiments import gdh_dqn

    cell_list = gdh_dqn.cells(2, True)
    metrics = ["highest", "average", "collision_at_best", "timeout_at_best", "greedy_success"]
    rows = [
        {"table": c.table, "env": gdh_dqn.size_of(c.env_id), "agent": c.agent}
        | {"metric": m, "seed": str(s), "value": 1.0}
        for c in cell_list
        for m in metrics
        for s in range(2)
    ]
    capsys.readouterr()
    gdh_dqn.print_tables(rows, cell_list)
    out = capsys.readouterr().out
    assert "…" not in out and "100.0" in out
    for word in ("collision", "timeout", "greedy", "dqn-shape", "gdh-dqn", "20x30"):
        assert word in out, word
