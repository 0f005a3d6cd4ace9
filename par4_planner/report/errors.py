"""Errors of the run report: a path that is no bag, a bag that cannot be read."""

from __future__ import annotations

from par4_driver.errors import Par4Error

__all__ = ["NotABagError", "ReportError"]


class ReportError(Par4Error):
    """A run report could not be built; the message names the path and the cause."""


class NotABagError(ReportError, ValueError):
    """The path given is not a readable rosbag2 directory (or file)."""
