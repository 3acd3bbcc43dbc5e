"""Where the test suite's time goes: JAX's compile events per test, as a pytest plugin.

    rm -rf .jax_cache
    PYTHONPATH=benchmarks .venv/bin/python -m pytest -p compile_profile \\
        --junitxml=/tmp/suite.xml          # each process writes /tmp/compile_profile/*.json
    .venv/bin/python benchmarks/compile_profile.py /tmp/suite.xml

The plugin listens to JAX's monitoring events in every pytest process (the xdist workers;
not the subprocesses a test starts) and adds up, per test (its fixtures' setup included),
the seconds of XLA's backend compile, of tracing and of lowering, the persistent-cache
hits, and the cache key of every miss. The report gives each test file's wall time
(``--junitxml``) beside them, and how many programs were compiled more than once.

Lowering is timed from its start to its end, so a program lowered while earlier dispatched
work still runs can be charged that wait (DDPG's learning test: its rollout's "lowering"
waited on the training chunks before it).
"""

from __future__ import annotations

import collections
import json
import logging
import os
import re
import sys
from pathlib import Path

OUT = Path(os.environ.get("COMPILE_PROFILE_DIR", "/tmp/compile_profile"))
EVENTS = {
    "/jax/core/compile/backend_compile_duration": "compile",
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
}
MISS = re.compile(r"PERSISTENT COMPILATION CACHE MISS for '([^']*)' with key '([^']*)'")

_current: list[str] = ["<collection>"]
_stats: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
_misses: list[tuple[str, str, str]] = []
_programs: list[tuple[str, str, float]] = []  # (test, program name, backend compile seconds)


class _MissLog(logging.Handler):
    def emit(self, record):
        m = MISS.search(record.getMessage())
        if m:
            _misses.append((_current[0], m.group(1), m.group(2)))


def pytest_configure(config):
    from jax import monitoring

    def on_duration(event, duration, fun_name="?", **_):
        if event in EVENTS:
            _stats[_current[0]][EVENTS[event]] += duration
            if EVENTS[event] == "compile":
                _programs.append((_current[0], fun_name, duration))

    def on_event(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _stats[_current[0]]["hits"] += 1

    monitoring.register_event_duration_secs_listener(on_duration)
    monitoring.register_event_listener(on_event)
    log = logging.getLogger("jax._src.compiler")
    log.setLevel(logging.DEBUG)
    log.addHandler(_MissLog())


def pytest_runtest_logstart(nodeid, location):
    _current[0] = nodeid


def pytest_unconfigure(config):
    OUT.mkdir(parents=True, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    data = {
        "stats": {k: dict(v) for k, v in _stats.items()},
        "misses": _misses,
        "programs": _programs,
    }
    (OUT / f"{worker}.json").write_text(json.dumps(data))


def report(junit: Path) -> None:
    import xml.etree.ElementTree as ET

    wall: collections.Counter = collections.Counter()
    for case in ET.parse(junit).iter("testcase"):
        wall[case.get("classname", "").replace(".", "/") + ".py"] += float(case.get("time", 0))
    per_file: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    keys: collections.Counter = collections.Counter()
    programs: list[tuple[str, str, float]] = []
    for path in sorted(OUT.glob("*.json")):
        data = json.loads(path.read_text())
        for test, s in data["stats"].items():
            per_file[test.split("::")[0]].update(s)
        keys.update(key for _, _, key in data["misses"])
        programs.extend(tuple(p) for p in data.get("programs", ()))
    head = ("test file", "wall", "compile", "trace", "lower", "hits")
    print("{:50s} {:>7s} {:>8s} {:>6s} {:>6s} {:>5s}".format(*head))
    for f, w in wall.most_common():
        s = per_file[f]
        print(
            f"{f:50s} {w:7.1f} {s['compile']:8.1f} {s['trace']:6.1f} {s['lower']:6.1f} "
            f"{int(s['hits']):5d}"
        )
    total = collections.Counter()
    for s in per_file.values():
        total.update(s)
    print(
        f"{'all':50s} {sum(wall.values()):7.1f} {total['compile']:8.1f} "
        f"{total['trace']:6.1f} {total['lower']:6.1f} {int(total['hits']):5d}"
    )
    again = sum(1 for n in keys.values() if n > 1)
    print(f"{sum(keys.values())} programs compiled, {len(keys)} distinct, {again} more than once")
    if programs:
        _programs_report(programs)


def _programs_report(programs: list[tuple[str, str, float]], top: int = 25) -> None:
    """How the compile seconds spread over programs by size, and the longest ones."""
    bins = [(0.0, 0.1), (0.1, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, float("inf"))]
    print("\nbackend compile by program: seconds each / programs / seconds in all")
    for lo, hi in bins:
        sel = [d for _, _, d in programs if lo <= d < hi]
        print(f"  [{lo:g}, {hi:g}) s: {len(sel):5d} programs {sum(sel):8.1f} s")
    by_name: collections.Counter = collections.Counter()
    count: collections.Counter = collections.Counter()
    for _, name, d in programs:
        by_name[name] += d
        count[name] += 1
    print(f"\nprogram names with the most compile seconds (top {top}): seconds / times")
    for name, d in by_name.most_common(top):
        print(f"  {d:8.1f} {count[name]:5d}  {name}")
    print(f"\nlongest single compiles (top {top}): seconds, program, test")
    for test, name, d in sorted(programs, key=lambda p: -p[2])[:top]:
        print(f"  {d:7.2f}  {name}  {test}")


if __name__ == "__main__":
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_file():
        sys.exit("usage: compile_profile.py JUNIT_XML (from pytest --junitxml)")
    report(Path(sys.argv[1]))
