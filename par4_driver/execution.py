"""Joint-trajectory execution core (ROS-free): validation, interpolation, splicing, outputs.

The driver node converts an ExecuteTrajectory goal into a ``JointTrajectoryPlan`` with
``plan_from_points`` (which validates it and raises ``GoalRejected`` with a result code), then
hands it to the ``Controller`` (control.py), which samples it every period.

Interpolation between points follows ros2_controllers: positions only → linear, with velocities
→ cubic Hermite, with accelerations → quintic Hermite. A trajectory whose first point is later
than t = 0 starts from the current desired state; one that starts at t = 0 while the robot moves
is *spliced*: a quintic correction that carries the difference in position, velocity and
acceleration fades out over ``blend_time``, so there is no jump in any of the three.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from .errors import Par4Error

__all__ = [
    "ExecutionLimits",
    "GoalRejected",
    "JointTrajectoryPlan",
    "ResultCode",
    "SplicedTrajectory",
    "plan_from_points",
]

F64 = NDArray[np.float64]
JOINT_NAMES = ("joint_1", "joint_2", "joint_3", "joint_4")


class ResultCode(IntEnum):
    """Result codes of par4_msgs/action/ExecuteTrajectory (same values)."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5
    NON_MONOTONIC_TIME = -6
    LIMIT_VIOLATED = -7
    DISCONTINUOUS_START = -8
    NOT_ACTIVE = -9
    HARDWARE_ERROR = -10
    PREEMPTED = -11
    CANCELED = -12
    STOPPED = -13


class GoalRejected(Par4Error):  # noqa: N818 - names the outcome, as the result codes do
    """A trajectory goal that cannot be executed; ``code`` is its ``ResultCode``."""

    def __init__(self, code: ResultCode, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True, slots=True)
class ExecutionLimits:
    """Joint limits a goal is checked against (SI units, same for all joints)."""

    position_min: float
    position_max: float
    velocity: float
    acceleration: float


