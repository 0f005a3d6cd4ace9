"""Interception: the pick-and-place cycle that meets a moving object (ROS-free).

A cycle starts at rest at the place station at ``t_ready`` (the end of the previous cycle)
and is four pieces played back to back (``Sequence``):

1. approach: place station → the object's predicted grasp point, planned in a frame that
   drifts from rest to the belt velocity (``plan_move(end_velocity=...)``), so the tool arrives
   with the object's position and velocity, its acceleration zero;
2. dwell: the tool moves with the belt for ``dwell`` seconds, vacuum on at its start (contact);
3. depart: grasp point → place station, the drift going from the belt velocity back to rest,
   with the payload;
4. release: vacuum off on arrival, ``release`` seconds at rest.

The pick time t_p is solved so that the planned tool meets the predicted object: the object's
position at t_p is the approach's goal, and the approach starts at t_p − T_approach, which must
not be before ``t_ready``. A start later than ``t_ready`` (the robot waits at the place
station) is shortened by moving t_p earlier while the object is inside the pick window. The
object's position is exact for the chosen t_p, so the interception error is that of the
prediction (belt filter, detection noise) and of the tracking of the trajectory, never of
the solve.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from par4_driver.errors import ConfigError, Par4Error, PlanningError
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.robot import DynamicModel, robot_dynamics
from par4_planner.conveyor.belt import BeltEstimator
from par4_planner.conveyor.tracking import Track
from par4_planner.motion.cycle import (
    MAX_PERIOD,
    Law,
    MoveOptions,
    limit_check,
    plan_move,
    plan_trajectory,
)
from par4_planner.motion.limits import JointLimitSet
from par4_planner.motion.paths import plate_angle_change
from par4_planner.motion.sequence import ConstantVelocity, Sequence
from par4_planner.motion.trajectory import PathTrajectory, TrajectorySamples

__all__ = [
    "CycleConfig",
    "CyclePlan",
    "CyclePlanner",
    "InterceptCode",
    "InterceptionError",
    "PickWindow",
]


class InterceptCode(Enum):
    """Why no cycle could be planned for an object."""

    LATE = "late"  # it leaves the pick window before the tool can get there
    UNREACHABLE = "unreachable"  # grasp or place pose outside the workspace / joint limits
    LIMIT = "limit"  # the motion would exceed a joint speed, acceleration or torque limit


class InterceptionError(Par4Error):
    """No feasible cycle for this object: ``code`` and a message naming value and rule."""

    def __init__(self, code: InterceptCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        #: [s] wall and thread CPU time spent before the refusal (``CyclePlanner.plan``)
        self.planning_time = math.nan
        self.planning_cpu = math.nan


@dataclass(frozen=True, slots=True)
class PickWindow:
    """Upstream and downstream limits of the picking zone along the belt direction [m]
    (coordinate p · d in par4_base): a grasp and its whole dwell happen between them."""

    upstream: float = -0.40
    downstream: float = 0.40

    def __post_init__(self) -> None:
        if not (math.isfinite(self.upstream) and math.isfinite(self.downstream)):
            raise ConfigError("pick window limits must be finite")
        if self.upstream >= self.downstream:
            raise ConfigError(
                f"pick window upstream {self.upstream} m must be below downstream "
                f"{self.downstream} m"
            )


@dataclass(frozen=True, slots=True)
class CycleConfig:
    """How cycles are planned. SI units, par4_base.

    Attributes:
        options: path and time law of approach and depart (``MoveOptions``).
        place: place station pose (x, y, z, tool yaw) [m, rad]; the tool rests there between
            cycles.
        window: the pick window.
        dwell: grasp dwell tracking the belt [s] (vacuum on at its start).
        release: rest at the place station after the vacuum opens [s].
        payload: what the tool carries after the grasp (None: the robot config's payload).
        symmetry: per object class, the yaw symmetry [rad] (a square box: π/2): the grasp
            yaw is the object's yaw plus any multiple of it; the smallest plate turn wins.
            Classes not listed: no symmetry (2π).
        idle_tolerance: a start this much later than the robot is ready [s] is accepted;
            beyond it the pick is moved earlier (while the object is in the window).
        period: sample period of the trajectory sent to the driver [s].
        grasp_height: typical grasp z [m] for the duration estimates (the plans use each
            object's own z).
        grasp_delay: the vacuum switches on this long after the tool reaches the object [s],
            inside the dwell, where the tool moves exactly with it: an output fired a period
            late then changes nothing, where at the contact instant itself (the end of a
            jerk-limited deceleration, j = 1e5 m/s³) 1 ms late meant 0.05 m/s of velocity
            error. Must be shorter than the dwell.
    """

    options: MoveOptions = field(
        default_factory=lambda: MoveOptions(law=Law.ADAPTIVE, rise=0.02, corner=0.025)
    )
    place: tuple[float, float, float, float] = (0.0, 0.30, -0.65, 0.0)
    window: PickWindow = PickWindow()
    dwell: float = 0.03
    release: float = 0.02
    payload: Payload | None = None
    symmetry: dict[str, float] = field(default_factory=lambda: {"box": math.pi / 2})
    idle_tolerance: float = 0.005
    period: float = 1e-3
    grasp_height: float = -0.70
    grasp_delay: float = 0.005

    def __post_init__(self) -> None:
        for name in ("dwell", "release", "idle_tolerance", "period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"cycle {name} = {v} s must be finite and >= 0")
        if self.dwell <= 0 or self.period <= 0:
            raise ConfigError("cycle dwell and period must be > 0")
        if self.period > MAX_PERIOD:
            raise ConfigError(
                f"cycle period {self.period} s must be <= {MAX_PERIOD} s (the samples sent to the "
                "driver, where the limits are checked)"
            )
        if not 0 <= self.grasp_delay < self.dwell:
            raise ConfigError(
                f"grasp_delay {self.grasp_delay} s must be >= 0 and below the dwell {self.dwell} s"
            )
        if len(self.place) != 4 or not all(math.isfinite(v) for v in self.place):
            raise ConfigError(f"place pose {self.place} must be 4 finite values (x, y, z, yaw)")
        for cls, sym in self.symmetry.items():
            if not (0 < sym <= 2 * math.pi):
                raise ConfigError(f"symmetry of class {cls!r} = {sym} rad must be in (0, 2π]")


@dataclass(frozen=True)
class CyclePlan:
    """A planned cycle. Times are absolute [s, ROS clock] unless named ``*_rel``."""

    track_id: str
    trajectory: Sequence
    samples: TrajectorySamples
    t_start: float  # the trajectory's start (JointTrajectory header stamp)
    t_pick: float  # the tool meets the object (vacuum on ``grasp_delay`` later)
    t_release: float  # the tool reaches the place station (vacuum off)
    pick_position: np.ndarray  # predicted object position at t_pick [m]
    grasp_yaw: float  # tool yaw of the grasp [rad]
    outputs: tuple[tuple[float, str, bool], ...]  # (time from start [s], output, value)
    planning_time: float  # [s] wall time of the solve
    iterations: int  # approach plans needed
    # [s] CPU time of the planning thread for the solve: beside the wall time, it tells the
    # work from the waits (other threads holding the GIL, other processes on the CPUs)
    planning_cpu: float = 0.0

    @property
    def t_end(self) -> float:
        return self.t_start + self.trajectory.duration

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _norm(x: np.ndarray) -> float:
    """‖x‖ of a float vector: np.linalg.norm's own formula, √(x·x), without its ~5 µs of
    argument handling (the estimates take a dozen norms per plan)."""
    return math.sqrt(float(x.dot(x)))


class CyclePlanner:
    """Plans cycles for tracks; keeps a duration model for estimates (scheduling, requests)."""

    MAX_ITERATIONS = 8
    #: the cycle's samples are checked against the joint limits less this fraction: the driver
    #: checks the motion it interpolates between the 1 ms samples, which overshoots them a
    #: little (a joint acceleration 1.9 % above the samples' was refused, LIMIT_VIOLATED)
    LIMIT_MARGIN = 0.05
    #: a cycle beyond the limits is planned once more with the acceleration bound times this
    RETRY_SCALE = 0.8
    #: an approach that would start up to this far (belt travel [m]) before the robot is free
    #: meets the object later instead, its end point shifted with the belt (no new plan)
    MAX_SHIFT = 3e-3

    def __init__(
        self,
        robot: RobotConfig,
        config: CycleConfig = CycleConfig(),
        dynamics: DynamicModel | None = None,
    ) -> None:
        self.robot = robot
        self.config = config
        self.dyn = dynamics or robot_dynamics(robot)
        full = JointLimitSet.from_config(robot, torque=config.options.torque_limit)
        k = 1.0 - self.LIMIT_MARGIN
        self.limits = dataclasses.replace(
            full,
            velocity=full.velocity * k,
            acceleration=full.acceleration * k,
            torque=full.torque * k,
        )
        self.place = np.asarray(config.place, dtype=float)
        self.empty = Payload(mass=0.0, inertia=0.0)  # the tool before the grasp
        self.loaded = config.payload if config.payload is not None else robot.payload
        self._durations: tuple[np.ndarray, np.ndarray] | None = None

    # ---- estimates ---------------------------------------------------------------------

    def move_estimate(self, point: np.ndarray) -> float:
        """Estimated one-way duration place ↔ ``point`` [s] (rest to rest, interpolated over
        horizontal distance from a table planned once)."""
        if self._durations is None:
            d = np.linspace(0.05, 0.9, 10)
            z = self.config.grasp_height
            ang = np.linspace(0.0, 2 * math.pi, 10, endpoint=False)
            rows = []
            for di in d:
                ts = []
                for a in ang[:3]:
                    goal = self.place[:3] + np.array([di * math.cos(a), -di * math.sin(a), 0.0])
                    goal[2] = z
                    try:
                        m = plan_move(
                            self.robot,
                            self.place,
                            np.r_[goal, self.place[3]],
                            dataclasses.replace(self.config.options, check_limits=False),
                            dynamics=self.dyn,
                        )
                        ts.append(m.duration)
                    except (PlanningError, Par4Error):
                        continue
                rows.append(max(ts) if ts else math.nan)
            dd, tt = d[np.isfinite(rows)], np.array(rows)[np.isfinite(rows)]
            if dd.size < 2:
                raise InterceptionError(
                    InterceptCode.UNREACHABLE,
                    f"no move between the place station {self.place.tolist()} and the grasp "
                    f"height {z} m can be planned at two distances or more (the duration "
                    "table): check place and grasp_height against the workspace",
                )
            self._durations = (dd, tt)
        dd, tt = self._durations
        dist = _norm((np.asarray(point) - self.place[:3])[:2])
        return float(np.interp(dist, dd, tt))

    def drifting_estimate(self, point: np.ndarray, velocity: np.ndarray, arrive: bool) -> float:
        """Estimated duration [s] of a move between the place station and ``point`` that meets
        (``arrive``) or leaves a belt moving at ``velocity`` [m/s].

        ``plan_trajectory`` plans such a move in a frame drifting from rest to the belt
        velocity, whose path ends at ``point`` − ½ v T (arriving; + ½ v T leaving), under
        a_max less the drift's 15/8 |v| / T: the rest-to-rest table at that end point, times
        √(a_max / (a_max − a_drift)), solved for T by three fixed-point steps. Within ±0.5 ms
        of the planned approach and depart at 0.5 m/s, where ``move_estimate`` alone missed by
        −2 to +8 ms (upstream picks longer), which cost a second plan of the approach in one
        cycle of 20 (``bench/bench_conveyor.py --planning``).
        """
        p = np.asarray(point, dtype=float)
        v = np.asarray(velocity, dtype=float)
        sign = 1.0 if arrive else -1.0
        a_max = self.config.options.a_max
        T = self.move_estimate(p)
        for _ in range(3):
            a_drift = 1.875 * _norm(v) / max(T, 1e-3)
            if a_drift >= 0.5 * a_max:
                break  # plan_trajectory refuses such a move; the estimate does not matter
            T = self.move_estimate(p - sign * 0.5 * v * T) * math.sqrt(a_max / (a_max - a_drift))
        return T

    def cycle_estimate(self, point: np.ndarray) -> float:
        """Estimated whole cycle for a grasp at ``point`` [s]."""
        c = self.config
        return 2 * self.move_estimate(point) + c.dwell + c.release

    def window_times(self, track: Track, belt: BeltEstimator, v: float) -> tuple[float, float]:
        """When the object enters and leaves the pick window [s] (v: belt speed > 0)."""
        t0 = track.detection.stamp
        s0 = track.along(belt, t0)
        w = self.config.window
        return t0 + (w.upstream - s0) / v, t0 + (w.downstream - s0) / v

    # ---- the solve ---------------------------------------------------------------------

    def grasp_yaw(self, track: Track, start_yaw: float) -> float:
        """The tool yaw for the grasp: object yaw + k·symmetry with the smallest plate turn
        from ``start_yaw`` that keeps θ in range; raises InterceptionError(UNREACHABLE)."""
        det = track.detection
        sym = self.config.symmetry.get(det.class_name, 2 * math.pi)
        kin = self.dyn.kin
        ws = self.robot.workspace
        th0 = float(kin.plate_angle(start_yaw))
        best: tuple[float, float] | None = None
        for k in range(max(round(2 * math.pi / sym), 1)):
            cand = _wrap(det.yaw + k * sym)
            try:
                dth = plate_angle_change(
                    start_yaw, cand, kin.yaw_gain, th0, (ws.theta_min, ws.theta_max)
                )
            except PlanningError:
                continue
            if best is None or abs(dth) < abs(best[1]):
                best = (cand, dth)
        if best is None:
            raise InterceptionError(
                InterceptCode.UNREACHABLE,
                f"object yaw {det.yaw:.3f} rad cannot be matched within the plate range",
            )
        return best[0]

    def plan(self, track: Track, belt: BeltEstimator, v: float, t_ready: float) -> CyclePlan:
        """The cycle that picks ``track`` starting no earlier than ``t_ready`` [s].

        ``v`` is the belt speed to plan with (``BeltEstimator.check``). A cycle beyond the joint
        limits (with ``LIMIT_MARGIN``) is planned once more with ``RETRY_SCALE`` × a_max.
        Raises ``InterceptionError`` (LATE, UNREACHABLE, LIMIT) with the reason.
        """
        t_wall, t_cpu = time.perf_counter(), time.thread_time()
        try:
            try:
                plan = self._plan(track, belt, v, t_ready, self.config.options)
            except InterceptionError as e:
                if e.code is not InterceptCode.LIMIT:
                    raise
                opts = self.config.options
                slower = dataclasses.replace(opts, a_max=opts.a_max * self.RETRY_SCALE)
                plan = self._plan(track, belt, v, t_ready, slower)
        except InterceptionError as e:
            # a refusal took time too: the scheduler's planning estimate learns from it
            e.planning_time = time.perf_counter() - t_wall
            e.planning_cpu = time.thread_time() - t_cpu
            raise
        return dataclasses.replace(
            plan,
            planning_time=time.perf_counter() - t_wall,
            planning_cpu=time.thread_time() - t_cpu,
        )

    def _plan(
        self, track: Track, belt: BeltEstimator, v: float, t_ready: float, options: MoveOptions
    ) -> CyclePlan:
        c = self.config
        if not (math.isfinite(v) and v > 0):  # ``BeltEstimator.check`` gives only such speeds
            raise InterceptionError(
                InterceptCode.LATE,
                f"belt speed {v} m/s: interception needs a running belt (v > 0)",
            )
        vel = belt.direction * v
        t_in, t_out = self.window_times(track, belt, v)
        if t_out - c.dwell < t_ready:
            raise InterceptionError(
                InterceptCode.LATE,
                f"it leaves the pick window (downstream {c.window.downstream:.3f} m) at "
                f"{t_out:.3f} s, before the robot is free at {t_ready:.3f} s",
            )
        yaw = self.grasp_yaw(track, float(self.place[3]))
        t_pick = max(t_ready, t_in)
        for _ in range(3):  # the object moves on while the tool gets there
            p_guess = track.position(belt, t_pick)
            t_pick = max(t_ready + self.drifting_estimate(p_guess, vel, arrive=True), t_in)
        approach = None
        lowered = 0
        it = 0
        for it in range(1, self.MAX_ITERATIONS + 1):  # noqa: B007 - reported in the plan
            if t_pick + c.dwell > t_out:
                raise InterceptionError(
                    InterceptCode.LATE,
                    f"the grasp at {t_pick:.3f} s and its {c.dwell * 1e3:.0f} ms dwell would end "
                    f"after it leaves the pick window at {t_out:.3f} s "
                    f"(downstream {c.window.downstream:.3f} m)",
                )
            p = track.position(belt, t_pick)
            hint = (
                approach.duration
                if approach is not None
                else self.drifting_estimate(p, vel, arrive=True)
            )
            approach = self._move(self.place, np.r_[p, yaw], options, end_velocity=vel, hint=hint)
            start = t_pick - approach.duration
            if start < t_ready - 1e-9:
                late = t_ready - start
                if v * late <= self.MAX_SHIFT:
                    # meet the object `late` seconds later, where it will be then: the approach
                    # keeps its duration and law, its end moves with the belt (blended in)
                    approach.correction = approach.correction + vel * late
                    t_pick += late
                    break
                t_pick += late
                continue
            slack = start - t_ready
            if slack > c.idle_tolerance and t_pick > t_in + 1e-9 and lowered < 3:
                t_pick = max(t_pick - slack, t_in)
                lowered += 1
                continue
            break
        else:
            raise InterceptionError(
                InterceptCode.LATE,
                f"no pick time found in {self.MAX_ITERATIONS} plans (last {t_pick:.3f} s)",
            )
        assert approach is not None
        t_start = t_pick - approach.duration
        X_pick = approach.end_pose()
        dwell = ConstantVelocity(X_pick, vel, c.dwell, self.dyn, payload=self.loaded)
        X_lift = dwell.cartesian([c.dwell]).X[0]
        lift_yaw = float(self.dyn.kin.tool_yaw(X_lift[3]))
        depart = self._move(
            np.r_[X_lift[:3], lift_yaw],
            self.place,
            options,
            start_velocity=vel,
            payload=self.loaded,
            hint=self.drifting_estimate(X_lift[:3], vel, arrive=False),
        )
        X_place = depart.end_pose()
        hold = ConstantVelocity(X_place, np.zeros(3), c.release, self.dyn, payload=self.empty)
        seq = Sequence([approach, dwell, depart, hold])
        samples = seq.sample(c.period)
        try:
            limit_check(seq, samples, self.limits)
        except PlanningError as e:
            raise InterceptionError(InterceptCode.LIMIT, str(e)) from e
        t_vac_off = seq.start_of(3)
        return CyclePlan(
            track_id=track.id,
            trajectory=seq,
            samples=samples,
            t_start=t_start,
            t_pick=t_pick,
            t_release=t_start + t_vac_off,
            pick_position=X_pick[:3].copy(),
            grasp_yaw=yaw,
            outputs=(
                (seq.start_of(1) + c.grasp_delay, "vacuum", True),
                (t_vac_off, "vacuum", False),
            ),
            planning_time=0.0,  # set by ``plan``, around the retry too
            iterations=it,
        )

    # ---- re-targeting ------------------------------------------------------------------

    #: a re-target is blended in over at least this long before the grasp [s]
    RETARGET_MIN_BLEND = 0.06

    def retarget(
        self, plan: CyclePlan, track: Track, belt: BeltEstimator, blend_from: float
    ) -> CyclePlan:
        """``plan`` re-aimed at the track's fresher prediction, on the same schedule.

        The object's predicted position at ``plan.t_pick`` moved by Δ (a fresher detection,
        a new belt speed estimate). The new cycle is the same motion up to ``blend_from``
        [s, absolute]; from there the approach's end moves by Δ (blended in with zero speed and
        acceleration at both ends), the dwell tracks the object Δ further, and the depart
        starts Δ away and blends back to the unchanged place station. The start, the pick time,
        the duration and the end are those of ``plan``: the cycles queued after it still
        follow, and the driver takes it as a re-plan of the same slot (a spliced goal). No time
        law is solved: ~2 ms for the samples and their limit check.

        Raises:
            InterceptionError: LATE when less than ``RETARGET_MIN_BLEND`` is left before the
                grasp, LIMIT when the corrected cycle exceeds a limit (the caller keeps
                ``plan``).
        """
        t_wall = time.perf_counter()
        approach, dwell, depart, hold = plan.trajectory.pieces
        if not isinstance(approach, PathTrajectory) or not isinstance(depart, PathTrajectory):
            raise InterceptionError(
                InterceptCode.UNREACHABLE, "this law's cycle cannot be re-targeted"
            )
        t0 = max(blend_from - plan.t_start, 0.0)
        if approach.duration - t0 < self.RETARGET_MIN_BLEND:
            raise InterceptionError(
                InterceptCode.LATE,
                f"the grasp is {(approach.duration - t0) * 1e3:.0f} ms away: too close to "
                f"re-target (at least {self.RETARGET_MIN_BLEND * 1e3:.0f} ms)",
            )
        p_new = track.position(belt, plan.t_pick)
        delta = p_new - plan.pick_position
        a2 = approach.retargeted(delta, t0)
        X_pick = a2.cartesian([a2.duration]).X[0]
        assert isinstance(dwell, ConstantVelocity)
        dw2 = ConstantVelocity(X_pick, dwell.v, dwell.duration, self.dyn, payload=dwell.payload)
        d2 = depart.shifted_start(delta)
        seq = Sequence([a2, dw2, d2, hold])
        samples = seq.sample(self.config.period)
        try:
            limit_check(seq, samples, self.limits)
        except PlanningError as e:
            raise InterceptionError(InterceptCode.LIMIT, f"re-target by {delta}: {e}") from e
        return dataclasses.replace(
            plan,
            trajectory=seq,
            samples=samples,
            pick_position=X_pick[:3].copy(),
            planning_time=time.perf_counter() - t_wall,
        )

    def _move(
        self,
        start,
        goal,
        options: MoveOptions,
        *,
        start_velocity=None,
        end_velocity=None,
        payload=None,
        hint=None,
    ):
        """One move's trajectory (not sampled: the whole cycle is sampled and checked once)."""
        try:
            return plan_trajectory(
                self.robot,
                start,
                goal,
                options,
                dynamics=self.dyn,
                payload=payload if payload is not None else self.empty,
                start_velocity=start_velocity,
                end_velocity=end_velocity,
                duration_hint=hint,
            )
        except PlanningError as e:
            raise InterceptionError(InterceptCode.UNREACHABLE, str(e)) from e
