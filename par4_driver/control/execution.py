"""Joint-trajectory execution core (ROS-free): validation, interpolation, splicing, outputs.

The driver node converts an ExecuteTrajectory goal into a ``JointTrajectoryPlan`` with
``plan_from_points`` (which validates it and raises ``GoalRejected`` with a result code), then
hands it to the ``Controller`` (control.py), which samples it every period.

Interpolation between points follows ros2_controllers: positions only → linear, with velocities
→ cubic Hermite, with accelerations → quintic Hermite. A trajectory whose first point is later
than t = 0 starts from the current desired state (a lead-in segment, checked like the rest);
one that starts at t = 0 while the robot moves is *spliced*: a quintic correction that carries
the difference in position, velocity and acceleration fades out over ``blend_time``, so there
is no jump in any of the three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from par4_driver.errors import Par4Error
from par4_driver.model.config import JOINT_NAMES

__all__ = [
    "ExecutionLimits",
    "GoalRejected",
    "JointTrajectoryPlan",
    "ResultCode",
    "SplicedTrajectory",
    "check_tolerances",
    "plan_from_points",
]

F64 = NDArray[np.float64]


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
    LATE_START = -14


class GoalRejected(Par4Error):  # noqa: N818 - names the outcome, as the result codes do
    """A trajectory goal that cannot be executed; ``code`` is its ``ResultCode``."""

    def __init__(self, code: ResultCode, message: str) -> None:
        super().__init__(_short(message))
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
    """A validated joint trajectory in driver joint order (chains 1..4).

    Attributes:
        t: knot times from the trajectory start [s], strictly increasing, t[0] ≥ 0.
        q, qd, qdd: knots (n, 4) [rad, rad/s, rad/s²]; qd/qdd None when not given.
        effort: feed-forward torques (n, 4) [N·m] or None.
        outputs: (time [s], name, value) sorted by time.
        start: monotonic start time [s] (header.stamp, or now).
        start_now: the goal had no stamp; the controller sets ``start`` when it accepts it.
        path_tolerance, goal_tolerance: per joint [rad]; goal_time_tolerance [s].
        start_tolerance: the most the start may slip past the stamp [s] (inf: no bound).
        lead: the move from the robot's state to the first point when t[0] > 0 (a two-point
            plan on [0, t[0]], set by ``set_lead_in`` at activation; O(1), the knots stay).
        checked: ``MotionChecker.check_plan`` passed (the controller checks unchecked plans).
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
    start_tolerance: float = math.inf  # how far ``start`` may slip past the stamp [s]
    lead: JointTrajectoryPlan | None = None
    checked: bool = False
    _coef: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def ends_at_speed(self) -> bool:
        """The last point has a non-zero velocity (a hand-over; alone, a controlled stop)."""
        return self.qd is not None and bool(np.abs(self.qd[-1]).max() > 1e-6)

    def set_lead_in(self, q: F64, qd: F64, qdd: F64) -> None:
        """Start from the state (q, q̇, q̈) at t = 0 when the first knot is later than 0.

        The lead-in uses the plan's own interpolation (linear, cubic or quintic by the
        derivatives the points give) and is kept apart from the knots, so this is O(1)
        whatever the plan's size (it runs in the control loop at activation).
        """

        def two(a: F64 | None, first: F64) -> F64 | None:
            return None if a is None else np.vstack([first, a[0]])

        self.lead = JointTrajectoryPlan(
            np.array([0.0, float(self.t[0])]),
            np.vstack([q, self.q[0]]),
            two(self.qd, qd),
            two(self.qdd, qdd),
            two(self.effort, self.effort[0] if self.effort is not None else np.zeros(4)),
        )
        self.lead._coefficients()

    def _coefficients(self) -> tuple[F64, F64, F64]:
        """Knot times, per-segment polynomials in u = (t − t_k)/h_k, (n−1, 6, 4), and effort
        lines (n−1, 2, 4). Linear, cubic or quintic Hermite (by the derivatives given), all
        written as quintics; computed once (the node computes them before the loop gets the
        plan)."""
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
        self._coef = (self.t, C, E)
        return self._coef

    def sample(self, tau: F64 | float) -> tuple[F64, F64, F64, F64]:
        """q, q̇, q̈, effort at trajectory times tau (clipped); arrays (n, 4) or (4,).

        Before the first knot the lead-in is sampled when there is one. A scalar time (the
        control loop's call, once per period) takes a short path: one binary search and one
        (3, 6) × (6, 4) product. After the last point of a positions-only (linear) plan the
        speed is zero: the set-point holds the last point.
        """
        if np.ndim(tau) == 0:
            x = float(tau)
            if self.lead is not None and x < self.t[0]:
                return self.lead.sample(x)
            return self._sample_scalar(x)
        t = np.atleast_1d(np.asarray(tau, dtype=float))
        out = self._sample_vector(t)
        if self.lead is not None:
            early = t < self.t[0]
            if np.any(early):
                lead = self.lead._sample_vector(t[early])
                for a, b in zip(out, lead, strict=True):
                    a[early] = b
        return out

    def _hold_last(self, n: int | None) -> tuple[F64, F64, F64, F64]:
        """The state after the end (or of a single point): last point, at rest if linear."""
        q = self.q[-1]
        qd = np.zeros(4) if self.qd is None else self.qd[-1]
        qdd = np.zeros(4) if self.qdd is None else self.qdd[-1]
        eff = np.zeros(4) if self.effort is None else self.effort[-1]
        if n is None:
            return q.copy(), qd.copy(), qdd.copy(), eff.copy()
        return tuple(np.repeat(a[None], n, axis=0) for a in (q, qd, qdd, eff))

    def _sample_scalar(self, x: float) -> tuple[F64, F64, F64, F64]:
        if self.t.size == 1 or x >= self.t[-1]:
            return self._hold_last(None)
        tt, C, E = self._coefficients()
        x = max(x, float(tt[0]))
        k = min(max(int(np.searchsorted(tt, x, side="right")) - 1, 0), tt.size - 2)
        t0 = float(tt[k])
        h = float(tt[k + 1]) - t0
        u = (x - t0) / h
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

    def _sample_vector(self, t: F64) -> tuple[F64, F64, F64, F64]:
        if self.t.size == 1:
            return self._hold_last(t.size)
        tt, C, E = self._coefficients()
        after = t >= tt[-1]
        t = np.clip(t, tt[0], tt[-1])
        k = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2)
        h = (tt[k + 1] - tt[k])[:, None]
        u = (t - tt[k])[:, None] / h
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
        eff = E[k, 0] + u * E[k, 1]
        if np.any(after):
            for a, b in zip((q, qd, qdd, eff), self._hold_last(None), strict=True):
                a[after] = b
        return q, qd, qdd, eff