@dataclass
class JointTrajectoryPlan:
    """A validated joint trajectory in driver joint order (joint_1..joint_4).

    Attributes:
        t: knot times from the trajectory start [s], strictly increasing, t[0] ≥ 0.
        q, qd, qdd: knots (n, 4) [rad, rad/s, rad/s²]; qd/qdd None when not given.
        effort: feed-forward torques (n, 4) [N·m] or None.
        outputs: (time [s], name, value) sorted by time.
        start: monotonic start time [s] (header.stamp, or now).
        start_now: the goal had no stamp; the controller sets ``start`` when it accepts it.
        path_tolerance, goal_tolerance: per joint [rad]; goal_time_tolerance [s].
    """

    t: F64
    q: F64
    qd: F64 | None
    qdd: F64 | None
    effort: F64 | None
    outputs: list[tuple[float, str, bool]] = field(default_factory=list)
    start: float = 0.0
    start_now: bool = False  # header.stamp was zero: start when the controller takes it
    path_tolerance: F64 = field(default_factory=lambda: np.full(4, 0.05))
    goal_tolerance: F64 = field(default_factory=lambda: np.full(4, 0.005))
    goal_time_tolerance: float = 0.5
    _coef: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def prepend_state(self, q: F64, qd: F64, qdd: F64) -> None:
        """Start from the given state at t = 0 (first knot later than 0)."""
        self._coef = None
        self.t = np.concatenate([[0.0], self.t])
        self.q = np.vstack([q, self.q])
        if self.qd is not None:
            self.qd = np.vstack([qd, self.qd])
        if self.qdd is not None:
            self.qdd = np.vstack([qdd, self.qdd])
        if self.effort is not None:
            self.effort = np.vstack([self.effort[0], self.effort])

    def _coefficients(self) -> tuple[list[float], F64, F64]:
        """Knot times (list), per-segment polynomials in u = (t − t_k)/h_k, (n−1, 6, 4), and
        effort lines (n−1, 2, 4). Linear, cubic or quintic Hermite (by the derivatives given),
        all written as quintics; cached until ``prepend_state``."""
        if self._coef is not None:
            return self._coef
        h = np.diff(self.t)[:, None]
        p0, p1 = self.q[:-1], self.q[1:]
        C = np.zeros((h.size, 6, 4))
        C[:, 0] = p0
        if self.qd is None:  # linear
            C[:, 1] = p1 - p0
        elif self.qdd is None:  # cubic Hermite
            v0, v1 = self.qd[:-1] * h, self.qd[1:] * h
            C[:, 1] = v0
            C[:, 2] = 3 * (p1 - p0) - 2 * v0 - v1
            C[:, 3] = -2 * (p1 - p0) + v0 + v1
        else:  # quintic Hermite
            v0, v1 = self.qd[:-1] * h, self.qd[1:] * h
            a0, a1 = self.qdd[:-1] * h * h, self.qdd[1:] * h * h
            C[:, 1] = v0
            C[:, 2] = a0 / 2
            C[:, 3] = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
            C[:, 4] = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
            C[:, 5] = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        E = np.zeros((h.size, 2, 4))
        if self.effort is not None:
            E[:, 0] = self.effort[:-1]
            E[:, 1] = self.effort[1:] - self.effort[:-1]
        self._coef = (self.t.tolist(), C, E)
        return self._coef

    def sample(self, tau: F64 | float) -> tuple[F64, F64, F64, F64]:
        """q, q̇, q̈, effort at trajectory times tau (clipped); arrays (n, 4) or (4,).

        A scalar time (the control loop's call, once per period) takes a short path: one
        bisection and one (3, 6) × (6, 4) product.
        """
        scalar = np.ndim(tau) == 0
        if self.t.size == 1:  # a single point (before prepend_state): hold it
            rows = np.zeros(1 if scalar else np.size(tau), dtype=int)
            q = self.q[rows]
            qd = np.zeros_like(q) if self.qd is None else self.qd[rows]
            qdd = np.zeros_like(q) if self.qdd is None else self.qdd[rows]
            eff = np.zeros_like(q) if self.effort is None else self.effort[rows]
            return (q[0], qd[0], qdd[0], eff[0]) if scalar else (q, qd, qdd, eff)
        tt, C, E = self._coefficients()
        if scalar:
            x = min(max(float(tau), tt[0]), tt[-1])
            k = min(max(bisect.bisect_right(tt, x) - 1, 0), len(tt) - 2)
            h = tt[k + 1] - tt[k]
            u = (x - tt[k]) / h
            u2, u3 = u * u, u * u * u
            M = np.array(
                [
                    [1.0, u, u2, u3, u2 * u2, u2 * u3],
                    [0.0, 1.0 / h, 2 * u / h, 3 * u2 / h, 4 * u3 / h, 5 * u2 * u2 / h],
                    [0.0, 0.0, 2 / h**2, 6 * u / h**2, 12 * u2 / h**2, 20 * u3 / h**2],
                ]
            )
            q, qd, qdd = M @ C[k]
            return q, qd, qdd, E[k, 0] + u * E[k, 1]
        t = np.clip(np.atleast_1d(np.asarray(tau, dtype=float)), tt[0], tt[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        h = (self.t[k + 1] - self.t[k])[:, None]
        u = (t - self.t[k])[:, None] / h
        powers = u ** np.arange(6)  # (n, 6)
        n = np.arange(6)
        d1 = np.zeros_like(powers)
        d1[:, 1:] = n[1:] * powers[:, :-1] / h
        d2 = np.zeros_like(powers)
        d2[:, 2:] = n[2:] * (n[2:] - 1) * powers[:, :-2] / h**2
        Ck = C[k]
        q = np.einsum("ni,nij->nj", powers, Ck)
        qd = np.einsum("ni,nij->nj", d1, Ck)
        qdd = np.einsum("ni,nij->nj", d2, Ck)
        return q, qd, qdd, E[k, 0] + u * E[k, 1]


def _arr(points: list[list[float]], name: str, n: int, required: bool) -> F64 | None:
    if not points or all(len(p) == 0 for p in points):
        if required:
            raise GoalRejected(ResultCode.INVALID_GOAL, f"every point needs {name}")
        return None
    lens = {len(p) for p in points}
    if lens != {n}:
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"{name}: every point needs {n} values (one per joint), got lengths {sorted(lens)}",
        )
    arr = np.asarray(points, dtype=float)
    if not np.all(np.isfinite(arr)):
        k, j = np.argwhere(~np.isfinite(arr))[0]
        raise GoalRejected(
            ResultCode.INVALID_GOAL, f"{name} of point {k}, joint index {j} is {arr[k, j]}"
        )
    return arr


def plan_from_points(
    joint_names: list[str],
    times: list[float],
    positions: list[list[float]],
    velocities: list[list[float]],
    accelerations: list[list[float]],
    efforts: list[list[float]],
    limits: ExecutionLimits,
    *,
    outputs: list[tuple[float, str, bool]] = (),
    known_outputs: tuple[str, ...] = (),
) -> JointTrajectoryPlan:
    """Validate a goal and build its plan in driver joint order.

    Raises:
        GoalRejected: with INVALID_JOINTS (names missing/duplicated/unknown), INVALID_GOAL (empty,
            sizes, NaN, unknown output), NON_MONOTONIC_TIME, LIMIT_VIOLATED — the message says
            which point, joint and value.
    """
    if not times:
        raise GoalRejected(ResultCode.INVALID_GOAL, "the trajectory has no points")
    if sorted(joint_names) != sorted(JOINT_NAMES) or len(set(joint_names)) != len(joint_names):
        raise GoalRejected(
            ResultCode.INVALID_JOINTS,
            f"joint names {list(joint_names)} must be exactly {list(JOINT_NAMES)} (any order)",
        )
    t = np.asarray(times, dtype=float)
    if not np.all(np.isfinite(t)) or t[0] < 0:
        raise GoalRejected(ResultCode.INVALID_GOAL, f"time_from_start {t.tolist()} must be >= 0")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise GoalRejected(
            ResultCode.NON_MONOTONIC_TIME,
            f"time_from_start must increase strictly: point {k} at {t[k]:.6f} s follows "
            f"point {k - 1} at {t[k - 1]:.6f} s",
        )
    order = [joint_names.index(name) for name in JOINT_NAMES]
    q = _arr(positions, "positions", 4, True)[:, order]
    qd = _arr(velocities, "velocities", 4, False)
    qdd = _arr(accelerations, "accelerations", 4, False)
    eff = _arr(efforts, "efforts", 4, False)
    qd = None if qd is None else qd[:, order]
    qdd = None if qdd is None else qdd[:, order]
    eff = None if eff is None else eff[:, order]
    if qdd is not None and qd is None:
        raise GoalRejected(ResultCode.INVALID_GOAL, "accelerations given without velocities")
    checks = [("position", q, limits.position_min, limits.position_max, "rad")]
    if qd is not None:
        checks.append(("velocity", qd, -limits.velocity, limits.velocity, "rad/s"))
    if qdd is not None:
        checks.append(("acceleration", qdd, -limits.acceleration, limits.acceleration, "rad/s^2"))
    for name, arr, lo, hi, unit in checks:
        out = (arr < lo - 1e-9) | (arr > hi + 1e-9)
        if np.any(out):
            k, j = np.argwhere(out)[0]
            raise GoalRejected(
                ResultCode.LIMIT_VIOLATED,
                f"point {k} (t = {t[k]:.4f} s): {JOINT_NAMES[j]} {name} {arr[k, j]:.5g} {unit} "
                f"outside [{lo:.5g}, {hi:.5g}]",
            )
    outs = sorted((float(tt), str(nm), bool(v)) for tt, nm, v in outputs)
    for tt, nm, _ in outs:
        if nm not in known_outputs:
            raise GoalRejected(
                ResultCode.INVALID_GOAL,
                f"unknown output '{nm}' (configured outputs: {list(known_outputs)})",
            )
        if not 0 <= tt <= t[-1] + 1e-9:
            raise GoalRejected(
                ResultCode.INVALID_GOAL,
                f"output '{nm}' at {tt:.4f} s is outside the trajectory [0, {t[-1]:.4f}] s",
            )
    plan = JointTrajectoryPlan(t, q, qd, qdd, eff, outs)
    # dense check of the interpolated motion (the knots alone can hide an overshoot)
    ts = np.linspace(t[0], t[-1], max(int((t[-1] - t[0]) * 1000) + 2, 2))
    qs, qds, _, _ = plan.sample(ts)
    for name, arr, lo, hi, unit in (
        ("position", qs, limits.position_min, limits.position_max, "rad"),
        ("velocity", qds, -limits.velocity, limits.velocity, "rad/s"),
    ):
        out = (arr < lo - 1e-6) | (arr > hi + 1e-6)
        if np.any(out):
            k, j = np.argwhere(out)[0]
            raise GoalRejected(
                ResultCode.LIMIT_VIOLATED,
                f"interpolated {JOINT_NAMES[j]} {name} {arr[k, j]:.5g} {unit} at t = "
                f"{ts[k]:.4f} s outside [{lo:.5g}, {hi:.5g}]",
            )
    return plan


def _fade_coefficients(d0: F64, v0: F64, a0: F64, T: float) -> tuple[F64, F64, F64]:
    """c3, c4, c5 of e = d0 + v0 τ + a0 τ²/2 + c3 τ³ + c4 τ⁴ + c5 τ⁵ with e = ė = ë = 0 at T."""
    T2 = T * T
    c3 = (-20 * d0 - 12 * v0 * T - 3 * a0 * T2) / (2 * T2 * T)
    c4 = (30 * d0 + 16 * v0 * T + 3 * a0 * T2) / (2 * T2 * T2)
    c5 = (-12 * d0 - 6 * v0 * T - a0 * T2) / (2 * T2 * T2 * T)
    return c3, c4, c5


def _quintic_fade(d0: F64, v0: F64, a0: F64, T: float, tau: float) -> tuple[F64, F64, F64]:
    """e(τ) with e(0) = d0, ė(0) = v0, ë(0) = a0 and e = ė = ë = 0 at τ = T (τ ≥ T → 0)."""
    if tau >= T:
        z = np.zeros_like(d0)
        return z, z, z
    c3, c4, c5 = _fade_coefficients(d0, v0, a0, T)
    e = d0 + v0 * tau + a0 * tau**2 / 2 + c3 * tau**3 + c4 * tau**4 + c5 * tau**5
    ed = v0 + a0 * tau + 3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4
    edd = a0 + 6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3
    return e, ed, edd


class SplicedTrajectory:
    """A plan plus an optional fading correction that joins it to the motion in progress."""

    def __init__(
        self,
        plan: JointTrajectoryPlan,
        splice_state: tuple[F64, F64, F64] | None = None,
        splice_time: float = 0.0,
        blend_time: float = 0.05,
    ) -> None:
        self.plan = plan
        self.splice_time = splice_time
        self.blend = 0.0
        self.delta = None
        if splice_state is not None:
            tau = splice_time - plan.start
            q, qd, qdd, _ = plan.sample(tau)
            cq, cqd, cqdd = splice_state
            self.delta = (cq - q, cqd - qd, cqdd - qdd)
            self.blend = min(blend_time, max(plan.duration - tau, 1e-3))

    def sample(self, now: float) -> tuple[F64, F64, F64, F64]:
        """Desired q, q̇, q̈ and feed-forward effort at monotonic time ``now``."""
        q, qd, qdd, eff = self.plan.sample(now - self.plan.start)
        if self.delta is not None:
            e, ed, edd = _quintic_fade(*self.delta, self.blend, now - self.splice_time)
            q, qd, qdd = q + e, qd + ed, qdd + edd
        return q, qd, qdd, eff

    def peak_correction_acceleration(self) -> float:
        """Largest |ë| of the splice correction [rad/s²] (0 without splice)."""
        if self.delta is None:
            return 0.0
        # ë(τ) = a0 + 6 c3 τ + 12 c4 τ² + 20 c5 τ³ on [0, T], at 50 points for all joints at once
        a0 = self.delta[2]
        c3, c4, c5 = _fade_coefficients(*self.delta, self.blend)
        tau = np.linspace(0.0, self.blend, 50)[:, None]
        edd = a0 + tau * (6 * c3 + tau * (12 * c4 + 20 * c5 * tau))
        return float(np.abs(edd).max())
