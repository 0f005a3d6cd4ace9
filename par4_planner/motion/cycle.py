"""Plan one pick-and-place motion: path + time law + IGM + torques + limit check.

``plan_move`` is the call a planner node makes many times per second. Poses are given as
(x, y, z, tool yaw) [m, m, m, rad] in the base frame; the plate angle follows from the amplifier
(tool yaw = (−1)^α ρ θ) with the shortest tool turn that keeps θ in its range.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike

from par4_driver.control.moves import AxisLimits
from par4_driver.errors import (
    InvalidMotionRequest,
    KinematicsError,
    PlanningError,
    UnreachablePose,
)
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.kinematics import _four
from par4_driver.model.robot import DynamicModel, robot_dynamics
from par4_planner.motion.limits import JointLimitSet, require_within_limits
from par4_planner.motion.paths import (
    CompositePath,
    cycle_path,
    half_ellipse_path,
    plate_angle_change,
)
from par4_planner.motion.ruckig_moves import cartesian_move
from par4_planner.motion.timelaws import SineRampLaw, TimeLaw, adaptive_law_on_path
from par4_planner.motion.topp import ToppLimits, time_optimal_law, torque_minimal_law
from par4_planner.motion.trajectory import PathTrajectory, Trajectory, TrajectorySamples

__all__ = [
    "Law",
    "MoveOptions",
    "PathShape",
    "PlannedMove",
    "adaptive_law_for",
    "plan_move",
    "plan_trajectory",
]


class Law(str, Enum):
    """Time laws (and their path) offered by the planner."""

    ADAPTIVE = "adaptive"  # clothoids + adaptive constant-jerk law (§4.1.3.2)
    TIME_OPTIMAL = "time_optimal"  # clothoids + time-optimal law (topp.py)
    SINE_RAMP = "sine_ramp"  # half ellipse + sine/ramp (baseline, (4.6)–(4.7), annex I)
    RUCKIG = "ruckig"  # straight Cartesian lines with stops, Ruckig (baseline)
    # the smallest peak torque in a given time (``duration``): topp.torque_minimal_law
    TORQUE_MINIMAL = "torque_minimal"


class PathShape(str, Enum):
    """The geometric path of a move (``MoveOptions.path``)."""

    CLOTHOID = "clothoid"  # straight lines joined by clothoid corners (§4.1.3.1)
    HALF_ELLIPSE = "half_ellipse"  # the baseline's half ellipse (4.6)


@dataclass(frozen=True, slots=True)
class MoveOptions:
    """How to plan a move. SI units.

    Attributes:
        law: the time law.
        rise: h1, vertical straight before each corner [m]; corner: h2, corner size [m].
        a_max: Cartesian acceleration bound incl. centripetal [m/s²] (time-optimal, Ruckig), the
            straight-line acceleration a₃ and the corner bound of (4.18) (adaptive), the
            curvilinear acceleration (sine/ramp).
        j_max: jerk bound [m/s³]: time-optimal and torque-minimal laws: the path jerk |s⃛| (the
            tool's Cartesian jerk can be several times larger below 5e4: see
            ``cartesian_jerk_max``); Ruckig: per axis.
        cartesian_jerk_max: time-optimal law only: also bound the tool's Cartesian jerk ‖x⃛‖
            [m/s³] (None: not bounded; costs a search over the path-jerk bound, ~0.3 s).
        v_max: cruise speed [m/s] (sine/ramp k_v, Ruckig).
        corner_speed_factor: v₂ = factor √(a_max r_min) (adaptive law, (4.18) needs < 1).
        duration: sine/ramp: stretch the law to this duration [s] (equal-time comparisons);
            torque-minimal: the duration to meet (required).
        path: the path shape (None: half ellipse for sine/ramp, clothoids otherwise; Ruckig
            moves are straight lines).
        period: control period of the resolved samples [s].
        check_limits: reject motions beyond joint position/speed/acceleration/torque limits.
        torque_limit: motor torque bound [N·m] (default: the drives' peak rating).
        topp_step: time-optimal law: grid step in s [m] (``time_optimal_law``'s ds). A
            coarser grid plans faster and slightly slower motions (the law is checked against
            the limits exactly between the nodes either way): 4e-3 instead of 2e-3 cuts the
            planning time by a fifth (10.7 against 12.8 ms CPU per conveyor cycle, p50) and
            lengthens the cycle by 0.3 % (419.3 against 418.2 ms)
            (``bench/bench_conveyor.py --planning``).
    """

    law: Law = Law.TIME_OPTIMAL
    rise: float = 0.0
    corner: float = 0.025
    a_max: float = 150.0
    j_max: float = 1e5
    v_max: float = 10.0
    corner_speed_factor: float = 0.95
    duration: float | None = None
    period: float = 1e-3
    check_limits: bool = True
    torque_limit: float | None = None
    cartesian_jerk_max: float | None = None
    path: PathShape | None = None
    topp_step: float = 2e-3

    def __post_init__(self) -> None:
        try:
            Law(self.law)
            if self.path is not None:
                PathShape(self.path)
        except ValueError as err:
            raise InvalidMotionRequest(f"move options: {err}") from err
        if not isinstance(self.check_limits, bool):
            raise InvalidMotionRequest(f"check_limits {self.check_limits!r} must be a bool")
        # (name, value, lowest, highest, unit): every bound keeps the motion and its samples
        # of a sane size (an a_max of 1e-12 hung the planner, a period of 0.5 s hid a limit
        # breach between its samples, a duration of -1 s was squared into 1 s)
        for name, value, lo, hi, unit in (
            ("rise", self.rise, 0.0, 1.0, "m"),
            ("corner", self.corner, 0.0, 1.0, "m"),
            ("a_max", self.a_max, 1e-2, 1e4, "m/s²"),
            ("j_max", self.j_max, 1.0, 1e9, "m/s³"),
            ("v_max", self.v_max, 1e-3, 100.0, "m/s"),
            ("corner_speed_factor", self.corner_speed_factor, 1e-3, 1.0, ""),
            ("period", self.period, 1e-5, MAX_PERIOD, "s"),
            ("duration", self.duration, 1e-3, 600.0, "s"),
            ("torque_limit", self.torque_limit, 0.0, math.inf, "N·m"),
        ):
            if value is None and name in ("duration", "torque_limit"):
                continue
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and lo <= value <= hi):  # type: ignore[arg-type,operator]
                rng = f"in [{lo:g}, {hi:g}]" if math.isfinite(hi) else f"finite and >= {lo:g}"
                raise InvalidMotionRequest(
                    f"{name} {value!r}{' ' + unit if unit else ''} must be {rng}"
                )
        if self.torque_limit is not None and not self.torque_limit > 0:
            raise InvalidMotionRequest(f"torque_limit {self.torque_limit} N·m must be > 0")
        if self.corner_speed_factor >= 1.0:
            raise InvalidMotionRequest(
                f"corner_speed_factor {self.corner_speed_factor} must be < 1 ((4.18))"
            )
        if not (math.isfinite(self.topp_step) and 1e-5 <= self.topp_step <= 0.05):
            raise InvalidMotionRequest(
                f"topp_step {self.topp_step} m must be in [1e-5, 0.05] (the law's grid step)"
            )


#: the longest sample period a move may ask for [s]: the driver interpolates between samples,
#: and the limits are checked at them
MAX_PERIOD = 0.01
#: the limits are also checked at this period or finer [s] (``limit_check``): a move shorter
#: than a few periods was checked only at its two ends, at rest, and a 3.6 µs move at
#: 1.5e6 rad/s went through
CHECK_PERIOD = 1e-3


def limit_check(traj: Trajectory, samples: TrajectorySamples, limits: JointLimitSet) -> None:
    """``require_within_limits`` on ``samples``, and on a finer sampling of ``traj`` when the
    samples are coarser than ``CHECK_PERIOD`` or fewer than 20 over the motion."""
    require_within_limits(samples, limits)
    period = float(samples.t[1] - samples.t[0]) if samples.t.size > 1 else traj.duration
    fine = min(CHECK_PERIOD, traj.duration / 20)
    if fine < period * (1 - 1e-9) and traj.duration > 0:
        require_within_limits(traj.sample(fine), limits)


@dataclass(frozen=True)
class PlannedMove:
    """A planned motion with its resolved samples and planning statistics."""

    law: Law
    trajectory: Trajectory
    samples: TrajectorySamples
    planning_time: float  # [s] wall time of plan_move

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def summary(self) -> dict[str, float]:
        """Peak figures (exact: ``Trajectory.peaks``, not the 1 ms samples): duration, Cartesian
        acceleration/jerk/speed, joint speed, torques, and the planning time."""
        p = self.trajectory.peaks()
        return {
            "duration": self.duration,
            "peak_acceleration": p.acceleration,
            "peak_jerk": p.jerk,
            "peak_speed": p.speed,
            "peak_joint_speed": p.joint_speed,
            **{f"peak_torque_{i + 1}": float(v) for i, v in enumerate(p.torque)},
            "planning_time": self.planning_time,
        }


def _pose_arg(name: str, value: ArrayLike) -> np.ndarray:
    """``value`` as a pose (4,) of finite floats (the model's single-sample check, ``_four``:
    strings, complex values and other shapes refused), else InvalidMotionRequest."""
    try:
        return np.array(_four(value, f"{name} pose"))
    except KinematicsError as err:
        raise InvalidMotionRequest(f"{err}: need 4 finite values (x, y, z, yaw)") from err


def _poses(
    dyn: DynamicModel, start: ArrayLike, goal: ArrayLike
) -> tuple[np.ndarray, np.ndarray, float, float]:
    a, b = _pose_arg("start", start), _pose_arg("goal", goal)
    kin = dyn.kin
    ws = dyn.config.workspace
    th0 = float(kin.plate_angle(a[3]))
    if not ws.theta_min - 1e-9 <= th0 <= ws.theta_max + 1e-9:
        # the start yaw is only known modulo 2π: take the equivalent plate angle in range
        th0 = plate_angle_change(0.0, a[3], kin.yaw_gain, 0.0, (ws.theta_min, ws.theta_max))
    th1 = th0 + plate_angle_change(a[3], b[3], kin.yaw_gain, th0, (ws.theta_min, ws.theta_max))
    rep = kin.igm_report(np.array([[a[0], a[1], a[2], th0], [b[0], b[1], b[2], th1]]))
    for i, (name, p) in enumerate((("start", a), ("goal", b))):
        if not rep.ok[i]:
            raise UnreachablePose(
                f"{name} pose {p.tolist()} is unreachable within the joint limits "
                f"(chains reachable: {rep.reachable[i].tolist()}, within limits: "
                f"{rep.within_limits[i].tolist()})"
            )
    return a[:3], b[:3], th0, th1


def adaptive_law_for(path: CompositePath, opts: MoveOptions) -> TimeLaw:
    """The adaptive law of §4.1.3.2 on a cycle path: v₂ from (4.18) at the tightest corner."""
    return adaptive_law_on_path(path, opts.a_max, opts.corner_speed_factor)


def plan_move(
    config: RobotConfig,
    start: ArrayLike,
    goal: ArrayLike,
    options: MoveOptions = MoveOptions(),
    *,
    dynamics: DynamicModel | None = None,
    payload: Payload | None = None,
    start_velocity: ArrayLike | None = None,
    end_velocity: ArrayLike | None = None,
) -> PlannedMove:
    """Plan a pick-and-place move from ``start`` to ``goal`` (x, y, z, tool yaw).

    At rest at both ends, unless ``start_velocity`` / ``end_velocity`` (vx, vy, vz) [m/s] are
    given: then the path is planned in a frame that drifts from the start velocity to the end
    velocity (``PathTrajectory``), so the tool leaves or meets a moving belt at its speed,
    position and velocity matched. The path's end is ``goal`` minus the drift over the move,
    which depends on the duration: re-planned until the tool's end point is within
    ``DRIFT_TOLERANCE`` of ``goal``, the residual then blended in with zero speed and
    acceleration at both ends (the end is exact). The Cartesian acceleration bound of the path law
    is lowered by the drift's peak acceleration (15/8 |Δv| / T), so the sum stays within
    ``a_max``. Ruckig moves are rest to rest only.

    Raises:
        PlanningError: invalid or unreachable pose, a law that cannot be solved, or (with
            ``check_limits``) a joint limit exceeded — the message names limit, joint and time.
    """
    t0 = time.perf_counter()
    dyn = dynamics or robot_dynamics(config)
    traj = plan_trajectory(
        config,
        start,
        goal,
        options,
        dynamics=dyn,
        payload=payload,
        start_velocity=start_velocity,
        end_velocity=end_velocity,
    )
    samples = traj.sample(options.period)
    if options.check_limits:
        limit_check(traj, samples, JointLimitSet.from_config(config, torque=options.torque_limit))
    return PlannedMove(Law(options.law), traj, samples, time.perf_counter() - t0)


def plan_trajectory(
    config: RobotConfig,
    start: ArrayLike,
    goal: ArrayLike,
    options: MoveOptions = MoveOptions(),
    *,
    dynamics: DynamicModel | None = None,
    payload: Payload | None = None,
    start_velocity: ArrayLike | None = None,
    end_velocity: ArrayLike | None = None,
    duration_hint: float | None = None,
) -> Trajectory:
    """``plan_move`` without sampling or limit check: the trajectory alone (for a caller that
    samples a longer motion made of several moves). ``duration_hint`` [s]: a guess of a
    drifting move's duration, which saves the first (drift-free) plan of the iteration."""
    dyn = dynamics or robot_dynamics(config)
    v0 = _velocity("start", start_velocity)
    v1 = _velocity("end", end_velocity)
    if not (v0.any() or v1.any()):
        traj = _plan_trajectory(config, dyn, start, goal, options, payload)
    else:
        if Law(options.law) is Law.RUCKIG:
            raise PlanningError("Ruckig moves are rest to rest: no start/end velocity")
        goal_arr = np.asarray(goal, dtype=float)
        end = goal_arr.copy()
        opts = options
        T = duration_hint
        if T is None:
            T = _plan_trajectory(config, dyn, start, end, opts, payload).duration
        for _ in range(4):
            dv = _norm(v1 - v0)
            a_drift = 1.875 * dv / max(T, 1e-3)
            if a_drift >= 0.5 * options.a_max:
                raise PlanningError(
                    f"the belt drift needs {a_drift:.1f} m/s² of the {options.a_max:.1f} m/s² "
                    f"acceleration bound over a {T * 1e3:.1f} ms move: too fast a belt or too "
                    "short a move"
                )
            opts = dataclasses.replace(options, a_max=options.a_max - a_drift)
            end[:3] = goal_arr[:3] - 0.5 * (v0 + v1) * T
            traj = _plan_trajectory(config, dyn, start, end, opts, payload, v0, v1)
            miss = goal_arr[:3] - traj.end_pose()[:3]
            if _norm(miss) <= DRIFT_TOLERANCE:
                break
            T = traj.duration
        # the duration is not a smooth function of the end point (the law's grid): what the
        # iteration leaves (< DRIFT_TOLERANCE, or after it the last residual, sub-mm) is
        # blended in with zero speed and acceleration at both ends, so the end is exact
        if _norm(miss) > 2 * DRIFT_TOLERANCE:
            raise PlanningError(
                f"drifting move: the end point did not converge to the goal "
                f"({np.linalg.norm(miss) * 1e3:.3f} mm off after 4 plans)"
            )
        assert isinstance(traj, PathTrajectory)
        traj.correction = miss
    return traj


#: a drifting move's end point is re-planned until this close to its goal [m], then the
#: residual is blended in (``plan_trajectory``): r blended over a move of T adds at most
#: 5.8 r / T² of acceleration (3 mm over 0.15 s: 0.8 m/s², against the 150 of the law)
DRIFT_TOLERANCE = 3e-3


def _norm(x: np.ndarray) -> float:
    """‖x‖ of a float vector: np.linalg.norm's own formula, √(x·x), without its ~5 µs of
    argument handling."""
    return math.sqrt(float(x.dot(x)))


def _velocity(name: str, v: ArrayLike | None) -> np.ndarray:
    out = np.zeros(3) if v is None else np.asarray(v, dtype=float)
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise InvalidMotionRequest(f"{name} velocity {out.tolist()} must be 3 finite values [m/s]")
    return out


def _plan_trajectory(
    config: RobotConfig,
    dyn: DynamicModel,
    start: ArrayLike,
    goal: ArrayLike,
    options: MoveOptions,
    payload: Payload | None,
    v0: np.ndarray | None = None,
    v1: np.ndarray | None = None,
) -> Trajectory:
    """The trajectory of ``plan_move`` (path + law, optionally drifting), not yet sampled."""
    p0, p1, th0, th1 = _poses(dyn, start, goal)
    law = Law(options.law)
    traj: Trajectory
    drift = {}
    if v0 is not None and v1 is not None:
        drift = {"start_velocity": v0, "end_velocity": v1}
    if law is Law.RUCKIG:
        if _norm(p1 - p0) <= 1e-9 and abs(th1 - th0) <= 1e-9:
            raise PlanningError("start and goal coincide: nothing to plan")
        lim = AxisLimits(options.v_max, options.a_max, options.j_max)
        traj = cartesian_move(np.r_[p0, th0], np.r_[p1, th1], lim, dyn, payload=payload)
    else:
        shape = options.path
        if shape is None:
            shape = PathShape.HALF_ELLIPSE if law is Law.SINE_RAMP else PathShape.CLOTHOID
        if PathShape(shape) is PathShape.HALF_ELLIPSE:
            height = options.rise + options.corner
            path = half_ellipse_path(p0, p1, height, theta_start=th0, theta_end=th1)
        else:
            path = cycle_path(
                p0, p1, rise=options.rise, corner=options.corner, theta_start=th0, theta_end=th1
            )
        if path.length <= 1e-9:
            raise PlanningError("start and goal coincide: nothing to plan")
        tl: TimeLaw
        if law is Law.ADAPTIVE:
            tl = adaptive_law_for(path, options)
        elif law is Law.TIME_OPTIMAL:
            tl = time_optimal_law(
                path,
                config,
                ToppLimits(
                    options.a_max,
                    options.j_max,
                    torque=options.torque_limit,
                    cartesian_jerk=options.cartesian_jerk_max,
                ),
                kin=dyn.kin,
                dyn=dyn,
                payload=payload,
                ds=options.topp_step,
            )
        elif law is Law.TORQUE_MINIMAL:
            if options.duration is None:
                raise InvalidMotionRequest("torque-minimal law: MoveOptions.duration is required")
            tl, _ = torque_minimal_law(
                path,
                config,
                options.duration,
                ToppLimits(options.a_max, options.j_max, torque=options.torque_limit),
                kin=dyn.kin,
                dyn=dyn,
                payload=payload,
            )
        else:
            if options.duration is not None:
                # pure sine pulses (no cruise) lasting exactly `duration`: k_a = 2πD / T²
                ka = 2 * math.pi * path.length / options.duration**2
                tl = SineRampLaw(path.length, 1e9, ka)
            else:
                tl = SineRampLaw(path.length, options.v_max, options.a_max)
        traj = PathTrajectory(path, tl, dyn, payload=payload, **drift)
    return traj
