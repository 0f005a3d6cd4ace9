"""Ruckig moves in joint space for the controller: homing and the controlled stop from any state.

Ruckig computes time-optimal jerk-limited motion between arbitrary states for independent axes
(synchronised so all axes finish together). ``JointMove`` is the controller's view of one:
``duration`` [s] and ``at_time(t)`` → (q, q̇, q̈) [rad, rad/s, rad/s²].

Limits: joint moves take the robot's joint-limit type, ``model.limits.JointLimitSet`` (its
velocity, acceleration and jerk; the controller's are ``ControllerParams.stop_limits`` and
``home_limits``). ``AxisLimits`` is Ruckig's own input block, per axis of any space: the
planner's Cartesian baselines (x, y, z, θ) and its torque-checked stop, which lowers the
deceleration of single joints, build on it and ``ruckig_trajectory``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization
from ruckig import Trajectory as RuckigTrajectory

from par4_driver.errors import PlanningError
from par4_driver.model.limits import JointLimitSet

__all__ = [
    "AxisLimits",
    "JointMove",
    "MoveLimits",
    "RuckigTrajectory",
    "joint_move",
    "ruckig_trajectory",
    "stop_move",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AxisLimits:
    """Ruckig's bounds per axis of any space: speed, acceleration, jerk (scalars apply to every
    axis). Units of the axes (joints: rad/s, rad/s², rad/s³; Cartesian: m/s, ... and rad/s ...
    for θ)."""

    velocity: float | Sequence[float]
    acceleration: float | Sequence[float]
    jerk: float | Sequence[float]

    @classmethod
    def of(cls, limits: MoveLimits) -> AxisLimits:
        """The bounds of ``limits`` (a ``JointLimitSet``: its velocity, acceleration, jerk)."""
        if isinstance(limits, AxisLimits):
            return limits
        return cls(limits.velocity, limits.acceleration, limits.jerk)

    def arrays(self, dofs: int) -> tuple[list[float], list[float], list[float]]:
        """Velocity, acceleration and jerk bounds for ``dofs`` axes.

        Raises:
            PlanningError: a bound that is not finite and > 0 (Ruckig needs all three).
        """
        out: list[list[float]] = []
        for name, val in (
            ("velocity", self.velocity),
            ("acceleration", self.acceleration),
            ("jerk", self.jerk),
        ):
            arr = np.broadcast_to(np.asarray(val, dtype=float), (dofs,))
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise PlanningError(f"ruckig: {name} limits {arr.tolist()} must be finite and > 0")
            out.append([float(v) for v in arr])
        return out[0], out[1], out[2]


#: what a joint move is bounded by: the robot's joint-limit type, or per-axis Ruckig bounds
MoveLimits = JointLimitSet | AxisLimits


def _state(a: ArrayLike | None, dofs: int, name: str) -> list[float]:
    arr = np.zeros(dofs) if a is None else np.asarray(a, dtype=float)
    if arr.shape != (dofs,) or not np.all(np.isfinite(arr)):
        raise PlanningError(f"ruckig: {name} must be {dofs} finite values, got {np.asarray(a)}")
    return [float(v) for v in arr]


def _calculate(inp: InputParameter, dofs: int) -> RuckigTrajectory:
    traj = RuckigTrajectory(dofs)
    try:
        result = Ruckig(dofs).calculate(inp, traj)
    except RuntimeError as err:  # ruckig raises on invalid input
        raise PlanningError(f"ruckig rejected the move: {err}") from err
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f"ruckig could not compute the move: {result}")
    return traj


def ruckig_trajectory(
    p0: ArrayLike,
    v0: ArrayLike | None,
    a0: ArrayLike | None,
    p1: ArrayLike | None,
    v1: ArrayLike | None,
    limits: MoveLimits,
    dofs: int,
    *,
    velocity_control: bool = False,
    phase_sync: bool = False,
) -> RuckigTrajectory:
    """One Ruckig trajectory from (p0, v0, a0) to (p1, v1, 0), or to velocity v1 with
    ``velocity_control``; ``phase_sync`` keeps a straight line in the axes' space.

    Raises:
        PlanningError: invalid limits or states, or Ruckig could not compute the move.
    """
    inp = InputParameter(dofs)
    inp.current_position = _state(p0, dofs, "current position")
    inp.current_velocity = _state(v0, dofs, "current velocity")
    inp.current_acceleration = _state(a0, dofs, "current acceleration")
    vmax, amax, jmax = AxisLimits.of(limits).arrays(dofs)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax, amax, jmax
    if velocity_control:
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = _state(v1, dofs, "target velocity")
    else:
        inp.target_position = _state(p1, dofs, "target position")
        inp.target_velocity = _state(v1, dofs, "target velocity")
    if phase_sync:
        inp.synchronization = Synchronization.Phase
    inp.target_acceleration = [0.0] * dofs
    return _calculate(inp, dofs)


class JointMove:
    """A computed Ruckig move of the four joints: ``duration`` [s] and ``at_time``."""

    def __init__(self, traj: RuckigTrajectory) -> None:
        self.ruckig = traj
        self.duration = float(traj.duration)

    def pva(self, t: ArrayLike) -> tuple[F64, F64, F64, F64]:
        """Times (clipped to [0, duration]) and q, q̇, q̈ at them, each (n, 4)."""
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        pva = np.array([self.ruckig.at_time(float(x)) for x in ts])  # (n, 3, dofs)
        return ts, pva[:, 0], pva[:, 1], pva[:, 2]

    def at_time(self, t: ArrayLike) -> tuple[F64, F64, F64]:
        """q, q̇, q̈ at time(s) t [s]: shape (4,) each for a scalar t, else (n, 4)."""
        _, q, qd, qdd = self.pva(t)
        return (q[0], qd[0], qdd[0]) if np.ndim(t) == 0 else (q, qd, qdd)


def joint_move(
    q0: ArrayLike,
    q1: ArrayLike,
    limits: MoveLimits,
    *,
    qd0: ArrayLike | None = None,
    qdd0: ArrayLike | None = None,
    qd1: ArrayLike | None = None,
) -> JointMove:
    """Time-optimal jerk-limited joint move from any state (q0, q̇0, q̈0) to (q1, q̇1, 0)."""
    return JointMove(ruckig_trajectory(q0, qd0, qdd0, q1, qd1, limits, 4))


def stop_move(q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, limits: MoveLimits) -> JointMove:
    """Controlled, jerk-limited stop from any joint state (Ruckig velocity interface → 0)."""
    return JointMove(
        ruckig_trajectory(q, qd, qdd, None, np.zeros(4), limits, 4, velocity_control=True)
    )
