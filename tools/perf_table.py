"""Print the README's performance table from the last ``make bench`` run (bench/results/*.json).

Usage: ``tools/run python tools/perf_table.py`` — one Markdown row per headline figure: our
figure beside its baseline or anchor from the same run, the target and the verdict the bench
printed. Rows missing from the results (a bench not run yet) are listed as such, never invented.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent.parent / "bench" / "results"

#: (bench file, row label prefix, short label for the README)
HEADLINES = [
    ("model", "IGM poses/s", "IGM throughput [poses/s]"),
    ("model", "DGM us/call, tracking seed", "DGM, tracking seed [µs/call]"),
    ("motion_targets", "time-optimal round trip @1e5", "Adept round trip, time-optimal [s]"),
    ("motion_targets", "physical bound % (any law, clothoid", "torque bound at equal time [%]"),
    ("motion_targets", "time-optimal planning ms", "planning one move, time-optimal [ms]"),
    ("driver", "cycling: overruns driver / bare loop", "loop overruns / bare SCHED_FIFO loop"),
    ("driver", "cycling: servo following error in motion", "servo following error [deg]"),
    ("driver", "cycling: latency p99 state node / relay", "tcp_pose latency / bare relay"),
]


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def table() -> str:
    lines = [
        "| figure | par4 | baseline / anchor | target | verdict | run |",
        "|---|---|---|---|---|---|",
    ]
    for bench, prefix, label in HEADLINES:
        data = _load(bench)
        row = None
        if data is not None:
            row = next((r for r in data["rows"] if str(r[0]).startswith(prefix)), None)
        if row is None:
            lines.append(f"| {label} | (not run: bench/results/{bench}.json) | | | | |")
            continue
        _, ours, base, what, target, verdict = (list(row) + [""] * 6)[:6]
        anchor = f"{_fmt(base)} ({what})" if what else _fmt(base)
        when = data["when"][:10]
        lines.append(f"| {label} | {_fmt(ours)} | {anchor} | {target} | {verdict} | {when} |")
    for path in sorted(RESULTS.glob("bench_conveyor*.json")):
        if path.stem == "bench_conveyor_planning":
            continue
        conveyor = _load(path.stem)
        assert conveyor is not None
        h = conveyor["header"]
        lines += ["", "| " + " | ".join(h) + " |", "|" + "---|" * len(h)]
        lines += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in conveyor["rows"]]
        lines.append("")
        lines.append(f"({conveyor['meta'].get('note', '')}; run {conveyor['when'][:10]})")
    planning = _load("bench_conveyor_planning")
    if planning is not None:
        h = planning["header"]
        lines += ["", "| " + " | ".join(h) + " |", "|" + "---|" * len(h)]
        lines += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in planning["rows"]]
        lines.append("")
        lines.append(f"({planning['meta'].get('note', '')}; run {planning['when'][:10]})")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table())
    sys.exit(0)
