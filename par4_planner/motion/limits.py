"""Limit check of a resolved trajectory: joint position, speed, acceleration and motor torque.

The limits are the robot's joint-limit type, ``JointLimitSet`` (``par4_driver.model.limits``,
re-exported here), the one the driver validates goals against. A rejection names the limit,
the joint, the time and the value, e.g.
``joint_2 speed 60.10 rad/s exceeds 54.90 rad/s at t = 0.0530 s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from par4_driver.errors import PlanningError
from par4_driver.model.limits import JointLimitSet
from par4_planner.motion.trajectory import TrajectorySamples

__all__ = [
    "JointLimitSet",
    "LimitExceeded",
    "LimitViolation",
    "check_limits",
    "require_within_limits",
]


@dataclass(frozen=True, slots=True)
class LimitViolation:
    """The first sample at which one limit is exceeded."""

    limit: str  # "position", "speed", "acceleration", "torque"
    joint: int  # 1..4
    time: float  # [s] from the trajectory start
    value: float
    bound: float
    unit: str

    def message(self) -> str:
        """Human-readable: which limit, which joint, when, by how much."""
        return (
            f"joint_{self.joint} {self.limit} {self.value:.4g} {self.unit} exceeds "
            f"{self.bound:.4g} {self.unit} at t = {self.time:.4f} s"
        )


class LimitExceeded(PlanningError):  # noqa: N818 - reads as the condition, like StopIteration
    """A planned trajectory violates a joint limit; ``violations`` lists the first of each kind."""

    def __init__(self, violations: list[LimitViolation]) -> None:
        self.violations = violations
        super().__init__("trajectory rejected: " + "; ".join(v.message() for v in violations))


def check_limits(
    samples: TrajectorySamples, limits: JointLimitSet, *, tolerance: float = 1e-9
) -> list[LimitViolation]:
    """Return the earliest violation of each limit (empty when the trajectory is within limits)."""
    out: list[LimitViolation] = []
    checks = [
        ("position", samples.q, "rad", None),
        ("speed", np.abs(samples.qd), "rad/s", limits.velocity),
        ("acceleration", np.abs(samples.qdd), "rad/s^2", limits.acceleration),
        ("torque", np.abs(samples.tau), "N m", limits.torque),
    ]
    for name, values, unit, bound in checks:
        if bound is None:
            bad = (values < limits.position_min - tolerance) | (
                values > limits.position_max + tolerance
            )
        else:
            bad = values > bound * (1 + tolerance)
        if np.any(bad):
            k, j = np.argwhere(bad)[0]
            if bound is None:
                lim = (
                    limits.position_min
                    if values[k, j] < limits.position_min
                    else limits.position_max
                )
            else:
                lim = bound
            out.append(
                LimitViolation(
                    name, int(j) + 1, float(samples.t[k]), float(values[k, j]), float(lim), unit
                )
            )
    return out


def require_within_limits(samples: TrajectorySamples, limits: JointLimitSet) -> None:
    """Raise ``LimitExceeded`` naming every exceeded limit (joint, time, value)."""
    violations = check_limits(samples, limits)
    if violations:
        raise LimitExceeded(violations)
