"""The pick-and-place planner's logic (ROS-free): objects in, cycles and events out.

``PickPlanner`` keeps the belt estimate, the tracks, the pick queue and the cycles sent to the
driver; the node feeds it messages and the clock, sends the cycles it returns and publishes
its events. Every object seen gets one ``detected`` event and exactly one final outcome
(``picked``, ``missed``, ``rejected``, ``aborted``): ``Ledger.balanced`` checks
seen = final outcomes + still queued.

Cycles chain: each starts at rest at the place station when the previous one ends
(``t_ready``); up to ``pipeline`` cycles are with the driver at once, so it always has the next
one queued. A cycle is sent only if its start is at least ``send_margin`` after the moment it is
handed over; a later start is re-planned instead, never sent late. A goal the driver rejects or
aborts ends its object as ``aborted``; the cycles sent after it are cancelled and their objects
queued again; the robot first returns to the place station from where it stopped (a recovery
move planned from the measured pose), then picking resumes.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from par4_planner.conveyor.belt import BeltConfig, BeltEstimator, BeltUnusableError
from par4_planner.conveyor.intercept import (
    CycleConfig,
    CyclePlan,
    CyclePlanner,
    InterceptCode,
    InterceptionError,
)
from par4_planner.conveyor.tracking import (
    Detection,
    InvalidDetectionError,
    Track,
    Tracker,
    TrackerConfig,
)

__all__ = ["Event", "Ledger", "PickPlanner", "PlannerConfig", "RequestCode", "State", "Strategy"]


class Strategy(str, Enum):
    """Which queued object is picked next."""

    FIFO = "fifo"  # first seen first
    EDF = "edf"  # earliest deadline (leaves the window first) first
    LOOKAHEAD = "lookahead"  # the order of the next few that picks the most (simulated)


class State(str, Enum):
    """An object's state; the last four are final."""

    DETECTED = "detected"
    QUEUED = "queued"
    ACCEPTED = "accepted"
    PICKED = "picked"
    MISSED = "missed"
    REJECTED = "rejected"
    ABORTED = "aborted"


FINAL = (State.PICKED, State.MISSED, State.REJECTED, State.ABORTED)


class RequestCode(Enum):
    """Answers to an explicit pick request (RequestPick.srv codes)."""

    ACCEPTED = 0
    INVALID = 1
    UNREACHABLE = 2
    LATE = 3
    DUPLICATE = 4
    QUEUE_FULL = 5
    NOT_READY = 6


@dataclass(frozen=True, slots=True)
class Event:
    """One state change: time [s], object id, new state, reason, and the plan's figures."""

    stamp: float
    object_id: str
    state: State
    reason: str = ""
    detection_time: float = 0.0
    planned_pick_time: float = 0.0
    pick_position: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    cycle_time: float = math.nan


