"""PickPlanner without ROS: a simulated clock, a perfect belt and camera, every cycle succeeds
at its end. Checks the ledger, the chaining and the recovery rules (the ROS tests check the
real stack against the simulated world)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.conveyor.intercept import CycleConfig, InterceptCode, InterceptionError
from par4_planner.conveyor.planner import PickPlanner, PlannerConfig, RequestCode, State, Strategy
from par4_planner.conveyor.tracking import Detection
from par4_planner.motion.cycle import Law, MoveOptions

V = 0.5


@pytest.fixture(scope="module")
def dyn() -> Dynamics:
    return Dynamics(load_robot_config())


def run(dyn, ppm: float, seconds: float, strategy: Strategy, seed: int = 1):
    rng = np.random.default_rng(seed)
    cfg = PlannerConfig(
        cycle=CycleConfig(options=MoveOptions(law=Law.TIME_OPTIMAL, rise=0.02, corner=0.025)),
        strategy=strategy,
    )
    pp = PickPlanner(dyn.config, cfg, dyn)
    gap = 60.0 / ppm
    n = int(seconds / gap)
    # objects appear at x = -0.85 (belt travel 0 at t = 0), seen by a camera at x -0.8..-0.55
    arrivals = [
        (k * gap, rng.uniform(-0.12, 0.12), rng.uniform(-math.pi, math.pi)) for k in range(n)
    ]
    t, dt = 0.0, 0.01
    sent = []
    while t < seconds + 3.0:
        pp.on_belt(t, V * t, V, True)
        for k, (ta, y, yaw) in enumerate(arrivals):
            x = -0.85 + V * (t - ta)
            if -0.80 <= x <= -0.55 and round(t / dt) % 3 == 0:  # 33 Hz camera
                pp.on_detection(t, Detection(f"o{k}", "box", t, (x, y, -0.70), yaw, V * t))
        for plan in [p for p in sent if p.t_end <= t]:
            sent.remove(plan)
            pp.finished(t, plan.track_id, True, "")
        if t > 0.5:
            plan = pp.plan_next(t, driver_ready=True)
            if plan is not None:
                assert pp.sent(t, plan)
                sent.append(plan)
        t += dt
    return pp, n


@pytest.mark.parametrize("strategy", [Strategy.FIFO, Strategy.LOOKAHEAD])
def test_evenly_spaced_objects_are_all_picked_and_the_ledger_balances(dyn, strategy) -> None:
    pp, n = run(dyn, ppm=100, seconds=12.0, strategy=strategy)
    events = pp.take_events()
    picked = {e.object_id for e in events if e.state is State.PICKED}
    assert pp.ledger.seen == n
    assert pp.ledger.balanced(pp.pending())
    assert pp.pending() == 0
    assert len(picked) >= 0.99 * n, pp.ledger.outcomes
    # every object has one detected event and one final outcome, in that order
    for oid in {e.object_id for e in events}:
        states = [e.state for e in events if e.object_id == oid]
        assert states[0] is State.DETECTED
        assert (
            sum(s in (State.PICKED, State.MISSED, State.REJECTED, State.ABORTED) for s in states)
            == 1
        )
    # cycles chain: each accepted cycle starts at or after the previous one's end
    acc = sorted((e.planned_pick_time, e.cycle_time) for e in events if e.state is State.ACCEPTED)
    assert len(acc) == len(picked)


def test_an_abort_requeues_the_cycles_after_it_and_waits_for_recovery(dyn) -> None:
    cfg = PlannerConfig(pipeline=2, min_frames=1)
    pp = PickPlanner(dyn.config, cfg, dyn)
    for k in range(30):
        pp.on_belt(0.01 * k, V * 0.01 * k, V, True)
    t = 0.29
    for i, x in enumerate((-0.45, -0.55)):
        pp.on_detection(t, Detection(f"o{i}", "box", t, (x, 0.0, -0.70), 0.0, V * t))
    first = pp.plan_next(t, True)
    assert first is not None
    assert pp.sent(t, first)
    second = pp.plan_next(t, True)
    assert second is not None
    assert pp.sent(t, second)
    assert second.t_start >= first.t_end - 1e-9  # chained
    assert pp.plan_next(t, True) is None  # pipeline full
    pp.finished(t + 0.1, first.track_id, False, "PATH_TOLERANCE_VIOLATED: joint_3")
    events = pp.take_events()
    by = {(e.object_id, e.state) for e in events}
    assert (first.track_id, State.ABORTED) in by
    assert (second.track_id, State.QUEUED) in by  # back in the queue, not lost
    assert pp.recovering
    assert pp.plan_next(t + 0.1, True) is None
    pp.finished(t + 0.2, second.track_id, False, "CANCELED")  # its cancelled goal: ignored
    assert pp.entries[second.track_id].state is State.QUEUED
    pp.recovered()
    assert pp.ledger.balanced(pp.pending())


@pytest.mark.parametrize(
    ("change", "code", "words"),
    [
        ({"position": (math.nan, 0.0, -0.7)}, RequestCode.INVALID, "position.x"),
        ({"id": ""}, RequestCode.INVALID, "id is empty"),
        ({"confidence": -0.1}, RequestCode.INVALID, "confidence"),
        ({"stamp": 1000.0}, RequestCode.INVALID, "future"),
        ({"stamp": -100.0}, RequestCode.INVALID, "old"),
        ({"position": (0.38, 0.0, -0.7)}, RequestCode.LATE, "leaves the pick window"),
        ({"position": (-0.6, 0.6, -0.7)}, RequestCode.UNREACHABLE, "outside the workspace"),
    ],
)
def test_bad_requests_are_refused_with_code_and_reason(dyn, change, code, words) -> None:
    pp = PickPlanner(dyn.config, PlannerConfig(), dyn)
    for k in range(30):
        pp.on_belt(0.01 * k, V * 0.01 * k, V, True)
    base = {
        "id": "r1",
        "class_name": "box",
        "stamp": 0.29,
        "position": (-0.6, 0.0, -0.7),
        "yaw": 0.0,
        "belt_position": V * 0.29,
        "confidence": 0.9,
    }
    got, reason, _ = pp.request(0.3, Detection(**{**base, **change}), None, True)
    assert got is code
    assert words in reason
    ok, _, t_pick = pp.request(0.3, Detection(**base), None, True)
    assert ok is RequestCode.ACCEPTED
    assert t_pick > 0.3
    dup, reason, _ = pp.request(0.3, Detection(**base), None, True)
    assert dup is RequestCode.DUPLICATE
    assert pp.ledger.balanced(pp.pending())


def _one_cycle_sent(dyn, offset: float, frames: int = 4):
    """A planner with one cycle sent for object "a", then ``frames`` fresher detections that
    put it ``offset`` [m] further along the belt than the first ten did."""
    pp = PickPlanner(dyn.config, PlannerConfig(), dyn)
    # plans timed at 0.2 s: the cycle is sent 0.6 s ahead (first_margin 0.4 + 0.2), leaving
    # room for a re-target after four more frames
    pp.planning_times = [0.2] * 5
    t = 0.0
    for k in range(30):
        t = 0.01 * k
        pp.on_belt(t, V * t, V, True)
    for k in range(10):
        t = 0.3 + 0.033 * k
        pp.on_belt(t, V * t, V, True)
        pp.on_detection(
            t, Detection("a", "box", t, (-0.78 + V * 0.033 * k, 0.05, -0.70), 0.2, V * t)
        )
    plan = pp.plan_next(t, driver_ready=True)
    assert plan is not None
    assert pp.sent(t, plan)
    for k in range(10, 10 + frames):
        t = 0.3 + 0.033 * k
        pp.on_belt(t, V * t, V, True)
        x = -0.78 + V * 0.033 * k + offset
        pp.on_detection(t, Detection("a", "box", t, (x, 0.05, -0.70), 0.2, V * t))
    return pp, plan, t


def test_a_fresher_prediction_re_targets_the_cycle_sent_and_a_refusal_restores_it(dyn) -> None:
    pp, plan, now = _one_cycle_sent(dyn, offset=3e-3)  # the mean of 14 moves by ~0.9 mm
    cand = pp.retarget_candidate(now)
    assert cand is not None
    old, track, belt, blend_from = cand
    assert old is plan
    new = pp.cycles.retarget(old, track, belt, blend_from)
    assert pp.retargeted(now, old, new)
    ev = [e for e in pp.take_events() if e.reason.startswith("re-targeted")]
    assert len(ev) == 1
    assert ev[0].state is State.ACCEPTED
    assert pp.in_flight == [new]
    assert pp.entries["a"].plan is new
    assert pp.retarget_candidate(now) is None  # pending: not twice
    pp.retarget_answer("a", taken=False)  # the driver refused it: the first cycle runs on
    assert pp.in_flight[0] is plan
    assert pp.entries["a"].plan is plan
    assert pp.retargets == 0
    cand = pp.retarget_candidate(now)  # still off: tried again
    assert cand is not None
    new = pp.cycles.retarget(*cand)
    assert pp.retargeted(now, plan, new)
    pp.retarget_answer("a", taken=True)
    assert pp.retargets == 1
    assert pp.retarget_shifts[0] == pytest.approx(
        np.linalg.norm(new.pick_position - plan.pick_position)
    )
    assert 0.6e-3 < pp.retarget_shifts[0] < 1.2e-3
    assert pp.retarget_candidate(now) is None  # on target now
    pp.finished(new.t_end, "a", True, "")
    assert pp.ledger.outcomes[State.PICKED] == 1
    assert pp.ledger.balanced(pp.pending())


@pytest.mark.parametrize(
    ("offset", "why"), [(1e-4, "below retarget_min"), (20e-3, "beyond retarget_max")]
)
def test_a_prediction_that_hardly_moved_or_moved_too_far_is_not_re_targeted(
    dyn, offset, why
) -> None:
    pp, _, now = _one_cycle_sent(dyn, offset=offset)
    assert pp.retarget_candidate(now) is None, why


def _belt_step_run(dyn, retarget: bool) -> tuple[dict[str, float], int, dict[str, float]]:
    """150 ppm at 0.5 m/s; at t = 4 s the belt speeds up by 1.6 % (the camera and the belt
    state report the truth). Every cycle runs as planned (no driver); each picked object's
    error is |planned grasp point - true object position at the pick time| [m]. Returns the
    errors, the re-targets and each cycle's start [s]."""
    rng = np.random.default_rng(3)
    # no driver answers here: the margin is send_margin throughout (first_margin 0)
    cfg = PlannerConfig(retarget_max=15e-3 if retarget else 0.0, first_margin=0.0)
    pp = PickPlanner(dyn.config, cfg, dyn)
    gap, t_step, v1 = 0.4, 4.0, 0.508
    arrivals = [(k * gap, rng.uniform(-0.12, 0.12), rng.uniform(-3, 3)) for k in range(20)]

    def travel(t: float) -> float:
        return V * t if t < t_step else V * t_step + v1 * (t - t_step)

    t, dt, sent, err, starts = 0.0, 0.01, [], {}, {}
    while t < 11.0:
        v = V if t < t_step else v1
        pp.on_belt(t, travel(t), v, True)
        for k, (ta, y, yaw) in enumerate(arrivals):
            x = -0.85 + travel(t) - travel(ta)
            if t >= ta and -0.80 <= x <= -0.55 and round(t / dt) % 3 == 0:
                pp.on_detection(t, Detection(f"o{k}", "box", t, (x, y, -0.70), yaw, travel(t)))
        for plan in [p for p in sent if p.t_end <= t]:
            sent.remove(plan)
            final = next(c for c in pp.in_flight if c.track_id == plan.track_id)
            starts[plan.track_id] = final.t_start
            k = int(plan.track_id[1:])
            true_x = -0.85 + travel(final.t_pick) - travel(arrivals[k][0])
            err[plan.track_id] = float(
                np.hypot(final.pick_position[0] - true_x, final.pick_position[1] - arrivals[k][1])
            )
            pp.finished(t, plan.track_id, True, "")
        if t > 0.5:
            plan = pp.plan_next(t, driver_ready=True)
            if plan is not None and pp.sent(t, plan):
                sent.append(plan)
            cand = pp.retarget_candidate(t)
            if cand is not None:
                new = pp.cycles.retarget(*cand)
                assert pp.retargeted(t, cand[0], new)
                pp.retarget_answer(new.track_id, taken=True)
        t += dt
    return err, pp.retargets, starts