#: longest error message a goal gets back (a 200k-point goal must not return megabytes)
MAX_MESSAGE = 600


def _short(text: str, limit: int = MAX_MESSAGE) -> str:
    return text if len(text) <= limit else text[: limit - 5] + " ..."


def _arr(points: list[list[float]], name: str, n: int, required: bool, t: F64) -> F64 | None:
    if not points or all(len(p) == 0 for p in points):
        if required:
            raise GoalRejected(ResultCode.INVALID_GOAL, f"every point needs {name}")
        return None
    lens = [len(p) for p in points]
    bad = [k for k, m in enumerate(lens) if m != n]
    if bad:
        k = bad[0]
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"{name}: every point needs {n} values (one per joint); point {k} (t = {t[k]:.4f} s) "
            f"has {lens[k]} ({len(bad)} point(s) wrong)",
        )
    arr = np.asarray(points, dtype=float)
    if not np.all(np.isfinite(arr)):
        k, j = np.argwhere(~np.isfinite(arr))[0]
        raise GoalRejected(
            ResultCode.INVALID_GOAL, f"{name} of point {k}, joint index {j} is {arr[k, j]}"
        )
    return arr


def check_tolerances(path: F64, goal: F64, goal_time: float) -> None:
    """Goal tolerances: 4 finite values > 0 each [rad], goal time tolerance finite ≥ 0 [s].

    Raises:
        GoalRejected: INVALID_GOAL naming the tolerance (a NaN path tolerance would silently
            switch path supervision off: it is refused, never ignored).
    """
    for name, arr in (("path_tolerance", path), ("goal_tolerance", goal)):
        if arr.shape != (4,):
            raise GoalRejected(ResultCode.INVALID_GOAL, f"{name} needs 4 values or none")
        bad = ~(np.isfinite(arr) & (arr > 0))
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise GoalRejected(
                ResultCode.INVALID_GOAL,
                f"{name}[{j}] = {arr[j]}: every tolerance must be a finite value > 0 rad "
                "(or leave the list empty for the driver's defaults)",
            )
    if not (math.isfinite(goal_time) and goal_time >= 0):
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"goal_time_tolerance = {goal_time} s: must be >= 0 (0 = the driver's default)",
        )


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
    names: tuple[str, ...] = JOINT_NAMES,
    max_points: int = 100_000,
    max_duration: float = 600.0,
) -> JointTrajectoryPlan:
    """Validate a goal's points and build its plan in driver joint order.

    ``names`` are the ROS names of chains 1..4 (driver parameter ``joint_names``); the goal
    may list them in any order. The size caps come first, so a hostile goal costs nothing.
    The interpolated motion is checked by ``MotionChecker.check_plan`` (validation.py).

    Raises:
        GoalRejected: with INVALID_JOINTS (names missing/duplicated/unknown), INVALID_GOAL (empty,
            too many points or too long, sizes, NaN, unknown output), NON_MONOTONIC_TIME,
            LIMIT_VIOLATED — the message says which point, joint and value.
    """
    if not times:
        raise GoalRejected(ResultCode.INVALID_GOAL, "the trajectory has no points")
    if len(times) > max_points:
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"{len(times)} points: a goal has at most max_points = {max_points} (driver "
            "parameter); split the motion into goals queued back to back",
        )
    jn = list(joint_names)
    if sorted(jn) != sorted(names) or len(set(jn)) != len(jn):
        raise GoalRejected(
            ResultCode.INVALID_JOINTS,
            _short(f"joint names {jn} must be exactly {list(names)} (any order)"),
        )
    t = np.asarray(times, dtype=float)
    bad = np.flatnonzero(~(np.isfinite(t) & (t >= 0)))
    if bad.size:
        k = int(bad[0])
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"time_from_start of point {k} is {t[k]} s: must be finite and >= 0",
        )
    if t[-1] > max_duration:
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"the trajectory lasts {t[-1]:.6g} s: a goal lasts at most max_duration = "
            f"{max_duration:g} s (driver parameter)",
        )
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise GoalRejected(
            ResultCode.NON_MONOTONIC_TIME,
            f"time_from_start must increase strictly: point {k} at {t[k]:.6f} s follows "
            f"point {k - 1} at {t[k - 1]:.6f} s",
        )
    order = [jn.index(name) for name in names]
    q = _arr(positions, "positions", 4, True, t)[:, order]
    qd = _arr(velocities, "velocities", 4, False, t)
    qdd = _arr(accelerations, "accelerations", 4, False, t)
    eff = _arr(efforts, "efforts", 4, False, t)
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
                f"point {k} (t = {t[k]:.4f} s): {names[j]} {name} {arr[k, j]:.5g} {unit} "
                f"outside [{lo:.5g}, {hi:.5g}]",
            )
    outs = sorted((float(tt), str(nm), bool(v)) for tt, nm, v in outputs)
    for tt, nm, _ in outs:
        if nm not in known_outputs:
            raise GoalRejected(
                ResultCode.INVALID_GOAL,
                _short(f"unknown output '{nm}' (configured outputs: {list(known_outputs)})"),
            )
        if not 0 <= tt <= t[-1] + 1e-9:
            raise GoalRejected(
                ResultCode.INVALID_GOAL,
                f"output '{nm}' at {tt:.4f} s is outside the trajectory [0, {t[-1]:.4f}] s",
            )
    return JointTrajectoryPlan(t, q, qd, qdd, eff, outs)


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
