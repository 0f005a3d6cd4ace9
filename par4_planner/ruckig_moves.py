"""Point-to-point moves with Ruckig: homing, recovery, stopping from any state, and baselines.

Ruckig computes time-optimal jerk-limited motion between arbitrary states for independent axes
(synchronised so all axes finish together). Moves in joint space (``joint_move``, ``stop_move``)
and straight-line Cartesian moves (``cartesian_move``: x, y, z, θ synchronised in phase, which
keeps the path a straight line) are offered as ``Trajectory`` objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization
from ruckig import Trajectory as _RuckigTrajectory

from par4_driver.config import Payload
from par4_driver.dynamics import Dynamics
from par4_driver.errors import PlanningError

from .trajectory import CartesianSamples, Trajectory, TrajectorySamples

__all__ = ["AxisLimits", "RuckigJointTrajectory", "cartesian_move", "joint_move", "stop_move"]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AxisLimits:
    """Per-axis speed, acceleration and jerk bounds (scalars apply to every axis)."""

    velocity: float | Sequence[float]
    acceleration: float | Sequence[float]
    jerk: float | Sequence[float]

    def arrays(self, dofs: int) -> tuple[list[float], list[float], list[float]]:
        out = []
        for name, val in (
            ("velocity", self.velocity),
            ("acceleration", self.acceleration),
            ("jerk", self.jerk),
        ):
            arr = np.broadcast_to(np.asarray(val, dtype=float), (dofs,))
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise PlanningError(f"ruckig: {name} limits {arr.tolist()} must be finite and > 0")
            out.append(arr.tolist())
        return out[0], out[1], out[2]


def _state(a: ArrayLike | None, dofs: int, name: str) -> list[float]:
    arr = np.zeros(dofs) if a is None else np.asarray(a, dtype=float)
    if arr.shape != (dofs,) or not np.all(np.isfinite(arr)):
        raise PlanningError(f"ruckig: {name} must be {dofs} finite values, got {np.asarray(a)}")
    return arr.tolist()


def _calculate(inp: InputParameter, dofs: int) -> _RuckigTrajectory:
    traj = _RuckigTrajectory(dofs)
    try:
        result = Ruckig(dofs).calculate(inp, traj)
    except RuntimeError as err:  # ruckig raises on invalid input
        raise PlanningError(f"ruckig rejected the move: {err}") from err
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f"ruckig could not compute the move: {result}")
    return traj


def _ruckig(
    p0: ArrayLike,
    v0: ArrayLike | None,
    a0: ArrayLike | None,
    p1: ArrayLike | None,
    v1: ArrayLike | None,
    limits: AxisLimits,
    dofs: int,
    *,
    velocity_control: bool = False,
    phase_sync: bool = False,
) -> _RuckigTrajectory:
    inp = InputParameter(dofs)
    inp.current_position = _state(p0, dofs, "current position")
    inp.current_velocity = _state(v0, dofs, "current velocity")
    inp.current_acceleration = _state(a0, dofs, "current acceleration")
    vmax, amax, jmax = limits.arrays(dofs)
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


class _RuckigMove(Trajectory):
    """A computed Ruckig trajectory, sampled per axis as (position, velocity, acceleration)."""

    def __init__(
        self, traj: _RuckigTrajectory, dynamics: Dynamics, payload: Payload | None = None
    ):
        self._traj = traj
        self.duration = float(traj.duration)
        self.dynamics = dynamics
        self.payload = payload

    def _pva(self, t: ArrayLike) -> tuple[F64, F64, F64, F64]:
        """Times (clipped) and p, v, a at them, each (n, dofs)."""
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        pva = np.array([self._traj.at_time(float(x)) for x in ts])  # (n, 3, dofs)
        return ts, pva[:, 0], pva[:, 1], pva[:, 2]


class RuckigJointTrajectory(_RuckigMove):
    """A Ruckig move in joint space; poses come from the DGM when sampled."""

    def at_time(self, t: ArrayLike) -> tuple[F64, F64, F64]:
        _, q, qd, qdd = self._pva(t)
        return (q[0], qd[0], qdd[0]) if np.ndim(t) == 0 else (q, qd, qdd)

    def sample_at(self, t: F64, *, check_limits: bool = False) -> TrajectorySamples:
        q, qd, qdd = self.at_time(t)
        kin = self.dynamics.kin
        X = kin.pose_from_joints(q)
        Xd, Xdd = kin.pose_acceleration(X, q, qd, qdd)
        dt = np.gradient(t) if t.size > 1 else np.ones(1)
        Xddd = np.gradient(Xdd, axis=0) / dt[:, None] if t.size > 2 else np.zeros_like(Xdd)
        tau = self.dynamics.torques(X, Xd, Xdd, q, qd, qdd, payload=self.payload)
        return TrajectorySamples(t, X, Xd, Xdd, Xddd, q, qd, qdd, tau)


class RuckigCartesianTrajectory(_RuckigMove):
    """A Ruckig move of the pose X = (x, y, z, θ), resolved into joints by the IGM."""

    def cartesian(self, t: ArrayLike) -> CartesianSamples:
        ts, X, Xd, Xdd = self._pva(t)
        # Ruckig's jerk is piecewise constant; differences of the acceleration recover it
        Xddd = np.gradient(Xdd, ts, axis=0) if ts.size > 2 else np.zeros_like(Xdd)
        return CartesianSamples(ts, X, Xd, Xdd, Xddd)


def joint_move(
    q0: ArrayLike,
    q1: ArrayLike,
    limits: AxisLimits,
    dynamics: Dynamics,
    *,
    qd0: ArrayLike | None = None,
    qdd0: ArrayLike | None = None,
    qd1: ArrayLike | None = None,
) -> RuckigJointTrajectory:
    """Time-optimal jerk-limited joint move from any state (q0, q̇0, q̈0) to (q1, q̇1, 0)."""
    return RuckigJointTrajectory(_ruckig(q0, qd0, qdd0, q1, qd1, limits, 4), dynamics)


def stop_move(
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    limits: AxisLimits,
    dynamics: Dynamics,
    *,
    torque_limit: float | None = None,
    period: float = 1e-3,
    payload: Payload | None = None,
) -> RuckigJointTrajectory:
    """Controlled, jerk-limited stop from any joint state (Ruckig velocity interface → 0).

    With ``torque_limit`` [N·m] the stop is checked against the dynamic model at ``period`` and
    replanned with 20 % less deceleration until every motor torque stays within the limit.

    Raises:
        PlanningError: no stop within the torque limit (e.g. the start state already exceeds it).
    """
    lim = limits
    for _ in range(12):
        traj = RuckigJointTrajectory(
            _ruckig(q, qd, qdd, None, np.zeros(4), lim, 4, velocity_control=True),
            dynamics,
            payload,
        )
        if torque_limit is None:
            return traj
        peak = float(np.abs(traj.sample(period).tau).max())
        if peak <= torque_limit:
            return traj
        acc = np.broadcast_to(np.asarray(lim.acceleration, dtype=float), (4,))
        # never below what the current acceleration needs to be unwound
        acc = np.maximum(0.8 * acc, np.abs(np.asarray(qdd, dtype=float)) + 1e-6)
        lim = AxisLimits(lim.velocity, acc.tolist(), lim.jerk)
    raise PlanningError(
        f"no controlled stop keeps the torques within {torque_limit} N m (peak {peak:.1f} N m)"
    )


def cartesian_move(
    X0: ArrayLike,
    X1: ArrayLike,
    limits: AxisLimits,
    dynamics: Dynamics,
    *,
    Xd0: ArrayLike | None = None,
    Xd1: ArrayLike | None = None,
    payload: Payload | None = None,
) -> RuckigCartesianTrajectory:
    """Straight-line Cartesian move of X = (x, y, z, θ) (phase-synchronised axes)."""
    traj = _ruckig(X0, Xd0, None, X1, Xd1, limits, 4, phase_sync=True)
    return RuckigCartesianTrajectory(traj, dynamics, payload)