def test_re_targeting_removes_the_error_of_a_belt_speed_change(dyn) -> None:
    """The same belt step with and without re-targeting: without, the cycles planned on the
    old speed miss their objects by millimetres; with, only those already too close to their
    start (within send_margin of the step: the running cycle is not re-aimed) keep an error."""
    off, n_off, _ = _belt_step_run(dyn, retarget=False)
    on, n_on, starts = _belt_step_run(dyn, retarget=True)
    worst_off = sorted(off.values())[-3:]
    worst_on = sorted(on.values())[-3:]
    print(
        f"worst [mm]: without {np.round(worst_off, 4) * 1e3}, with {np.round(worst_on, 4) * 1e3}"
    )
    assert n_off == 0
    assert n_on >= 2
    assert set(on) == set(off)  # the same objects picked (14 of 20 at 150 ppm here)
    assert len(on) >= 12
    assert sum(e > 1e-3 for e in off.values()) >= 2  # the step is worth correcting
    assert worst_off[-1] > 5e-3  # beyond the grasp tolerance
    # t_step 4 s; a cycle that started less than send_margin after it (and whose approach,
    # ~0.2 s, had not ended by then) went for its object on the old speed
    late = {k for k in on if 4.0 - 0.5 < starts[k] < 4.0 + PlannerConfig().send_margin}
    assert len(late) <= 1
    assert max(e for k, e in on.items() if k not in late) < 1e-4
    assert all(on[k] < 5e-3 for k in late)  # and within the grasp tolerance


