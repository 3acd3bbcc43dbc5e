"""``rovernav reproduce gdh-dqn``: Zhou et al. (Aerospace 2024)'s two tables.

* single-goal: DQN-HER, DQN, DQN-SHAPE on Mars 10x10 and 20x20 (highest / average success);
* multi-goal: GDH-DQN, H-DQN, DQN-HER on 10x10, 20x20, 20x30 with 3 goals (highest success,
  collision and timeout rates at that point, average success).

Every cell trains ``seeds`` seeds; the tables give the mean over seeds with a 95 % bootstrap
CI and the paper's figure beside it; the training-curve metrics follow REFERENCE.md
(``evaluation/curves.py``), and every cell also reports its greedy policy on 1,000 fresh
scenes (success, collision, timeout, mean steps, SPL).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from rovernav.agents.common.driver import load_curve_counts
from rovernav.evaluation.curves import (
    CURVE_METRICS,
    curve_metrics,
    mean_success_steps,
    seed_outcomes,
)
from rovernav.evaluation.curves import success_curve as _success_curve
from rovernav.evaluation.stats import claim, finite_mean
from rovernav.experiments import report
from rovernav.experiments.runner import (
    Cell,
    cell_wall,
    train_study,
)

NAME = "gdh-dqn"
SINGLE_ENVS = ("10x10", "20x20")
MULTI_ENVS = ("10x10", "20x20", "20x30")
SINGLE_AGENTS = ("dqn-her", "dqn", "dqn-shape")
MULTI_AGENTS = ("gdh-dqn", "h-dqn", "dqn-her")
#: Environment steps per seed in the full reproduction, per (table, scene size), the same for
#: every agent of a row (sized to fit 60 minutes on the 2-core reference machine with 10
#: seeds; REFERENCE.md gives no budget). Multi-goal 10x10 gets 300k: H-DQN, without
#: hindsight, starts to succeed only after its high level's exploration has decayed, at
#: about 200k steps (greedy success 9.3 % after 200k, 85.3 % after 300k; 2 seeds,
#: ``rovernav train rovernav/Mars-10x10-MultiGoal-v0 h-dqn --seeds 2 --steps N``). The
#: larger scenes stay at 200k to keep within the hour (H-DQN is at 0.3 % there even after
#: 300k).
FULL_STEPS = {
    ("single-goal", "10x10"): 200_000,
    ("single-goal", "20x20"): 200_000,
    ("multi-goal", "10x10"): 300_000,
    ("multi-goal", "20x20"): 200_000,
    ("multi-goal", "20x30"): 200_000,
}
QUICK = {"total_steps": 10_000, "chunk_steps": 5_000, "scene_bank": 1024, "learning_starts": 1000}

#: The paper's figures (percent): (table, size, agent) -> metric -> value.
PAPER: dict[tuple[str, str, str], dict[str, float]] = {
    ("single-goal", "10x10", "dqn-her"): {"highest": 94, "average": 75.5},
    ("single-goal", "10x10", "dqn"): {"highest": 77, "average": 20.8},
    ("single-goal", "10x10", "dqn-shape"): {"highest": 88, "average": 67.3},
    ("single-goal", "20x20", "dqn-her"): {"highest": 81, "average": 63.6},
    ("single-goal", "20x20", "dqn"): {"highest": 43, "average": 12.6},
    ("single-goal", "20x20", "dqn-shape"): {"highest": 61, "average": 36.7},
}
for _size, _rows in {
    "10x10": {
        "gdh-dqn": (100, 0, 0, 90.3),
        "h-dqn": (99, 0, 1, 71.0),
        "dqn-her": (77, 8, 15, 45.9),
    },
    "20x20": {
        "gdh-dqn": (93, 3, 4, 77.6),
        "h-dqn": (81, 7, 12, 59.1),
        "dqn-her": (64, 13, 23, 33.1),
    },
    "20x30": {
        "gdh-dqn": (93, 2, 5, 68.9),
        "h-dqn": (74, 10, 16, 49.9),
        "dqn-her": (51, 20, 29, 27.7),
    },
}.items():
    for _agent, (_hi, _col, _to, _avg) in _rows.items():
        PAPER[("multi-goal", _size, _agent)] = {
            "highest": _hi,
            "collision_at_best": _col,
            "timeout_at_best": _to,
            "average": _avg,
        }

GREEDY = {
    "success_rate": "greedy_success",
    "collision_rate": "greedy_collision",
    "timeout_rate": "greedy_timeout",
    "mean_steps": "greedy_mean_steps",
    "spl": "greedy_spl",
}
#: Metrics shown in percent.
PERCENT = {
    "highest",
    "average",
    "fluctuation",
    "collision_at_best",
    "timeout_at_best",
    "greedy_success",
    "greedy_collision",
    "greedy_timeout",
    "greedy_spl",
}


def env_id(table: str, size: str) -> str:
    suffix = "-MultiGoal" if table == "multi-goal" else ""
    return f"rovernav/Mars-{size}{suffix}-v0"


def cells(seeds: int, quick: bool) -> list[Cell]:
    out = []
    for table, sizes, agents in (
        ("single-goal", SINGLE_ENVS, SINGLE_AGENTS),
        ("multi-goal", MULTI_ENVS, MULTI_AGENTS),
    ):
        for size in sizes:
            cfg: dict[str, Any] = dict(QUICK) if quick else {"total_steps": FULL_STEPS[table, size]}
            for agent in agents:
                out.append(
                    Cell(
                        table=table,
                        env_id=env_id(table, size),
                        agent=agent,
                        seeds=seeds,
                        agent_config=cfg,
                        eval_episodes=200 if quick else 1000,
                    )
                )
    return out


def size_of(env: str) -> str:
    return env.split("Mars-")[1].split("-")[0]


def cell_rows(out: Path, cell: Cell) -> tuple[list[dict[str, Any]], dict[str, list[np.ndarray]]]:
    """Long-form rows of one finished cell and its per-seed success curves."""
    d = out / "cells" / cell.name
    summary = json.loads((d / "summary.json").read_text())
    size = size_of(cell.env_id)
    base = {"table": cell.table, "env": size, "agent": cell.agent}
    rows = []
    counts = load_curve_counts(d)
    curves = []
    for s, outcomes in enumerate(seed_outcomes(counts)):
        m = curve_metrics(outcomes)
        m["train_mean_steps"] = (
            mean_success_steps(
                counts["episodes"][s], counts["successes"][s], counts["success_steps"][s]
            )
            if "success_steps" in counts  # cells trained before it was recorded lack it
            else float("nan")
        )
        curves.append(_success_curve(outcomes))
        for k in (*CURVE_METRICS, "train_mean_steps"):
            rows.append({**base, "metric": k, "seed": s, "value": m[k]})
        greedy = summary["per_seed"][s]
        for k, name in GREEDY.items():
            v = greedy.get(k)
            rows.append(
                {**base, "metric": name, "seed": s, "value": float("nan") if v is None else v}
            )
    rows.append({**base, "metric": "wall_clock_s", "seed": "all", "value": cell_wall(d)})
    return rows, {"curves": curves}


def _fmt(values, metric):
    scale = 100.0 if metric in PERCENT else 1.0
    digits = 0 if metric == "convergence_episode" else 1
    return report.fmt_cell(values, scale, digits)


TABLE_COLUMNS = {
    "single-goal": [
        "highest",
        "average",
        "fluctuation",
        "convergence_episode",
        "train_mean_steps",
    ],
    "multi-goal": [
        "highest",
        "collision_at_best",
        "timeout_at_best",
        "average",
        "fluctuation",
        "convergence_episode",
        "train_mean_steps",
    ],
}
GREEDY_COLUMNS = [
    "greedy_success",
    "greedy_collision",
    "greedy_timeout",
    "greedy_mean_steps",
    "greedy_spl",
]


def build_tables(
    rows: list[dict[str, Any]], cell_list: list[Cell]
) -> dict[str, tuple[list[str], list[list[str]]]]:
    g = report.group(rows)
    tables = {}
    for table, cols in TABLE_COLUMNS.items():
        header = ["scene", "agent"] + [f"{c} (paper)" for c in cols] + GREEDY_COLUMNS
        body = []
        for c in cell_list:
            if c.table != table:
                continue
            size = size_of(c.env_id)
            paper = PAPER.get((table, size, c.agent), {})
            row = [size, c.agent]
            for m in cols:
                ours = _fmt(g.get((table, size, c.agent, m)), m)
                p = paper.get(m)
                row.append(f"{ours} ({p:g})" if p is not None else ours)
            for m in GREEDY_COLUMNS:
                row.append(_fmt(g.get((table, size, c.agent, m)), m))
            body.append(row)
        tables[table] = (header, body)
    return tables


def collect(out: Path, cell_list: list[Cell]):
    rows: list[dict[str, Any]] = []
    panels: dict[str, dict[str, dict[str, list[np.ndarray]]]] = {}
    walls = {}
    for c in cell_list:
        r, extra = cell_rows(out, c)
        rows += r
        panels.setdefault(c.table, {}).setdefault(size_of(c.env_id), {})[c.agent] = extra["curves"]
        walls[c.name] = next(x["value"] for x in r if x["metric"] == "wall_clock_s")
    return rows, panels, walls


DEFINITIONS = """\
Definitions (REFERENCE.md section 1). The training curve is the success rate over a rolling
window of 100 training episodes (epsilon-greedy, as trained). *highest* = its maximum;
*average* = its mean over the whole run; *fluctuation* = max - min over the last 20 % of the
run's episodes; *convergence_episode* = first episode where it reaches 90 % of its final
value (a seed whose curve ends at 0 has none; n/a when no seed has one);
*collision_at_best* / *timeout_at_best* = the rolling collision and timeout rates at the
episode of the highest success; *train_mean_steps* = the mean length of the successful
training episodes in the last 20 % of the run (the paper's "average steps to reach the
target"; n/a without a success there). *greedy_** = the final greedy policy on 1,000 fresh
scenes (the same scenes for every agent): success, collision and timeout rates, mean steps
of the successful episodes, and SPL (Anderson et al. 2018; for multi-goal the shortest tour
through all goals). Each cell: mean over seeds and 95 % stratified bootstrap CI (rliable,
2,000 resamples), in percent for rates; the paper's figure in parentheses.
"""


def budget_line(cell_list: list[Cell]) -> str:
    """``single-goal 10x10 200,000, ...``: each (table, scene)'s env steps per seed."""
    seen: dict[str, int] = {}
    for c in cell_list:
        steps = c.agent_config.get("total_steps")
        if steps is not None:
            seen.setdefault(f"{c.table} {size_of(c.env_id)}", int(steps))
    return ", ".join(f"{k} {v:,}" for k, v in seen.items())


def path_length_tables(out: Path, cell_list: list[Cell]) -> list[str]:
    """Markdown: per table and scene, each agent's greedy success by the shortest path
    (A* path or tour) of the evaluation scenes, from its cell's ``summary.json``
    (``by_path_length``, pooled over seeds): ``success % (episodes)`` per bin. Cells trained
    before the summary had it are left out; no cell with it, no lines."""
    groups: dict[tuple[str, str], dict[str, list[dict]]] = {}
    for c in cell_list:
        f = out / "cells" / c.name / "summary.json"
        bins = json.loads(f.read_text()).get("by_path_length") if f.exists() else None
        if bins:
            groups.setdefault((c.table, size_of(c.env_id)), {})[c.agent] = bins
    lines = []
    for (table, size), by_agent in groups.items():
        edges = sorted({tuple(b["path_length"]) for bins in by_agent.values() for b in bins})
        header = ["agent", *(f"{lo}-{hi - 1}" for lo, hi in edges)]
        body = []
        for agent, bins in by_agent.items():
            at = {tuple(b["path_length"]): b for b in bins}
            rates = [
                f"{100 * at[e]['success_rate']:.1f} ({at[e]['episodes']})" if e in at else "-"
                for e in edges
            ]
            body.append([agent.upper(), *rates])
        lines += [f"{table} {size}:", "", report.markdown_table(header, body), ""]
    return lines


#: The paper's ordering of each table's agents, best first.
ORDER = {"single-goal": ("dqn-her", "dqn-shape", "dqn"), "multi-goal": MULTI_AGENTS}


def ordering_lines(rows: list[dict[str, Any]], cell_list: list[Cell]) -> list[str]:
    """The report's check of the paper's claims on every scene of the run: its agent
    ordering (single-goal DQN-HER > DQN-SHAPE > DQN, multi-goal GDH-DQN >= H-DQN >=
    DQN-HER) on highest, average and greedy success; GDH-DQN's collision and timeout rates
    at its best point the lowest; GDH-DQN's greedy success against the paper's highest.
    Means over seeds; a scene without every agent of its table is skipped."""
    g = report.group(rows)

    def mean(table, size, agent, metric) -> float:
        return finite_mean(g.get((table, size, agent, metric), []))

    def named(order, v) -> list[str]:
        return [f"{a.upper()} {100 * x:.1f}" for a, x in zip(order, v, strict=True)]

    def verdict(ok: bool) -> str:
        return "holds" if ok else "**does not hold**"

    # Claims that hold, and of them those beyond the seeds' spread; claims that do not, and
    # of them those within it.
    holds = clear = short = noise = 0

    def check(table, size, metric, pairs, strict: bool) -> tuple[bool, str]:
        """Each pair ``(a, b)`` claims ``a > b`` (``strict``) or ``a >= b`` on the means
        (``stats.claim``: ``a - b`` and its 95 % bootstrap CI over the seeds): whether a
        claim that holds clears the seeds' spread (every pair's CI on its side of 0) and
        whether one that does not fails within it (every failing pair's CI includes 0).
        Returns whether it holds and the failing pairs' text."""
        nonlocal holds, clear, short, noise
        found = [
            (a, b, claim(*(g.get((table, size, x, metric), []) for x in (a, b)), strict))
            for a, b in pairs
        ]
        failing = [(a, b, c) for a, b, c in found if c["fails"]]
        if not failing:
            holds += 1
            clear += all(c["beyond"] for _, _, c in found)
            return True, ""
        short += 1
        noise += all(c["within"] for _, _, c in failing)
        texts = [
            f"{a.upper()} - {b.upper()} {100 * c['value']:+.1f} points, "
            f"95 % CI over the seeds [{100 * c['ci_low']:+.1f}, {100 * c['ci_high']:+.1f}]"
            for a, b, c in failing
        ]
        return False, f" ({'; '.join(texts)})"

    sizes: dict[str, list[str]] = {t: [] for t in ORDER}
    for c in cell_list:
        if size_of(c.env_id) not in sizes[c.table]:
            sizes[c.table].append(size_of(c.env_id))
    lines = []
    for table, order in ORDER.items():
        strict = table == "single-goal"
        sign = " > " if strict else " >= "
        for size in sizes[table]:
            for metric in ("highest", "average", "greedy_success"):
                v = [mean(table, size, a, metric) for a in order]
                if not np.all(np.isfinite(v)):
                    continue
                chain = sign.join(named(order, v))
                pairs = list(zip(order, order[1:], strict=False))
                ok, why = check(table, size, metric, pairs, strict)
                lines.append(f"- {table} {size}, {metric}: {chain}: {verdict(ok)}{why}")
            if table != "multi-goal":
                continue
            for metric in ("collision_at_best", "timeout_at_best"):
                v = [mean(table, size, a, metric) for a in order]
                if not np.all(np.isfinite(v)):
                    continue
                each = ", ".join(named(order, v))
                # GDH-DQN lowest: every other agent's rate >= GDH-DQN's.
                ok, why = check(table, size, metric, [(a, order[0]) for a in order[1:]], False)
                lines.append(
                    f"- {table} {size}, {metric}: {each}: GDH-DQN lowest {verdict(ok)}{why}"
                )
            ours = mean(table, size, "gdh-dqn", "greedy_success")
            paper = PAPER.get((table, size, "gdh-dqn"), {}).get("highest")
            if np.isfinite(ours) and paper is not None:
                gap = paper - 100 * ours
                tail = "reached" if gap <= 0 else f"short by {gap:.1f} points"
                lines.append(
                    f"- {table} {size}: GDH-DQN greedy success {100 * ours:.1f} % against the "
                    f"paper's highest {paper:g} %: {tail}"
                )
    if holds or short:
        lines.append(
            f"- Beyond the seeds' spread? Of the {holds} orderings above that hold, {clear} "
            "hold with the 95 % bootstrap CI over the seeds of every difference on the "
            f"claimed side of 0; of the {short} that do not, {noise} fail within the spread "
            "(the CI of each failing difference, printed beside it, includes 0)."
        )
    return lines


def difference_lines(out: Path, cell_list: list[Cell], reps: int | None = None) -> list[str]:
    """Markdown: per table and scene, each pair of agents in the paper's order (better
    first), the difference of their greedy success on the same evaluation scenes, its 95 %
    CI (``evaluation.compare``: the scenes resampled paired, each side's seeds apart) and
    rliable's probability of improvement over seeds, from the cells' ``eval_episodes.npz``.
    A pair with a cell trained before that file was written is left out."""
    from rovernav.agents.common.driver import EVAL_FILE, load_eval_episodes
    from rovernav.evaluation.compare import REPS, compare, verdict

    found: dict[tuple[str, str], dict[str, dict]] = {}
    for c in cell_list:
        res = load_eval_episodes(out / "cells" / c.name / EVAL_FILE)
        if res is not None:
            found.setdefault((c.table, size_of(c.env_id)), {})[c.agent] = res
    lines = []
    for (table, size), by_agent in found.items():
        order = [a for a in ORDER[table] if a in by_agent]
        for i, a in enumerate(order):
            for b in order[i + 1 :]:
                try:
                    both = compare(by_agent[a], by_agent[b], reps or REPS, ("success_rate",))
                    m = both["metrics"]["success_rate"]
                except ValueError:  # other scenes or episode counts: nothing to pair
                    continue
                side = verdict(m, higher_is_better=True)
                tail = {"A": f"{a.upper()} above", "B": f"{a.upper()} **below**"}.get(
                    side, "no difference shown"
                )
                lines.append(
                    f"- {table} {size}: {a.upper()} - {b.upper()} {100 * m['difference']:+.1f} "
                    f"points, 95 % CI [{100 * m['ci_low']:+.1f}, {100 * m['ci_high']:+.1f}], "
                    f"P({a.upper()} seed better) {m['p_a_better']:.2f}: {tail}"
                )
    return lines


def write_report(
    out: Path,
    settings: dict[str, Any],
    cell_list: list[Cell],
    rows,
    panels,
    walls,
    total_wall: float,
) -> str:
    tables = build_tables(rows, cell_list)
    figs = {}
    for table, by_size in panels.items():
        path = out / f"curves-{table}.png"
        report.plot_curves(path, by_size, f"{NAME}: {table} training success (mean, 95 % CI)")
        figs[table] = path.name
    parts = [
        f"# rovernav reproduce {NAME}",
        "",
        f"Settings: {json.dumps(settings)}",
        "",
        f"Machine: {report.machine_line()}",
        "",
        f"Wall-clock of this reproduction's cells: {sum(walls.values()):.0f} s in total "
        f"(this invocation: {total_wall:.0f} s).",
        "",
        f"Training budget per seed (env steps, every agent of a row): {budget_line(cell_list)}.",
        "",
    ]
    if settings.get("quick"):
        parts += [
            "**Quick run**: every agent trained for a few thousand steps, far too few to "
            "learn; its tables and claim checks exercise the pipeline and say nothing about "
            "the paper's agents.",
            "",
        ]
    for table, (header, body) in tables.items():
        parts += [
            f"## {table}",
            "",
            report.markdown_table(header, body),
            "",
            f"![{table}]({figs.get(table, '')})",
            "",
        ]
    checks = ordering_lines(rows, cell_list)
    if checks:
        parts += ["## The paper's claims, checked on this run", "", *checks, ""]
    diffs = difference_lines(out, cell_list)
    if diffs:
        parts += [
            "## Greedy success, agent against agent on the same scenes",
            "",
            "Every agent meets the same evaluation scenes, so a difference of greedy "
            "success is measured scene by scene: its 95 % CI resamples the scenes together "
            "(paired) and each agent's seeds apart (percentile bootstrap); P(... better) is "
            "the probability that a seed of the first agent beats a seed of the second "
            "(rliable). A claim of the paper's ordering is shown only where the CI excludes "
            "0. `rovernav compare RUN_A RUN_B` gives the same for any two runs.",
            "",
            *diffs,
            "",
        ]
    by_path = path_length_tables(out, cell_list)
    if by_path:
        parts += [
            "## Greedy success by the shortest path's length",
            "",
            "Greedy success (%) on the evaluation scenes binned by their shortest path in "
            "steps (A*'s path; on the multi-goal scenes the shortest tour), all seeds' "
            "episodes pooled (they meet the same scenes; episodes in parentheses): where "
            "an agent falls short, on the long trips or everywhere.",
            "",
            *by_path,
        ]
    parts += [
        "## Wall-clock per cell",
        "",
        report.markdown_table(["cell", "seconds"], [[k, f"{v:.0f}"] for k, v in walls.items()]),
        "",
    ]
    parts += ["## Definitions", "", DEFINITIONS]
    text = "\n".join(parts)
    (out / "report.md").write_text(text)
    return text


def print_tables(rows, cell_list: list[Cell]) -> None:
    """A compact console view: mean over seeds (paper) per metric; report.md has the CIs."""
    from rich.console import Console
    from rich.table import Table

    from rovernav.evaluation.stats import finite_mean

    g = report.group(rows)
    console = Console()
    for table, cols in TABLE_COLUMNS.items():
        cols = [
            c for c in cols if c in ("highest", "average", "collision_at_best", "timeout_at_best")
        ]
        t = Table(title=f"{NAME} {table}: ours, mean of seeds (paper), %")
        # Nothing is cut to "…" at 80 columns (a log file): headers wrap at their spaces,
        # scene and agent stay whole.
        for h in ["scene", "agent", *cols, "greedy_success"]:
            name = h.replace("_at_best", " at best").replace("_", " ")
            t.add_column(name, justify="right", no_wrap=h in ("scene", "agent"), overflow="fold")
        for c in cell_list:
            if c.table != table:
                continue
            size = size_of(c.env_id)
            paper = PAPER.get((table, size, c.agent), {})
            row = [size, c.agent]
            for m in [*cols, "greedy_success"]:
                v = g.get((table, size, c.agent, m))
                ours = f"{100 * finite_mean(v):.1f}" if v else "-"
                row.append(f"{ours} ({paper[m]:g})" if m in paper else ours)
            t.add_row(*row)
        console.print(t)


def reproduce(
    out: Path,
    seeds: int | None,
    quick: bool,
    ray_address: str | None,
    progress: bool = True,
    jobs: int | None = None,
) -> dict[str, Any]:
    settings, cell_list, _, t0 = train_study(
        NAME, cells, out, seeds, quick, ray_address, progress, jobs
    )
    total = time.perf_counter() - t0
    rows, panels, walls = collect(out, cell_list)
    report.write_results_csv(out / "results.csv", rows)
    write_report(out, settings, cell_list, rows, panels, walls, total)
    print_tables(rows, cell_list)
    print(
        f"wrote {out / 'results.csv'}, {out / 'report.md'} and the learning curves ({total:.0f} s)"
    )
    return {"rows": rows, "walls": walls, "wall_clock_s": total}
