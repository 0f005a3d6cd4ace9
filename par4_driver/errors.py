"""The par4 error hierarchy: every failure the stack raises on purpose is a ``Par4Error``."""

from __future__ import annotations

__all__ = ["ConfigError", "HardwareError", "KinematicsError", "Par4Error", "PlanningError"]


class Par4Error(Exception):
    """Base class of all par4 errors."""


class ConfigError(Par4Error, ValueError):
    """A configuration file or parameter is malformed; the message names key, value and rule."""


class KinematicsError(Par4Error, ValueError):
    """A pose or joint vector is invalid, unreachable or outside limits, or the DGM failed."""


class PlanningError(Par4Error):
    """A motion could not be planned, or a planned motion violates a limit."""


class InvalidMotionRequest(PlanningError, ValueError):  # noqa: N818 - names the condition
    """A planning request with invalid values (NaN, wrong sizes, a missing parameter)."""


class UnreachablePose(PlanningError):  # noqa: N818 - names the condition
    """A start or goal pose outside the workspace or the joint limits."""


class HardwareError(Par4Error):
    """A hardware plugin is missing, broken, or reported a fault."""