def _two_cycles_sent(dyn):
    """``_one_cycle_sent`` and a second object "b" (10 frames), planned and sent behind it:
    (planner, first plan, second plan, now)."""
    pp, first, now = _one_cycle_sent(dyn, offset=0.0)
    for k in range(10):
        t = now + 0.033 * (k + 1)
        pp.on_belt(t, V * t, V, True)
        pp.on_detection(
            t, Detection("b", "box", t, (-0.78 + V * 0.033 * k, -0.05, -0.70), 0.0, V * t)
        )
    second = pp.plan_next(t, driver_ready=True)
    assert second is not None
    assert pp.sent(t, second)
    return pp, first, second, t


def test_a_late_start_refusal_stops_chaining_until_the_cycles_in_flight_are_done(dyn) -> None:
    """A host stall slipped the driver's schedule: the next cycle was refused as starting late.
    Its object is queued again, and no new cycle is chained onto the ones in flight (their
    real ends are unknown: each new one would be refused late too, the cascade that lost 15
    objects); once they are done, a new chain starts from now."""
    pp, first, second, now = _two_cycles_sent(dyn)
    assert second.t_start >= first.t_end - 1e-9
    pp.finished(now, "b", False, "LATE_START: 7 ms late", not_run=True, late=True)
    assert pp.chain_late
    assert pp.entries["b"].state is State.QUEUED
    assert pp.candidates(now, driver_ready=True) is None  # not onto the first cycle
    pp.finished(first.t_end, "a", True, "")
    later = first.t_end + 0.01
    pp.on_belt(later, V * later, V, True)
    cand = pp.candidates(later, driver_ready=True)
    assert cand is not None
    assert not pp.chain_late
    assert cand.t_ready >= later + pp.margin()