@dataclass(slots=True)
class Ledger:
    """Counts per final outcome, and the objects seen."""

    seen: int = 0
    outcomes: Counter = field(default_factory=Counter)

    def balanced(self, pending: int) -> bool:
        """seen = picked + missed + rejected + aborted + pending (queued, accepted)."""
        return self.seen == sum(self.outcomes[s] for s in FINAL) + pending


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Planner parameters (the node's ROS parameters). SI units.

    Attributes:
        cycle: how cycles are planned (place station, window, law, dwell).
        belt, tracker: belt estimation and track merging.
        strategy: pick order; lookahead: objects ordered by the lookahead strategy.
        queue_size: objects waiting at most (beyond: rejected, QUEUE_FULL).
        pipeline: cycles with the driver at once (≤ the driver's queue_depth + 1).
        send_margin: a cycle's start must be at least this long after it is sent [s] (the
            driver validates a goal before accepting it: ~20-30 ms for a 400-point cycle
            here, and up to 100 ms for the first goals and under load).
        first_margin: the margin until three of the driver's answer times are known [s] (the
            first cycles of a loaded start were answered 180-320 ms after they were sent, and
            refused LATE_START at send_margin).
        min_confidence: detections below are ignored (not objects).
        min_frames: a track is planned once its position is the mean of this many detections
            (one frame's noise, σ 0.5 mm, gave a 1.5 mm p99 interception error; 10 frames
            divide it by 3), or once it has not been seen for ``settle_timeout`` [s].
        retarget_min, retarget_max: a cycle sent that has not started whose object's
            prediction at the pick time has since moved by at least ``retarget_min`` and at
            most ``retarget_max`` [m] (a fresher detection, a new belt speed) is re-targeted
            (``CyclePlanner.retarget``) and sent again for the same slot, at least ``margin``
            before its start; beyond ``retarget_max`` it is left as it is (retarget_max = 0:
            never re-target).
        max_retargets: re-targets of one cycle at most.
    """

    cycle: CycleConfig = field(default_factory=CycleConfig)
    belt: BeltConfig = field(default_factory=BeltConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    strategy: Strategy = Strategy.LOOKAHEAD
    lookahead: int = 4
    queue_size: int = 50
    pipeline: int = 3
    send_margin: float = 0.12
    first_margin: float = 0.4
    min_confidence: float = 0.5
    min_frames: int = 10
    settle_timeout: float = 0.15
    retarget_min: float = 2e-4
    retarget_max: float = 5e-3
    max_retargets: int = 3

    def __post_init__(self) -> None:
        Strategy(self.strategy)
        if not 1 <= self.lookahead <= 6:
            raise ValueError(f"lookahead {self.lookahead} must be in [1, 6]")
        if self.queue_size < 1 or self.pipeline < 1:
            raise ValueError("queue_size and pipeline must be >= 1")
        if not (math.isfinite(self.send_margin) and self.send_margin >= 0):
            raise ValueError(f"send_margin {self.send_margin} s must be >= 0")
        if not (math.isfinite(self.first_margin) and self.first_margin >= 0):
            raise ValueError(f"first_margin {self.first_margin} s must be >= 0")
        if not (math.isfinite(self.retarget_min) and self.retarget_min >= 0):
            raise ValueError(f"retarget_min {self.retarget_min} m must be finite and >= 0")
        if not (math.isfinite(self.retarget_max) and self.retarget_max >= 0):
            raise ValueError(f"retarget_max {self.retarget_max} m must be finite and >= 0")


@dataclass(frozen=True, slots=True)
class Candidates:
    """What to plan next: track copies in order, a belt copy, its speed, the ready time."""

    tracks: list[Track]
    belt: BeltEstimator
    v: float
    t_ready: float


@dataclass(slots=True)
class Entry:
    track: Track
    state: State
    place: np.ndarray | None = None  # per-request place pose (None: the configured station)
    plan: CyclePlan | None = None


class PickPlanner:
    """Tracks, queue, cycles in flight and the ledger. Not thread-safe: the node locks."""

    def __init__(self, robot, config: PlannerConfig = PlannerConfig(), dynamics=None) -> None:
        self.config = config
        self.belt = BeltEstimator(config.belt)
        self.tracker = Tracker(self.belt, config.tracker)
        self.cycles = CyclePlanner(robot, config.cycle, dynamics)
        self.entries: dict[str, Entry] = {}
        self.in_flight: list[CyclePlan] = []  # sent, not finished, in start order
        self.ledger = Ledger()
        self.events: list[Event] = []
        self.recovering = False  # the robot must go back to the place station first
        self.planning_times: list[float] = []
        self.planning_cpu_times: list[float] = []  # [s] the same plans' thread CPU time
        #: approach plans each cycle took (``CyclePlan.iterations``: 1 when the first duration
        #: estimate meets the object; more is planning time spent on re-plans)
        self.approach_plans: list[int] = []
        self.answer_times: list[float] = []  # driver: goal sent -> answered [s]
        #: the driver's schedule is behind the plans (a cycle accepted in time was refused as
        #: starting late, after a host stall slipped the one it follows): no cycle is chained
        #: onto the ones in flight, whose real ends are unknown, until they are done
        self.chain_late = False
        self.retarget_pending: dict[str, CyclePlan] = {}  # id -> the plan it replaced
        self.retarget_counts: Counter = Counter()  # id -> re-targets sent
        self.retargets = 0  # re-targets the driver took
        self.retarget_shifts: list[float] = []  # [m] of those

    # ---- bookkeeping -------------------------------------------------------------------

    def _event(self, now: float, e: Entry | None, oid: str, state: State, reason: str = ""):
        plan = e.plan if e is not None else None
        det = e.track.detection.stamp if e is not None else 0.0
        self.events.append(
            Event(
                now,
                oid,
                state,
                reason,
                detection_time=det,
                planned_pick_time=plan.t_pick if plan else 0.0,
                pick_position=tuple(plan.pick_position) if plan else (math.nan,) * 3,
                cycle_time=plan.duration if plan else math.nan,
            )
        )
        if e is not None:
            e.state = state
        if state in FINAL:
            self.ledger.outcomes[state] += 1
            self.entries.pop(oid, None)
            self.tracker.remove(oid)

    def pending(self) -> int:
        return len(self.entries)

    def take_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    # ---- inputs ------------------------------------------------------------------------

    def on_belt(self, stamp: float, position: float, velocity: float, running: bool) -> None:
        self.belt.update(stamp, position, velocity, running)

    def on_detection(self, now: float, det: Detection, frame_ok: bool = True) -> Entry | None:
        """A detection from the camera (vision/objects). Returns its entry when it is new."""
        if det.confidence < self.config.min_confidence and math.isfinite(det.confidence):
            return None  # not an object
        oid = det.id or "(no id)"
        try:
            det.validate(now, frame_ok, self.config.tracker.max_detection_age)
        except InvalidDetectionError as e:
            known = self.tracker.known(det.id) if det.id else None
            if known is None:  # a bad first sighting is an object seen and refused
                self.ledger.seen += 1
                self._event(now, None, oid, State.DETECTED)
                self._event(now, None, oid, State.REJECTED, f"invalid detection: {e}")
                self.tracker.finish(det.id)
            return None
        if self.belt.last is None and not math.isfinite(det.belt_position):
            if self.tracker.known(det.id) is None:
                self.ledger.seen += 1
                self._event(now, None, oid, State.DETECTED)
                self._event(
                    now, None, oid, State.REJECTED, "no conveyor/state yet: cannot be tracked"
                )
                self.tracker.finish(det.id)
            return None
        track, new = self.tracker.update(det)
        if track is None or not new:
            return None
        entry = Entry(track, State.DETECTED)
        self.entries[track.id] = entry
        self.ledger.seen += 1
        self._event(now, entry, track.id, State.DETECTED)
        if len(self.entries) > self.config.queue_size:
            self._event(now, entry, track.id, State.REJECTED, "the pick queue is full")
            return None
        self._event(now, entry, track.id, State.QUEUED)
        return entry

    def request(
        self, now: float, det: Detection, place: np.ndarray | None, driver_ready: bool
    ) -> tuple[RequestCode, str, float]:
        """An explicit pick request: (code, reason, expected pick time [s] or 0)."""
        try:
            det.validate(now, True, self.config.tracker.max_detection_age)
        except InvalidDetectionError as e:
            return RequestCode.INVALID, str(e), 0.0
        if not det.id:
            return RequestCode.INVALID, "object id is empty", 0.0
        if self.tracker.known(det.id) is not None:
            return RequestCode.DUPLICATE, f"object {det.id!r} is already known", 0.0
        if not driver_ready:
            return RequestCode.NOT_READY, "the driver's execute_trajectory is not available", 0.0
        try:
            v = self.belt.check(now)
        except BeltUnusableError as e:
            return RequestCode.NOT_READY, str(e), 0.0
        if len(self.entries) >= self.config.queue_size:
            return (
                RequestCode.QUEUE_FULL,
                f"the pick queue is full ({self.config.queue_size} objects, queue_size)",
                0.0,
            )
        if place is not None:
            if place.shape != (4,) or not np.all(np.isfinite(place[:3])):
                return RequestCode.INVALID, f"place pose {place.tolist()} is not finite", 0.0
            if not self._reachable(place):
                return RequestCode.UNREACHABLE, f"place {place[:3].tolist()} is unreachable", 0.0
            station = self.cycles.place[:3]
            if np.linalg.norm(place[:3] - station) > 1e-3:
                return (
                    RequestCode.INVALID,
                    f"place {place[:3].round(4).tolist()} m is not the configured place "
                    f"station {station.round(4).tolist()} m (one station per planner; "
                    "parameter place)",
                    0.0,
                )
        r = self.tracker.belt_coordinates(det)
        probe = Track(det.id, det, r, det.stamp)
        t_in, t_out = self.cycles.window_times(probe, self.belt, v)
        t_free = self._backlog_end(now, v)
        p_in = probe.position(self.belt, max(t_in, now))
        if not self._reachable(np.r_[p_in, 0.0]):
            return (
                RequestCode.UNREACHABLE,
                f"the object's path at {p_in.round(3).tolist()} m is outside the workspace",
                0.0,
            )
        t_pick = max(t_free + self.cycles.move_estimate(p_in), t_in)
        if t_pick + self.cycles.config.dwell > t_out:
            return (
                RequestCode.LATE,
                f"it leaves the pick window at {t_out:.3f} s; the earliest grasp is at "
                f"{t_pick:.3f} s (queue ahead: {len(self.entries)} objects)",
                0.0,
            )
        track, _ = self.tracker.update(det)
        assert track is not None
        entry = Entry(track, State.DETECTED, place=place)
        self.entries[track.id] = entry
        self.ledger.seen += 1
        self._event(now, entry, track.id, State.DETECTED)
        self._event(now, entry, track.id, State.QUEUED, "requested")
        return RequestCode.ACCEPTED, "", t_pick

    def _reachable(self, pose: np.ndarray) -> bool:
        kin = self.cycles.dyn.kin
        X = np.array([[pose[0], pose[1], pose[2], 0.0]])
        return bool(kin.igm_report(X).ok[0])

    # ---- planning ----------------------------------------------------------------------

    #: the planning estimate before five plans are timed [s]. Optimistic on purpose: a plan
    #: that takes longer is not sent (``sent``) and its object is planned again, where 0.2 s
    #: put every object at 1.0 m/s out of reach, so that no plan was ever timed and the
    #: estimate never fell: 0 of 33 picked (bench_conveyor --belt-speed 1.0)
    FIRST_PLANNING_ESTIMATE = 0.05

    def planning_estimate(self) -> float:
        """How long planning a cycle takes here [s]: the 90th percentile of the last 50 plans
        and refusals (``FIRST_PLANNING_ESTIMATE`` before five)."""
        recent = self.planning_times[-50:]
        if len(recent) < 5:
            return self.FIRST_PLANNING_ESTIMATE
        return float(np.percentile(recent, 90))

    def margin(self) -> float:
        """How long before its start a cycle must be sent [s]: ``send_margin``, or 1.5 × the
        90th percentile of the driver's recent answer times when that is longer (the driver
        checks a goal before it answers; a loaded machine took up to 0.7 s); ``first_margin``
        until three answers are known. (The longest of the last five answers was tried on top and
        dropped: a margin beyond the lead of the cycles in flight, ~(pipeline − 1) cycles, makes
        the robot wait between cycles, and a loaded fresh-clone run with it placed 73 of the bag
        replay's 150 objects, its answers taking up to 1.5 s.)"""
        recent = self.answer_times[-50:]
        if len(recent) < 3:
            return max(self.config.send_margin, self.config.first_margin)
        return max(self.config.send_margin, 1.5 * float(np.percentile(recent, 90)))

    def t_ready(self, now: float) -> float:
        """When the robot is free for the next cycle (at rest at the place station), and a
        cycle planned from now can still be sent in time (planning time + margin)."""
        t = now + self.margin() + self.planning_estimate()
        # after every cycle with the driver (a cycle that was not run leaves a gap; the next
        # one still starts after the last, never before: it would preempt it)
        return max([t, *(c.t_end for c in self.in_flight)])

    def _backlog_end(self, now: float, v: float) -> float:
        """Estimated end of the queued work: in flight + the queue's cycle estimates."""
        t = self.t_ready(now)
        for e in self.entries.values():
            if e.state is State.QUEUED:
                t += self.cycles.cycle_estimate(e.track.position(self.belt, now))
        return t

    def expire(self, now: float) -> None:
        """Objects that can no longer be reached before they leave the window: missed."""
        try:
            v = self.belt.check(now)
        except BeltUnusableError:
            return  # stopped belt: objects stay where they are
        t_ready = self.t_ready(now)
        dwell = self.cycles.config.dwell
        for oid, e in list(self.entries.items()):
            if e.state is not State.QUEUED:
                continue
            _, t_out = self.cycles.window_times(e.track, self.belt, v)
            p = e.track.position(self.belt, t_ready)
            if t_ready + self.cycles.move_estimate(p) * 0.8 + dwell > t_out:
                self._event(
                    now,
                    e,
                    oid,
                    State.MISSED,
                    f"leaves the pick window at {t_out:.3f} s; the robot is busy until "
                    f"{t_ready:.3f} s",
                )

    def settled(self, e: Entry, now: float) -> bool:
        """The track's position is averaged over ``min_frames`` detections, or it is no longer
        seen (out of the camera's view: its estimate will not improve)."""
        tr = e.track
        return (
            tr.frames >= self.config.min_frames
            or now - tr.detection.stamp > self.config.settle_timeout
        )

    def order(self, now: float, v: float) -> list[Entry]:
        """Queued entries (settled ones) in the order the strategy would pick them."""
        queued = [
            e for e in self.entries.values() if e.state is State.QUEUED and self.settled(e, now)
        ]
        if not queued:
            return []
        deadline = {id(e): self.cycles.window_times(e.track, self.belt, v)[1] for e in queued}
        strategy = Strategy(self.config.strategy)
        if strategy is Strategy.FIFO:
            return sorted(queued, key=lambda e: e.track.first_seen)
        by_deadline = sorted(queued, key=lambda e: deadline[id(e)])
        if strategy is Strategy.EDF or len(by_deadline) == 1:
            return by_deadline
        head = by_deadline[: self.config.lookahead]
        t0 = self.t_ready(now)
        best, best_key = head, None
        for perm in itertools.permutations(head):
            t, count = t0, 0
            for e in perm:
                t_in, t_out = self.cycles.window_times(e.track, self.belt, v)
                p = e.track.position(self.belt, max(t, t_in))
                est = self.cycles.move_estimate(p)
                t_pick = max(t + est, t_in)
                if t_pick + self.cycles.config.dwell > t_out:
                    continue
                count += 1
                t = t_pick + self.cycles.config.dwell + est + self.cycles.config.release
            key = (count, -t)
            if best_key is None or key > best_key:
                best, best_key = list(perm), key
        return best + by_deadline[len(head) :]

    #: a cycle without a result this long after its planned end is given up [s]
    RESULT_TIMEOUT = 3.0

    def overdue(self, now: float) -> list[str]:
        """Cycles whose result never came (a lost response): their objects end ABORTED; the
        robot's position is unknown, so it recovers first. Returns their ids."""
        late = [c for c in self.in_flight if now > c.t_end + self.RESULT_TIMEOUT]
        for c in late:
            self.finished(
                now,
                c.track_id,
                False,
                f"no result from the driver {self.RESULT_TIMEOUT:.0f} s after the cycle's end",
            )
        return [c.track_id for c in late]

    def candidates(self, now: float, driver_ready: bool) -> Candidates | None:
        """What to plan next, in order, when the pipeline has room (None: nothing now).

        Copies of the tracks and the belt are returned, so the slow part (``CyclePlanner.plan``,
        ~5-100 ms) runs without the node's lock while detections keep arriving; ``plan_failed``
        and ``sent`` bring the outcome back.
        """
        if not driver_ready or self.recovering:
            return None
        self.expire(now)
        if self.chain_late:
            if self.in_flight:
                return None
            self.chain_late = False  # a new chain, from now
        if len([c for c in self.in_flight if c.t_end > now]) >= self.config.pipeline:
            return None
        try:
            v = self.belt.check(now)
        except BeltUnusableError:
            return None
        order = self.order(now, v)
        if not order:
            return None
        return Candidates(
            [copy.deepcopy(e.track) for e in order[:3]],
            copy.deepcopy(self.belt),
            v,
            self.t_ready(now),
        )

    def plan_next(self, now: float, driver_ready: bool) -> CyclePlan | None:
        """``candidates`` + plan + failures, in one call (for callers without threads)."""
        c = self.candidates(now, driver_ready)
        if c is None:
            return None
        for track in c.tracks:
            try:
                plan = self.cycles.plan(track, c.belt, c.v, c.t_ready)
            except InterceptionError as err:
                self.plan_failed(now, track.id, err)
                continue
            self.record_planning(plan)
            return plan
        return None

    #: planning times kept (the diagnostics use the last 500, the send margin the last 50)
    PLANNING_HISTORY = 1000

    def record_planning(self, plan: CyclePlan) -> None:
        """Keep ``plan``'s planning wall and CPU time and its approach plans (the last
        ``PLANNING_HISTORY``)."""
        self._record_times(plan.planning_time, plan.planning_cpu)
        self.approach_plans.append(plan.iterations)
        if len(self.approach_plans) > 2 * self.PLANNING_HISTORY:
            del self.approach_plans[: -self.PLANNING_HISTORY]

    def _record_times(self, wall: float, cpu: float) -> None:
        for times, value in ((self.planning_times, wall), (self.planning_cpu_times, cpu)):
            times.append(value)
            if len(times) > 2 * self.PLANNING_HISTORY:
                del times[: -self.PLANNING_HISTORY]

    def plan_failed(self, now: float, track_id: str, err: InterceptionError) -> None:
        if math.isfinite(err.planning_time):
            self._record_times(err.planning_time, err.planning_cpu)
        e = self.entries.get(track_id)
        if e is None or e.state is not State.QUEUED:
            return
        reason = str(err) if err.code is InterceptCode.LATE else f"{err.code.value}: {err}"
        self._event(now, e, track_id, State.MISSED, reason)

    def sent(self, now: float, plan: CyclePlan) -> bool:
        """The node hands the plan over now: False when it must not be sent (its object is
        no longer queued, the chain changed meanwhile, or its start is too soon: planning
        took too long; the object stays queued and is planned again, never sent late)."""
        e = self.entries.get(plan.track_id)
        if e is None or e.state is not State.QUEUED or self.recovering or self.chain_late:
            return False
        if plan.t_start < now + self.margin():
            return False
        if any(plan.t_start < c.t_end - 1e-9 for c in self.in_flight):
            return False
        e.plan = plan
        self.in_flight.append(plan)
        self._event(now, e, plan.track_id, State.ACCEPTED)
        return True

    # ---- re-targeting ------------------------------------------------------------------

    def retarget_candidate(
        self, now: float
    ) -> tuple[CyclePlan, Track, BeltEstimator, float] | None:
        """A cycle with the driver whose object's prediction moved (see ``PlannerConfig``):
        (its plan, a copy of the track and of the belt, the blend start [s]), or None."""
        cfg = self.config
        if cfg.retarget_max <= 0 or self.recovering:
            return None
        # Only cycles that start after the driver surely has the re-target (``margin``: 1.5 ×
        # its recent answer times, at least send_margin): it replaces the queued cycle in its
        # slot and its correction blends in over the whole approach. A running cycle is not
        # re-aimed: a splice that reached the driver during the blend faded over 50 ms into
        # the grasp (0.1 m/s off, a failed grasp); one arriving just after its start is
        # spliced in by the driver with the tiny difference b(u) of the blend's first ms.
        blend_from = now + self.margin()
        for plan in self.in_flight:
            tid = plan.track_id
            e = self.entries.get(tid)
            if (
                tid in self.retarget_pending
                or e is None
                or e.plan is not plan
                or self.retarget_counts[tid] >= cfg.max_retargets
                or plan.t_start < blend_from
            ):
                continue
            shift = float(
                np.linalg.norm(e.track.position(self.belt, plan.t_pick) - plan.pick_position)
            )
            if cfg.retarget_min <= shift <= cfg.retarget_max:
                return plan, copy.deepcopy(e.track), copy.deepcopy(self.belt), blend_from
        return None

    def retargeted(self, now: float, old: CyclePlan, new: CyclePlan) -> bool:
        """The node sends ``new`` for ``old``'s slot now: False when ``old`` is no longer the
        cycle with the driver (it ended, the chain was cancelled meanwhile)."""
        e = self.entries.get(old.track_id)
        k = next((i for i, c in enumerate(self.in_flight) if c is old), None)
        if e is None or e.plan is not old or k is None or self.recovering:
            return False
        self.in_flight[k] = new
        e.plan = new
        self.retarget_pending[old.track_id] = old
        self.retarget_counts[old.track_id] += 1
        shift = float(np.linalg.norm(new.pick_position - old.pick_position))
        self._event(
            now,
            e,
            old.track_id,
            State.ACCEPTED,
            f"re-targeted by {shift * 1e3:.2f} mm (fresher prediction)",
        )
        return True

    def retarget_answer(self, track_id: str, taken: bool) -> None:
        """The driver took the re-targeted cycle (it replaced the one sent before), or refused
        it (the one sent before still runs: it is the cycle again)."""
        old = self.retarget_pending.pop(track_id, None)
        if old is None:
            return
        e = self.entries.get(track_id)
        k = next((i for i, c in enumerate(self.in_flight) if c.track_id == track_id), None)
        if taken:
            if k is not None:
                self.retargets += 1
                self.retarget_shifts.append(
                    float(np.linalg.norm(self.in_flight[k].pick_position - old.pick_position))
                )
            return
        if k is not None:
            self.in_flight[k] = old
        if e is not None:
            e.plan = old

    def finished(
        self,
        now: float,
        track_id: str,
        success: bool,
        reason: str,
        not_run: bool = False,
        late: bool = False,
        arrived_late: bool = False,
    ) -> None:
        """The driver's result for a cycle. ``not_run``: the driver refused to start it: the
        robot did not move, so the chain holds and the object is queued again. ``late``: it was
        refused as starting late. ``arrived_late``: because the driver answered it after its
        start (a slow answer): the schedule of the cycles in flight is intact and chaining goes
        on; otherwise the driver's schedule slipped behind the plans (``chain_late``)."""
        self.retarget_pending.pop(track_id, None)
        self.retarget_counts.pop(track_id, None)
        plan = next((c for c in self.in_flight if c.track_id == track_id), None)
        if plan is None and not success:
            return  # a cycle already cancelled and its object queued again
        if plan is not None:
            self.in_flight.remove(plan)
        e = self.entries.get(track_id)
        if not_run and not success:
            if late and not arrived_late and self.in_flight:
                self.chain_late = True
            if e is not None:
                e.plan = None
                self._event(now, e, track_id, State.QUEUED, f"planned again: {reason}")
            return
        if success:
            if e is not None:
                self._event(now, e, track_id, State.PICKED)
            return
        if e is not None:
            self._event(now, e, track_id, State.ABORTED, reason)
        # the chain is broken: later cycles are cancelled (the node cancels their goals)
        for c in list(self.in_flight):
            if plan is None or c.t_start >= plan.t_start:
                self.in_flight.remove(c)
                later = self.entries.get(c.track_id)
                if later is not None:
                    later.plan = None
                    self._event(
                        now, later, c.track_id, State.QUEUED, f"re-planned after: {reason}"
                    )
        self.recovering = True

    def driver_lost(self, now: float, reason: str) -> None:
        """The driver went away: every cycle in flight is aborted, the robot must recover."""
        for c in list(self.in_flight):
            self.finished(now, c.track_id, False, reason)
        self.recovering = True

    def recovered(self) -> None:
        """The robot is at rest at the place station again."""
        self.recovering = False
        self.in_flight = []
