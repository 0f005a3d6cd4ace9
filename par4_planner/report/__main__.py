"""``python -m par4_planner.report BAG [-o report/]``: write a run's report, print its summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .data import load_run
from .errors import ReportError
from .summary import format_summary
from .writer import write_report


def main(argv: list[str] | None = None) -> int:
    """Write the report of the bag given and print the summary; 2 on a bag that cannot be read."""
    ap = argparse.ArgumentParser(
        prog="report", description="Write the report of a recorded par4 run (a rosbag2)."
    )
    ap.add_argument("bag", type=Path, help="rosbag2 directory of the run")
    ap.add_argument(
        "-o",
        "--out",
        type=Path,
        default=Path("report"),
        help="report directory (default: report/)",
    )
    args = ap.parse_args(argv)
    try:
        run = load_run(args.bag)
    except ReportError as err:
        print(f"report: {err}", file=sys.stderr)
        return 2
    summary = write_report(run, args.out)
    print(format_summary(summary))
    print(f"report: {args.out / 'index.html'} (and summary.md, the PNGs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
