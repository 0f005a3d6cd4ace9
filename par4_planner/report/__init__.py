"""A run report a user can look at (ROS-free): read a run's rosbag2, summarise it, plot it.

``load_run(bag)`` reads the stack's topics into a ``RunData``; ``write_report(run, out_dir)``
writes ``index.html`` (one self-contained page), ``summary.md`` and the PNGs and returns the
``RunSummary``; ``format_summary`` prints it. Command line:
``python -m par4_planner.report BAG [-o report/]``.
"""

from .data import EXPECTED_TOPICS, PickRecord, RunData, WorldRecord, load_run
from .errors import NotABagError, ReportError
from .summary import RunSummary, format_summary, summarize
from .writer import write_report

__all__ = [
    "EXPECTED_TOPICS",
    "NotABagError",
    "PickRecord",
    "ReportError",
    "RunData",
    "RunSummary",
    "WorldRecord",
    "format_summary",
    "load_run",
    "summarize",
    "write_report",
]
