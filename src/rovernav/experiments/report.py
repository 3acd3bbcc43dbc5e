"""Result tables, long-form CSV, markdown report pieces and learning-curve plots, shared by
the studies."""

from __future__ import annotations

import csv
import os
import platform
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rovernav.evaluation.stats import aggregate

RESULT_FIELDS = ["table", "env", "agent", "metric", "seed", "value"]


def write_results_csv(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    """Long form ``table, env, agent, metric, seed, value`` (NaN written as empty)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=RESULT_FIELDS)
        w.writeheader()
        for r in rows:
            v = r["value"]
            w.writerow({**r, "value": "" if v is None or not np.isfinite(v) else repr(float(v))})
    os.replace(tmp, path)


def group(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str, str], list[float]]:
    """``(table, env, agent, metric) -> per-seed values``."""
    out: dict[tuple[str, str, str, str], list[float]] = {}
    for r in rows:
        if r["seed"] == "all":
            continue
        key = (r["table"], r["env"], r["agent"], r["metric"])
        out.setdefault(key, []).append(float(r["value"]))
    return out


def fmt_cell(values: list[float] | None, scale: float = 1.0, digits: int = 1) -> str:
    """``mean [lo, hi]`` of the 95 % bootstrap CI, scaled (e.g. 100 for percent)."""
    if not values:
        return "-"
    a = aggregate(values)
    if not np.isfinite(a["mean"]):
        return "n/a"
    m, lo, hi = (a[k] * scale for k in ("mean", "ci_low", "ci_high"))
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def machine_line() -> str:
    import jax

    cpu = platform.processor() or platform.machine()
    return (
        f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPU cores ({cpu}), "
        f"Python {platform.python_version()}, jax {jax.__version__} on {jax.default_backend()}"
    )


def band(curves: list[np.ndarray], reps: int = 1000, seed: int = 0):
    """Mean curve over seeds and its 95 % bootstrap band (curves cut to the shortest)."""
    n = min(len(c) for c in curves)
    x = np.stack([c[:n] for c in curves])  # (seeds, n)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.shape[0], (reps, x.shape[0]))
    means = x[idx].mean(axis=1)  # (reps, n)
    return x.mean(0), np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def plot_curves(
    path: Path,
    panels: dict[str, dict[str, list[np.ndarray]]],
    title: str,
    ylabel: str = "success rate (last 100 episodes)",
    window: int = 100,
) -> Path:
    """One panel per scene size: each agent's mean curve with its 95 % CI band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    for ax, (panel, agents) in zip(axes[0], panels.items(), strict=True):
        for agent, curves in agents.items():
            curves = [c for c in curves if len(c)]
            if not curves:
                continue
            mean, lo, hi = band(curves)
            x = np.arange(len(mean)) + window
            # Thin the x axis: a few hundred points draw the same picture.
            step = max(1, len(x) // 400)
            ax.plot(x[::step], mean[::step], label=agent)
            ax.fill_between(x[::step], lo[::step], hi[::step], alpha=0.25)
        ax.set_title(panel)
        ax.set_xlabel("training episode")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    # A legend on the last panel, and on any other whose lines are not the same agents.
    last = axes[0][-1].get_legend_handles_labels()[1]
    for ax in axes[0]:
        if ax is axes[0][-1] or ax.get_legend_handles_labels()[1] != last:
            ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
