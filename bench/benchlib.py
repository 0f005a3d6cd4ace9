"""The bench convention: each benchmark prints a table (our figure beside its baseline, from the
same run) and writes the same rows as JSON to ``bench/results/<name>.json`` (git-ignored)."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def report(
    name: str, header: Sequence[str], rows: Sequence[Sequence[object]], **meta: object
) -> Path:
    """Print ``rows`` as a table under ``header`` (and ``meta["note"]``), save them as JSON and
    return its path."""
    cells = [[_fmt(c) for c in header]] + [[_fmt(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    print(f"\n## {name}")
    for k, row in enumerate(cells):
        print(
            "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(row, widths, strict=True))
            )
        )
        if k == 0:
            print("  ".join("-" * w for w in widths))
    if "note" in meta:
        print(f"  note: {meta['note']}")
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f"{name}.json"
    payload = {
        "name": name,
        "when": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "machine": {"python": platform.python_version(), "cpu": platform.processor()},
        "header": list(header),
        "rows": [list(r) for r in rows],
        "meta": meta,
    }
    out.write_text(json.dumps(payload, indent=2, default=str))
    return out


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def timeit(fn: Callable[[], object], *, repeat: int = 7, number: int = 1) -> list[float]:
    """Return ``repeat`` wall times [s] of ``number`` calls of ``fn`` each (after one warm-up)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return times