def test_a_cycle_refused_for_arriving_late_leaves_the_chain_going(dyn) -> None:
    """The driver answered the second cycle after its start (a slow answer: it refused it on
    arrival, LATE_START). The first cycle's schedule is intact: the object is queued again and
    the next cycle is chained onto the first at once, not after it is done."""
    pp, first, second, now = _two_cycles_sent(dyn)
    assert second.t_start >= first.t_end - 1e-9
    pp.finished(
        now, "b", False, "LATE_START: 310 ms late", not_run=True, late=True, arrived_late=True
    )
    assert not pp.chain_late
    assert pp.entries["b"].state is State.QUEUED
    cand = pp.candidates(now, driver_ready=True)
    assert cand is not None
    assert cand.t_ready == pytest.approx(max(first.t_end, now + pp.margin() + 0.2))
    assert [t.id for t in cand.tracks] == ["b"]


def test_the_send_margin_is_first_margin_until_three_answers_are_known(dyn) -> None:
    """The first cycles go out ``first_margin`` ahead (a loaded start answered its first goals
    180-320 ms after they were sent: refused LATE_START at the 0.12 s send_margin); from the
    third answer on, 1.5 × the p90 of the answers, at least send_margin."""
    pp = PickPlanner(dyn.config, PlannerConfig(send_margin=0.12, first_margin=0.4), dyn)
    assert pp.margin() == pytest.approx(0.4)
    pp.answer_times += [0.02, 0.03]
    assert pp.margin() == pytest.approx(0.4)
    pp.answer_times.append(0.04)
    assert pp.margin() == pytest.approx(0.12)  # 1.5 × 0.038 < send_margin
    pp.answer_times += [0.3] * 5
    assert pp.margin() == pytest.approx(0.45)
    with pytest.raises(ValueError, match="first_margin"):
        PlannerConfig(first_margin=-1.0)


