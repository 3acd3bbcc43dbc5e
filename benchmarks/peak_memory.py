"""Peak memory (max RSS) of ``make demo``'s training: DQN-HER, Mars 10x10, 4 seeds.

Runs the same ``rovernav train`` the demo runs, in a child process, into a temporary folder,
and reads the child's peak resident set size from ``getrusage``.

Run: ``.venv/bin/python benchmarks/peak_memory.py [--steps N]``
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=None, help="env steps per seed (default: agent's)")
    ap.add_argument("--seeds", type=int, default=4)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        cmd = [
            sys.executable,
            "-m",
            "rovernav.cli",
            "train",
            "rovernav/Mars-10x10-v0",
            "dqn-her",
            "--seeds",
            str(a.seeds),
            "--out",
            f"{d}/run",
            "--quiet",
        ]
        if a.steps:
            cmd += ["--steps", str(a.steps)]
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(
        f"peak RSS of the training process: {peak_kib / 1024:.0f} MiB "
        f"({a.seeds} seeds, wall clock {wall:.0f} s)"
    )


if __name__ == "__main__":
    main()
