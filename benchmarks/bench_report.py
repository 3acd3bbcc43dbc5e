"""Output shared by the benchmarks: a table of rates with their ratio to the peer, or JSON."""

from __future__ import annotations

import json


def report(rows: dict[str, float], peer: str, unit: str, as_json: bool, digits: int = 1) -> None:
    """Print ``rows`` (name -> rate) with each rate divided by ``rows[peer]``."""
    if as_json:
        print(json.dumps(rows))
        return
    width = max(len(k) for k in rows) + 2
    print(f"{'what':{width}s} {unit:>14s} {'x ' + peer:>16s}")
    for k, v in rows.items():
        print(f"{k:{width}s} {v:14,.0f} {v / rows[peer]:16.{digits}f}")