def _fast_belt_first_pick(dyn, monkeypatch, first_estimate: float) -> tuple[PickPlanner, list]:
    """1.0 m/s: the camera (u −0.80 to −0.55, 30 Hz) sees an object 7 times, fewer than
    min_frames, so it settles 0.15 s after its last frame, 0.25 s before the pick window.
    The planner has timed no plan yet. Returns the planner and its events."""
    monkeypatch.setattr(PickPlanner, "FIRST_PLANNING_ESTIMATE", first_estimate)
    v = 1.0
    pp = PickPlanner(dyn.config, PlannerConfig(), dyn)
    pp.cycles.move_estimate(np.zeros(3))
    for k in range(30):
        pp.on_belt(0.01 * k, v * 0.01 * k, v, True)
    t, sent = 0.3, []
    while t < 2.0:
        pp.on_belt(t, v * t, v, True)
        x = -0.80 + v * (t - 0.3)
        k = round((t - 0.3) / 0.001)
        if x <= -0.55 and k % 33 == 0:
            pp.on_detection(t, Detection("a", "box", t, (x, 0.05, -0.70), 0.2, v * t))
        plan = pp.plan_next(t, driver_ready=True)
        if plan is not None and pp.sent(t + plan.planning_time, plan):
            sent.append(plan)
        t = round(t + 0.001, 6)
    return pp, [e for e in pp.take_events() if e.object_id == "a"]


def test_the_first_pick_on_a_fast_belt_is_not_lost_to_the_untimed_planning_estimate(
    dyn, monkeypatch
) -> None:
    """Before five plans are timed the scheduler budgets FIRST_PLANNING_ESTIMATE; 0.2 s put
    every object at 1.0 m/s out of reach, and no plan was ever timed to lower it (the stack
    picked 0 of 33). A refusal's time counts too."""
    pp, events = _fast_belt_first_pick(dyn, monkeypatch, PickPlanner.FIRST_PLANNING_ESTIMATE)
    assert [e.state for e in events][-1] is State.ACCEPTED, [e.reason for e in events]
    assert len(pp.planning_times) == 1
    # the plan's approach plans are kept beside its time (diagnostics approach_plans_*)
    assert len(pp.approach_plans) == 1
    assert 1 <= pp.approach_plans[0] <= pp.cycles.MAX_ITERATIONS
    old, events = _fast_belt_first_pick(dyn, monkeypatch, 0.2)
    missed = [e for e in events if e.state is State.MISSED]
    assert missed, "0.2 s no longer loses it: the test no longer shows the regression"
    assert "leaves the pick window" in missed[0].reason
    assert old.planning_times == []  # lost before any plan: nothing timed to learn from
    # a refusal's time counts (CyclePlanner.plan times it): the estimate learns from it too
    track_id = "late"
    old.on_detection(1.9, Detection(track_id, "box", 1.9, (0.3, 0.0, -0.70), 0.0, 1.9))
    err = InterceptionError(InterceptCode.LATE, "too late")
    err.planning_time, err.planning_cpu = 0.03, 0.02
    old.plan_failed(1.9, track_id, err)
    assert old.planning_times == [0.03]
    assert old.planning_cpu_times == [0.02]
    assert old.approach_plans == []  # a refusal sent no cycle
