"""The control core without ROS: splicing continuity, stop limits, outputs, goal outcomes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from driver_helpers import PICK, PLACE, adept_from_home, make_controller

from par4_driver.control.controller import GoalStatus, Mode
from par4_driver.control.execution import (
    GoalRejected,
    ResultCode,
    SplicedTrajectory,
    plan_from_points,
)
from par4_planner.motion.cycle import Law, MoveOptions, plan_move

DT = 1e-3


def make(dyn, fidelity: str = "ideal", **params):
    return make_controller(dyn, fidelity, **params)


def plan_of(ctl, samples, start: float, outputs=()):
    plan = plan_from_points(
        ["joint_1", "joint_2", "joint_3", "joint_4"],
        samples.t.tolist(),
        samples.q.tolist(),
        samples.qd.tolist(),
        samples.qdd.tolist(),
        samples.tau.tolist(),
        ctl.limits,
        outputs=outputs,
        known_outputs=ctl.params.outputs,
    )
    plan.start = start
    return plan


def run(ctl, t0: float, t1: float, log: list) -> float:
    t = t0
    while t < t1:
        t += DT
        ctl.step(t)
        log.append((t, *(a.copy() for a in ctl.desired), ctl.measured[0].copy()))
    return t


def test_splice_keeps_position_velocity_acceleration_continuous(dyn) -> None:
    ctl, _ = make(dyn, blend_time=0.15)
    a, b = adept_from_home(dyn)
    log: list = []
    g1 = ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, a.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED
    g2 = ctl.submit(plan_of(ctl, b.samples, t), t)
    t = run(ctl, t, t + 0.5 * b.duration, log)
    # Splicing adds the correction's acceleration to the new plan's: a plan that already uses
    # the drives' peak torque (time-optimal at 150 m/s²) cannot be spliced in mid-motion (the
    # checker refuses it: test_splice_beyond_the_torque_limit_is_refused); one at 50 m/s² can.
    other = plan_move(
        dyn.config,
        PICK,
        np.array([0.0, 0.2, -0.6, 0.3]),
        MoveOptions(law=Law.TIME_OPTIMAL, a_max=50.0),
        dynamics=dyn,
    )
    k0 = len(log)
    g3 = ctl.submit(plan_of(ctl, other.samples, t), t)
    assert g2.status is GoalStatus.PREEMPTED
    assert g2.code is ResultCode.PREEMPTED
    t = run(ctl, t, t + other.duration + 0.1, log)
    assert g3.status is GoalStatus.SUCCEEDED, g3.message
    q = np.array([e[1] for e in log])
    qd = np.array([e[2] for e in log])
    qdd = np.array([e[3] for e in log])
    sl = slice(k0 - 20, k0 + 80)  # around the splice
    jmax = dyn.config.joint_limits.acceleration_max
    assert np.abs(np.diff(q[sl], axis=0)).max() <= np.abs(qd[sl]).max() * DT * 1.05
    assert np.abs(np.diff(qd[sl], axis=0)).max() <= np.abs(qdd[sl]).max() * DT * 1.05
    assert np.abs(qdd[sl]).max() <= jmax
    np.testing.assert_allclose(q[-1], other.samples.q[-1], atol=1e-9)


def test_stop_is_jerk_limited_and_ends_at_rest(dyn) -> None:
    ctl, _ = make(dyn, "servo")
    a, b = adept_from_home(dyn)
    log: list = []
    ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, a.duration + 0.05, log)
    goal = ctl.submit(plan_of(ctl, b.samples, t), t)
    k_peak = int(np.argmax(np.abs(b.samples.qd).max(axis=1)))
    t = run(ctl, t, t + b.samples.t[k_peak], log)
    k0 = len(log)
    ctl.stop(t, "test stop")
    assert ctl.mode is Mode.STOPPING
    t = run(ctl, t, t + 0.3, log)
    assert ctl.mode is Mode.IDLE
    assert goal.code is ResultCode.STOPPED
    assert "test stop" in goal.message
    qd = np.array([e[2] for e in log[k0 - 1 :]])
    qdd = np.array([e[3] for e in log[k0 - 1 :]])
    p = ctl.params
    assert np.abs(qd[0]).max() > 5.0
    assert np.abs(qd[-1]).max() < 1e-9
    assert np.abs(qdd).max() <= p.stop_acceleration * (1 + 1e-9)
    assert np.abs(np.diff(qdd, axis=0)).max() / DT <= p.stop_jerk * 1.001
    assert np.abs(ctl.hw.tau).max() <= dyn.config.drives.torque_peak


def test_outputs_fire_at_their_time(dyn) -> None:
    ctl, hw = make(dyn)
    a, _ = adept_from_home(dyn)
    goal = ctl.submit(
        plan_of(ctl, a.samples, 0.0, [(0.02, "vacuum", True), (0.0555, "vacuum", False)]), 0.0
    )
    run(ctl, 0.0, a.duration + 0.05, [])
    assert [(round(t, 4), v) for t, _, v in goal.fired] == [(0.02, True), (0.056, False)]
    assert [v for _, _, v in hw.output_log] == [True, False]
    for (t, _, _), want in zip(hw.output_log, (0.02, 0.0555), strict=True):
        assert want <= t <= want + DT + 1e-12


def test_rejections_without_ros(dyn) -> None:
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    names = ["joint_1", "joint_2", "joint_3", "joint_4"]
    with pytest.raises(GoalRejected) as err:
        plan_from_points(names, [0.1, 0.1], [q0.tolist()] * 2, [], [], [], ctl.limits)
    assert err.value.code is ResultCode.NON_MONOTONIC_TIME
    with pytest.raises(GoalRejected) as err:
        plan_from_points(names, [0.1], [[0.0, 0.0, 0.0]], [], [], [], ctl.limits)
    assert err.value.code is ResultCode.INVALID_GOAL
    jump = plan_from_points(names, [0.0, 0.5], [(q0 + 0.3).tolist()] * 2, [], [], [], ctl.limits)
    with pytest.raises(GoalRejected) as err:
        ctl.submit(jump, 0.0)
    assert err.value.code is ResultCode.DISCONTINUOUS_START
    ctl.disable()
    ok = plan_from_points(names, [0.5], [q0.tolist()], [], [], [], ctl.limits)
    with pytest.raises(GoalRejected) as err:
        ctl.submit(ok, 0.0)
    assert err.value.code is ResultCode.NOT_ACTIVE


def test_stalled_axis_trips_the_watchdog_and_reset_recovers(dyn) -> None:
    ctl, hw = make(dyn, "servo")
    a, b = adept_from_home(dyn)
    ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, a.duration + 0.05, [])
    hw.inject(stall_axis=2)
    goal = ctl.submit(plan_of(ctl, b.samples, t), t)
    t = run(ctl, t, t + b.duration, [])
    # the goal's path tolerance catches the stall first: abort and controlled stop
    assert goal.code is ResultCode.PATH_TOLERANCE_VIOLATED
    assert "joint_2 following error" in goal.message
    assert ctl.mode in (Mode.IDLE, Mode.FAULT)
    hw.inject(stall_axis=0)
    assert ctl.reset(t).ok
    assert ctl.mode is Mode.IDLE
    X = dyn.kin.pose_from_joints(ctl.desired[0])
    back = plan_move(
        dyn.config,
        np.r_[X[:3], dyn.kin.tool_yaw(X[3])],
        PLACE,
        MoveOptions(law=Law.TIME_OPTIMAL),
        dynamics=dyn,
    )
    g = ctl.submit(plan_of(ctl, back.samples, t), t)
    run(ctl, t, t + back.duration + 0.1, [])
    assert g.status is GoalStatus.SUCCEEDED, g.message


def _at_pick(dyn):
    """An ideal controller holding at PICK, the two moves of a cycle, the log, t and a start."""
    ctl, _ = make(dyn, "ideal")
    a, _ = adept_from_home(dyn)
    go = plan_move(dyn.config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    back = plan_move(dyn.config, PLACE, PICK, MoveOptions(), dynamics=dyn)
    log: list = []
    ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, a.duration + 0.02, log)
    return ctl, go, back, log, t, t + 0.01


def test_queued_goals_run_back_to_back(dyn) -> None:
    """Goals stamped to start when the previous one ends: no gap, no preemption, no jump."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g1 = ctl.submit(plan_of(ctl, go.samples, start), t)
    assert ctl.goal is g1  # idle robot: g1 is active at once and holds until its start
    g2 = ctl.submit(plan_of(ctl, back.samples, start + go.duration), t)
    assert ctl.pending is g2  # g2 waits for its start while g1 runs
    t = run(ctl, t, start + go.duration + back.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert g2.status is GoalStatus.SUCCEEDED, g2.message
    qd = np.array([e[2] for e in log])
    q = np.array([e[1] for e in log])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05
    np.testing.assert_allclose(q[-1], back.samples.q[-1], atol=1e-9)


@pytest.mark.parametrize("offset", [0.0, 0.37e-3])
def test_a_hand_over_follows_the_plan_without_a_splice_check(dyn, offset, monkeypatch) -> None:
    """A queued goal that continues the running one takes over with no correction and no
    re-check (the blend check cost 2–6 ms of a 1 ms period: an overrun at every back-to-back
    cycle), whether the period falls on the junction or just after it. (A late period after
    it starts it on schedule through a checked splice: ``test_a_queued_goal_a_late_period_
    passed_starts_on_its_schedule``.)"""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g1 = ctl.submit(plan_of(ctl, go.samples, start), t)
    g2 = ctl.submit(plan_of(ctl, back.samples, start + go.duration), t)
    t = run(ctl, t, start + go.duration - 2 * DT, log)
    calls: list = []
    monkeypatch.setattr(ctl.checker, "check_samples", lambda *a, **k: calls.append(a))
    t = start + go.duration + offset  # the first period at or after the junction
    ctl.step(t)
    assert ctl.goal is g2
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert calls == []
    assert isinstance(ctl.motion, SplicedTrajectory)
    assert ctl.motion.delta is None
    want = plan_of(ctl, back.samples, 0.0).sample(offset)
    for got, exp in zip(ctl.desired, want[:3], strict=True):
        np.testing.assert_allclose(got, exp, atol=1e-12)
    t = run(ctl, t, start + go.duration + back.duration + 0.05, log)
    assert g2.status is GoalStatus.SUCCEEDED, g2.message


def test_a_stop_repeated_every_period_still_stops(dyn) -> None:
    """A watchdog that fires every period must not restart (and so freeze) the stop."""
    ctl, _ = make(dyn)
    a, _ = adept_from_home(dyn)
    goal = ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, 0.5 * a.duration, [])
    assert np.abs(ctl.desired[1]).max() > 1.0  # moving fast
    q_at_stop = ctl.desired[0].copy()
    for _ in range(400):
        t += DT
        ctl.stop(t, "watchdog")
        ctl.step(t)
    assert goal.code is ResultCode.STOPPED
    assert ctl.mode is Mode.IDLE
    assert np.abs(ctl.desired[1]).max() < 1e-6
    assert np.abs(ctl.desired[0] - q_at_stop).max() > 1e-3  # it decelerated over a distance


@pytest.mark.parametrize("early", [0.005, 0.015])
def test_a_queued_goal_due_just_before_the_end_waits_for_it(dyn, early) -> None:
    """A schedule that slipped a few ms (late period, late start) must not become a preemption."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g1 = ctl.submit(plan_of(ctl, go.samples, start), t)
    g2 = ctl.submit(plan_of(ctl, back.samples, start + go.duration - early), t)
    assert early < ctl.params.queue_slip
    t = run(ctl, t, start + go.duration + back.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert g2.status is GoalStatus.SUCCEEDED, g2.message
    # it slipped to g1's end (the usual hand-over window: up to two periods before it)
    assert g2.plan.start >= start + go.duration - 2 * DT - 1e-9
    q = np.array([e[1] for e in log])
    qd = np.array([e[2] for e in log])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05


def test_a_late_goal_that_starts_where_the_robot_holds_slips_instead_of_jumping(dyn) -> None:
    """The bench's rejected cycles: the next goal of a back-to-back chain reached the driver a
    few ms after its stamped start, with the robot at rest where that goal begins; sampling
    it at its late time skipped its beginning (a jump: DISCONTINUOUS_START). It starts late
    from its first point instead (the schedule slips), and a late goal that begins elsewhere is
    still refused."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g1 = ctl.submit(plan_of(ctl, go.samples, start), t)
    t = run(ctl, t, start + go.duration + 0.01, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    late = start + go.duration  # stamped at g1's end, arriving 10 ms after it
    g2 = ctl.submit(plan_of(ctl, back.samples, late), t)
    assert g2.plan.start == pytest.approx(t)  # slipped to its arrival
    n0 = len(log)
    t = run(ctl, t, t + back.duration + 0.05, log)
    assert g2.status is GoalStatus.SUCCEEDED, g2.message
    q = np.array([e[1] for e in log[n0 - 1 :]])
    qd = np.array([e[2] for e in log[n0 - 1 :]])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05  # no jump
    np.testing.assert_allclose(q[-1], back.samples.q[-1], atol=1e-9)
    # late and not where the robot is (it is at PICK now): refused, as before
    with pytest.raises(GoalRejected) as err:
        ctl.submit(plan_of(ctl, back.samples, t - 0.01), t)
    assert err.value.code is ResultCode.DISCONTINUOUS_START


@pytest.mark.parametrize("early", [0.03, 0.08])
def test_a_goal_that_continues_the_running_one_but_is_stamped_early_follows_it(dyn, early) -> None:
    """Under load the bench's chain fell behind the robot's slipped schedule: the next cycle,
    which begins where the running one ends, arrived stamped before that end (more than
    queue_slip) and was spliced into the motion at its stamp (LIMIT_VIOLATED,
    DISCONTINUOUS_START). It follows on at the running trajectory's end instead."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g1 = ctl.submit(plan_of(ctl, go.samples, start), t)
    assert early > ctl.params.queue_slip
    t = run(ctl, t, start + go.duration - early - 0.01, log)  # it arrives while g1 runs
    g2 = ctl.submit(plan_of(ctl, back.samples, start + go.duration - early), t)
    assert g2.plan.start == pytest.approx(start + go.duration)
    n0 = len(log)
    t = run(ctl, t, start + go.duration + back.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert g2.status is GoalStatus.SUCCEEDED, g2.message
    q = np.array([e[1] for e in log[n0 - 1 :]])
    qd = np.array([e[2] for e in log[n0 - 1 :]])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05
    np.testing.assert_allclose(q[-1], back.samples.q[-1], atol=1e-9)


def test_a_late_period_does_not_hurt_the_servo_following_error(dyn) -> None:
    """This machine's vCPUs are preempted for milliseconds: a period 6 ms late must not make
    the servo's following error jump (the drive extrapolating the last set-point did: 0.8 deg
    on the Adept cycle); the command carries the motion, which the drive follows meanwhile."""
    import math

    from par4_planner.tools.adept_demo import concatenate

    def max_error(late: float) -> float:
        ctl, _ = make(dyn, "servo")
        a, _ = adept_from_home(dyn)
        ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
        t = run(ctl, 0.0, a.duration + 0.2, [])
        go = plan_move(dyn.config, PICK, PLACE, MoveOptions(), dynamics=dyn)
        back = plan_move(dyn.config, PLACE, PICK, MoveOptions(), dynamics=dyn)
        cycle = concatenate(go.samples, back.samples)
        start = t + 0.01
        ctl.submit(plan_of(ctl, cycle, start), t)
        ctl.max_following_error = 0.0
        for t_late in np.linspace(start + 0.02, start + cycle.t[-1] - 0.02, 5):
            while t < t_late:
                t += DT
                ctl.step(t)
            t += late  # this period comes late
            ctl.step(t)
        run(ctl, t, start + cycle.t[-1], [])
        return math.degrees(ctl.max_following_error)

    on_time, late = max_error(0.0), max_error(0.006)
    assert on_time < 0.1
    assert late <= 1.5 * on_time, (on_time, late)


def _chain(ctl, go, back, start: float, n: int, t: float) -> tuple[list, list[float]]:
    """Submit ``n`` alternating go/back goals stamped back to back from ``start`` at time t."""
    goals, starts = [], []
    s = start
    for k in range(n):
        move = go if k % 2 == 0 else back
        goals.append(ctl.submit(plan_of(ctl, move.samples, s), t))
        starts.append(s)
        s += move.duration
    return goals, starts


def test_a_chain_of_queued_goals_runs_back_to_back(dyn) -> None:
    """A client that sends a chain ahead (4 goals while the first runs): each starts at its stamp,
    every one succeeds, and the set-point never jumps."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 5, t)
    assert ctl.goal is goals[0]
    assert ctl.queue == goals[1:]
    t = run(ctl, t, starts[-1] + back.duration + 0.05, log)
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 5, [g.message for g in goals]
    assert [g.plan.start for g in goals] == pytest.approx(starts)
    assert [g.started_at for g in goals] == pytest.approx(starts)  # the result's actual_start
    q = np.array([e[1] for e in log])
    qd = np.array([e[2] for e in log])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05


def test_a_full_queue_refuses_the_new_goal_and_keeps_the_queued_ones(dyn) -> None:
    ctl, go, back, log, t, start = _at_pick(dyn)
    ctl.set_params(replace(ctl.params, queue_depth=2))
    goals, starts = _chain(ctl, go, back, start, 3, t)  # one running, two queued
    end = starts[-1] + go.duration
    with pytest.raises(GoalRejected, match="queue is full") as err:
        ctl.submit(plan_of(ctl, back.samples, end), t)
    assert err.value.code is ResultCode.INVALID_GOAL
    assert ctl.queue == goals[1:]
    t = run(ctl, t, end + 0.05, log)
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in goals]


def test_a_queued_goal_replaces_those_at_or_after_its_start_and_cancel_removes_one(dyn) -> None:
    ctl, go, back, _log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 4, t)  # running + 3 queued
    # a new plan for goal 2's time that does not end when goal 2 did (a slower move)
    slower = plan_move(dyn.config, PICK, PLACE, MoveOptions(a_max=100.0), dynamics=dyn)
    newer = ctl.submit(plan_of(ctl, slower.samples, starts[2]), t)
    assert goals[2].status is GoalStatus.PREEMPTED
    assert goals[3].status is GoalStatus.PREEMPTED
    assert ctl.queue == [goals[1], newer]
    ctl.cancel(goals[1], t)
    assert goals[1].status is GoalStatus.CANCELED
    assert ctl.queue == [newer]


def test_cancel_finds_its_goal_by_identity_among_queued_ones(dyn) -> None:
    """Cancelling the running goal while others are queued stops the robot (CANCELED), and a
    queued goal behind another is removed. ``goal in queue`` compared goals field by field, their
    plans' arrays too: 'operands could not be broadcast' for plans of different lengths (the
    planner's cancel of a broken chain failed and the robot ran on), an ambiguous truth value
    for equal ones."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, _ = _chain(ctl, go, back, start, 4, t)  # running + 3 queued
    t = run(ctl, t, start + 0.3 * go.duration, log)
    ctl.cancel(goals[2], t)  # behind goals[1] in the queue
    assert goals[2].status is GoalStatus.CANCELED
    assert ctl.queue == [goals[1], goals[3]]
    ctl.cancel(goals[0], t)
    t = run(ctl, t, t + 0.3, log)
    assert goals[0].status is GoalStatus.CANCELED, goals[0].message
    assert ctl.mode is Mode.IDLE
    assert np.abs(ctl.desired[1]).max() == 0.0  # stopped


def _bumped(samples, amp: float):
    """The same motion with a smooth detour of ``amp`` rad on joint_1 in its middle: the same
    duration, start and end (a re-targeted cycle). b = sin⁴(πt/T) and its exact derivatives."""
    from dataclasses import replace as dc_replace

    T = samples.t[-1]
    w = np.pi / T
    sn, cs = np.sin(w * samples.t), np.cos(w * samples.t)
    b = np.stack([sn**4, 4 * sn**3 * cs * w, (12 * sn**2 * cs**2 - 4 * sn**4) * w**2])
    q, qd, qdd = samples.q.copy(), samples.qd.copy(), samples.qdd.copy()
    q[:, 0] += amp * b[0]
    qd[:, 0] += amp * b[1]
    qdd[:, 0] += amp * b[2]
    return dc_replace(samples, q=q, qd=qd, qdd=qdd)


def test_a_replan_of_a_queued_slot_replaces_that_goal_only(dyn) -> None:
    """A goal stamped like a queued one that ends when and where it does (a re-targeted pick
    cycle): it replaces that goal only; the chain after it stays and runs."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 4, t)  # running + 3 queued
    # stamped 3 µs off (the node maps each goal's ROS stamp with an offset read anew)
    newer = ctl.submit(plan_of(ctl, _bumped(go.samples, 2e-3), starts[2] + 3e-6), t)
    assert goals[2].status is GoalStatus.PREEMPTED
    assert "same slot" in goals[2].message
    assert goals[2].replanned  # logged as routine, not as a warning
    assert ctl.queue == [goals[1], newer, goals[3]]
    t = run(ctl, t, starts[3] + back.duration + 0.05, log)
    done = [goals[0], goals[1], newer, goals[3]]
    assert [g.status for g in done] == [GoalStatus.SUCCEEDED] * 4, [g.message for g in done]
    assert newer.started_at == pytest.approx(starts[2])
    assert goals[3].started_at == pytest.approx(starts[3])
    # the detour was run: joint_1 half-way through slot 2 is 2 mrad off the original plan
    tl = np.array([e[0] for e in log])
    k = int(np.argmin(np.abs(tl - (starts[2] + go.duration / 2))))
    original = np.interp(tl[k] - starts[2], go.samples.t, go.samples.q[:, 0])
    assert log[k][1][0] - original == pytest.approx(2e-3, abs=1e-4)


def test_a_replan_of_a_queued_slot_due_within_two_periods_replaces_it_in_the_queue(dyn) -> None:
    """The re-plan of a queued slot that arrives less than two periods before the slot's start
    (a re-target delayed by the machine) still replaces that queued goal only: the running goal
    ends as planned and hands over, the re-plan runs in the slot, the chain after it stays. It
    was activated at once instead: the running goal handed over 2 ms early, the queued original
    stayed in the queue and then preempted its own re-plan at its start (an object picked by
    the robot but counted aborted, the next one missed)."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)  # running + 2 queued
    t = run(ctl, t, starts[1] - 1.5 * DT, log)  # 1.5 periods before slot 1 starts
    assert ctl.goal is goals[0]
    assert ctl.queue == goals[1:]
    newer = ctl.submit(plan_of(ctl, _bumped(back.samples, 2e-3), starts[1] + 3e-6), t)
    assert goals[1].status is GoalStatus.PREEMPTED
    assert goals[1].replanned
    assert ctl.goal is goals[0]
    assert ctl.queue == [newer, goals[2]]
    t = run(ctl, t, starts[2] + go.duration + 0.05, log)
    done = [goals[0], newer, goals[2]]
    assert [g.status for g in done] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in done]
    assert newer.started_at == pytest.approx(starts[1])
    assert goals[2].started_at == pytest.approx(starts[2])


def test_a_replan_of_the_active_goal_before_its_start_keeps_the_queue(dyn) -> None:
    """The active goal still waiting for its start (an idle robot holds it active): its slot's
    re-plan replaces it; the queued goals are not touched (they were all replaced before: a
    same-stamp goal went to the queue and replaced every later one)."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)
    assert ctl.goal is goals[0]
    assert t < starts[0]
    newer = ctl.submit(plan_of(ctl, _bumped(go.samples, 2e-3), starts[0] - 3e-6), t)
    assert goals[0].status is GoalStatus.PREEMPTED
    assert ctl.goal is newer
    assert ctl.queue == goals[1:]
    t = run(ctl, t, starts[2] + go.duration + 0.05, log)
    done = [newer, goals[1], goals[2]]
    assert [g.status for g in done] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in done]
    assert newer.started_at == pytest.approx(starts[0])


def test_a_replan_of_the_running_slot_is_spliced_in_and_the_chain_stays(dyn) -> None:
    """The same for the goal that is running: it is spliced in at once (the correction fades
    over the blend), keeps the running schedule, and the queued goals still follow. Its
    outputs already due were switched by the goal it re-plans: not again (a vacuum closing
    when the re-plan arrives, wherever the tool is then), the later ones at their time."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    ctl.cancel(ctl.goal, t)  # the first goal again, with outputs
    ctl.queue.clear()
    outs = [(0.1 * go.duration, "vacuum", True), (0.7 * go.duration, "vacuum", False)]
    goals = [ctl.submit(plan_of(ctl, go.samples, start, outs), t)]
    starts = [start, start + go.duration, start + go.duration + back.duration]
    goals.append(ctl.submit(plan_of(ctl, back.samples, starts[1]), t))
    goals.append(ctl.submit(plan_of(ctl, go.samples, starts[2]), t))
    t = run(ctl, t, starts[0] + 0.2 * go.duration, log)
    assert [v for _, _, v in goals[0].fired] == [True]
    k0 = len(log)
    newer = ctl.submit(plan_of(ctl, _bumped(go.samples, 2e-3), starts[0] + 3e-6, outs), t)
    assert goals[0].status is GoalStatus.PREEMPTED
    assert ctl.goal is newer
    assert ctl.queue == goals[1:]
    assert newer.plan.start == pytest.approx(starts[0])
    t = run(ctl, t, starts[2] + go.duration + 0.05, log)
    done = [newer, goals[1], goals[2]]
    assert [g.status for g in done] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in done]
    assert goals[1].started_at == pytest.approx(starts[1])
    assert [(round(tf / go.duration, 2), v) for tf, _, v in newer.fired] == [(0.7, False)]
    # no jump at the splice: each step is within the speed the set-point has
    q = np.array([e[1] for e in log[k0 - 5 : k0 + 100]])
    qd = np.array([e[2] for e in log[k0 - 5 : k0 + 100]])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05


@pytest.mark.parametrize("at", [0.6, 0.95])
def test_a_replan_that_arrives_after_it_departs_from_the_running_goal_is_refused(dyn, at) -> None:
    """A re-plan of the running slot is a promise about what is still to come. One that
    departs from the part already run by more than replan_tolerance (a re-targeted pick cycle
    answered late by a loaded machine: spliced in after the grasp, its correction faded
    through it and the grasp failed 5.5 mm off) is refused, LATE_START; the running goal runs
    on untouched, the chain after it stays. Also at 95 %, where the re-plan (a detour in the
    middle, as a re-target's grasp) is back on the running plan: the past counts, not the
    present (a re-target 53 ms before its cycle's end was spliced in). The same re-plan at
    20 %, where it departs by less, is spliced in (test above)."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)
    t = run(ctl, t, starts[0] + at * go.duration, log)
    bumped = _bumped(go.samples, 2e-3)  # 2 mrad off the running plan half-way
    k0 = len(log)
    with pytest.raises(GoalRejected, match="too late to splice") as err:
        ctl.submit(plan_of(ctl, bumped, starts[0] + 3e-6), t)
    assert err.value.code is ResultCode.LATE_START
    assert "departs from it (by 0.0020 rad on joint_1" in str(err.value)
    assert ctl.goal is goals[0]
    assert ctl.queue == goals[1:]
    t = run(ctl, t, starts[2] + go.duration + 0.05, log)
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in goals]
    # the running plan was followed exactly after the refusal, to its end
    rest = [e for e in log[k0:] if e[0] <= starts[1]]
    assert len(rest) >= 5  # the rest of the 0.12 s move
    tl = np.array([e[0] for e in rest])
    q = np.array([e[1] for e in rest])
    planned = np.array(
        [np.interp(tl - starts[0], go.samples.t, go.samples.q[:, j]) for j in range(4)]
    ).T
    assert np.abs(q - planned).max() < 1e-5


def test_a_goal_taken_up_in_its_past_does_not_switch_its_past_outputs_late(dyn) -> None:
    """A goal that is not a re-plan of the running slot (stamped 1 ms off it: another slot for
    the driver), spliced in a fifth into its schedule: its vacuum-on, due 10 % into it, is not
    switched late at the splice (wherever the tool is then); its later output is, on time."""
    ctl, go, _back, log, t, start = _at_pick(dyn)
    ctl.cancel(ctl.goal, t)
    ctl.queue.clear()
    first = ctl.submit(plan_of(ctl, go.samples, start), t)
    t = run(ctl, t, start + 0.2 * go.duration, log)
    outs = [(0.1 * go.duration, "vacuum", True), (0.7 * go.duration, "vacuum", False)]
    other = ctl.submit(plan_of(ctl, go.samples, start + 1e-3, outs), t)
    assert first.status is GoalStatus.PREEMPTED
    assert not first.replanned
    assert ctl.goal is other
    t = run(ctl, t, start + go.duration + 0.05, log)
    assert other.status is GoalStatus.SUCCEEDED, other.message
    assert [(round(tf / go.duration, 2), v) for tf, _, v in other.fired] == [(0.7, False)]


def test_a_slipped_queued_goal_takes_its_chain_along(dyn) -> None:
    """A period 30 ms late (more than queue_slip) at a queued goal's start: that goal slips to
    it, and the goals queued after it, which continue it, slip too instead of preempting it."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)
    t = run(ctl, t, starts[1] - DT, log)
    t = starts[1] + 0.03  # the late period
    ctl.step(t)
    assert ctl.goal is goals[1]
    assert goals[1].plan.start == pytest.approx(t)
    assert goals[1].started_at == pytest.approx(t)  # reported as the actual start
    assert goals[2].plan.start == pytest.approx(t + back.duration)
    t = run(ctl, t, goals[2].plan.start + go.duration + 0.05, log)
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in goals]


@pytest.mark.parametrize("late", [0.002, 0.005, 0.012])
def test_a_queued_goal_a_late_period_passed_starts_on_its_schedule(dyn, late) -> None:
    """A period ``late`` s late at a queued goal's start (a host stall, within catch_up): the
    goal starts on its schedule, spliced in: no slip (a cycle that meets the belt on time; a
    slip beyond the client's start tolerance was refused, LATE_START), no jump, on its plan
    once the blend is over, and the chain after it keeps its starts."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)
    for g in goals:
        g.plan.start_tolerance = 0.002  # the planner's 2 ms
    t = run(ctl, t, starts[1] - DT, log)
    k0 = len(log)
    t = starts[1] + late  # the late period
    ctl.step(t)
    log.append((t, ctl.desired[0].copy(), ctl.desired[1].copy()))
    assert ctl.goal is goals[1], goals[1].message
    assert ctl.caught_up == 1
    assert goals[1].plan.start == pytest.approx(starts[1])
    assert goals[1].started_at == pytest.approx(starts[1])
    assert goals[2].plan.start == pytest.approx(starts[2])
    t = run(ctl, t, starts[2] + go.duration + 0.05, log)
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 3, [g.message for g in goals]
    # no jump at the splice: the set-point moves by what its speed allows (the late step
    # spans the whole late period)
    q = np.array([e[1] for e in log[k0 - 3 : k0 + 80]])
    qd = np.array([e[2] for e in log[k0 - 3 : k0 + 80]])
    tl = np.array([e[0] for e in log[k0 - 3 : k0 + 80]])
    step = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert np.all(step <= np.abs(qd).max() * np.diff(tl) * 1.05 + 1e-9)
    # on the plan, on schedule, once the blend is over
    tb = starts[1] + late + ctl.params.blend_time + 2 * DT  # the blend starts at the late step
    kb = int(np.argmin(np.abs(np.array([e[0] for e in log]) - tb)))
    want = goals[1].plan.sample(log[kb][0] - starts[1])[0]
    np.testing.assert_allclose(log[kb][1], want, atol=1e-9)


@pytest.mark.parametrize("late", [0.0004, 0.004, 0.02])
def test_a_goal_that_arrives_late_at_an_idle_robot_starts_on_its_schedule(dyn, late) -> None:
    """A goal that reaches the idle robot ``late`` s after its stamp (validated slowly on a
    loaded machine; within catch_up): it starts on its schedule through a splice instead of
    slipping past its 2 ms start tolerance (LATE_START: its object lost), without a jump."""
    ctl, go, _back, log, t, _start = _at_pick(dyn)
    t = run(ctl, t, t + 0.6, log)  # the goal tolerance is met: idle
    assert ctl.mode.value == "idle"
    plan = plan_of(ctl, go.samples, t - late)
    plan.start_tolerance = 0.002
    k0 = len(log)
    g = ctl.submit(plan, t)
    assert g.plan.start == pytest.approx(t - late)
    # beyond a period: caught up through a checked splice; within one: its own plan, no splice
    assert ctl.caught_up == (1 if late > DT else 0)
    t = run(ctl, t, t + go.duration + 0.05, log)
    assert g.status is GoalStatus.SUCCEEDED, g.message
    q = np.array([e[1] for e in log[k0 - 3 : k0 + 80]])
    qd = np.array([e[2] for e in log[k0 - 3 : k0 + 80]])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05


@pytest.mark.parametrize("frac", [0.3, 0.9])
@pytest.mark.parametrize("tolerance", [0.002, float("inf")])
def test_a_queued_goal_due_at_an_idle_robot_keeps_its_schedule(dyn, frac, tolerance) -> None:
    """A goal waiting in a gap of the chain falls due at the idle robot between two periods, a
    fraction ``frac`` of a period after its stamp. A time-bound one starts on its stamp (it was
    slipped to the period: every cycle after a wait met the belt up to one period late, 0.5 mm
    at 0.5 m/s, the ideal bench's largest errors); one with no start tolerance still slips."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g0 = ctl.submit(plan_of(ctl, go.samples, start), t)
    s1 = t + round((go.duration + 0.15) / DT) * DT + frac * DT  # between two periods
    plan = plan_of(ctl, back.samples, s1)
    plan.start_tolerance = tolerance
    g1 = ctl.submit(plan, t)  # queued behind the running g0, a gap of ~0.1 s after it
    assert ctl.queue == [g1]
    k0 = len(log)
    t = run(ctl, t, s1 - 0.02, log)
    assert g0.status is GoalStatus.SUCCEEDED, g0.message
    assert ctl.mode is Mode.IDLE
    t = run(ctl, t, s1 + back.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    if math.isfinite(tolerance):
        assert g1.plan.start == pytest.approx(s1, abs=1e-12)
        assert g1.started_at == pytest.approx(s1, abs=1e-12)
        # no splice to check in the loop's period (a catch-up's check cost 7.6 ms of it): the
        # set-point is the plan at its own time from the first period on
        assert ctl.caught_up == 0
        i0 = next(k for k, e in enumerate(log) if e[0] > s1)
        np.testing.assert_allclose(log[i0][1], g1.plan.sample(log[i0][0] - s1)[0], atol=1e-12)
        np.testing.assert_allclose(log[i0][2], g1.plan.sample(log[i0][0] - s1)[1], atol=1e-12)
    else:
        assert g1.plan.start > s1 + 1e-6  # slipped to the period
    q = np.array([e[1] for e in log[k0:]])
    qd = np.array([e[2] for e in log[k0:]])
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(qd).max() * DT * 1.05  # no jump
    # on schedule, the set-point is the plan at its own time once the splice has faded
    i = next(k for k, e in enumerate(log) if e[0] >= s1 + 0.1)
    tq = log[i][0] - g1.plan.start
    np.testing.assert_allclose(log[i][1], g1.plan.sample(tq)[0], atol=1e-12)


@pytest.fixture(scope="module")
def conveyor_cycles(dyn):
    """Two back-to-back time-optimal conveyor cycles as the planner sends them (0.5 m/s belt,
    0.1 kg payload, the node's 4 mm grid), from the place station: the chain to catch up."""
    from par4_driver.model.dynamics import Dynamics
    from par4_planner.conveyor.belt import BeltConfig, BeltEstimator
    from par4_planner.conveyor.intercept import CycleConfig, CyclePlanner
    from par4_planner.conveyor.tracking import Detection, Tracker

    robot = dyn.config.with_payload(0.1)
    pdyn = Dynamics(robot)
    opts = MoveOptions(law=Law.TIME_OPTIMAL, rise=0.02, corner=0.025, topp_step=4e-3)
    cp = CyclePlanner(robot, CycleConfig(options=opts), pdyn)
    belt = BeltEstimator(BeltConfig())
    for k in range(30):
        belt.update(100.0 + 0.01 * k, 0.5 * 0.01 * k, 0.5, True)
    plans, t_ready = [], 100.4
    for k, (x, y, yaw) in enumerate([(-0.70, 0.08, 0.4), (-0.55, -0.10, -2.0)]):
        det = Detection(f"o{k}", "box", 100.25, (x, y, -0.70), yaw, 0.125)
        track, _ = Tracker(belt).update(det)
        plans.append(cp.plan(track, belt, 0.5, t_ready))
        t_ready = plans[-1].t_end
    return plans


def _chained_at_place(dyn, cycles, fidelity: str):
    """A controller at ``fidelity`` moved to the place station, the two conveyor ``cycles``
    queued back to back with the planner's 2 ms start tolerance, run to one period before the
    second one's start: (controller, goals, offset of the planner's times on its clock)."""
    p0 = cycles[0]
    ctl, _ = make(dyn, fidelity)
    to_place = plan_move(
        dyn.config, np.array([0.0, 0.0, -0.625, 0.0]), p0.samples.X[0], MoveOptions(), dynamics=dyn
    )
    ctl.submit(plan_of(ctl, to_place.samples, 0.0), 0.0)
    t = run(ctl, 0.0, to_place.duration + 0.02, [])
    offset = t + 0.01 - p0.t_start
    goals = []
    for p in cycles:
        plan = plan_of(ctl, p.samples, p.t_start + offset, p.outputs)
        plan.start_tolerance = 0.002
        goals.append(ctl.submit(plan, t))
    run(ctl, t, goals[1].plan.start - DT, [])
    return ctl, goals, offset


@pytest.mark.parametrize("fidelity", ["ideal", "servo"])
@pytest.mark.parametrize("late", [0.002, 0.008, 0.024])
def test_real_conveyor_cycles_catch_up_after_a_late_period(dyn, conveyor_cycles, fidelity, late):
    """The planner's own cycles (time-optimal: their starts are at the limits) chained with a
    2 ms start tolerance, a period ``late`` s late at the second one's start: it is caught up
    (on schedule, the splice within every limit) and both succeed on the mock."""
    _, p1 = conveyor_cycles
    ctl, goals, offset = _chained_at_place(dyn, conveyor_cycles, fidelity)
    start1 = goals[1].plan.start
    ctl.step(start1 + late)
    assert ctl.caught_up == 1, goals[1].message
    assert goals[1].plan.start == pytest.approx(p1.t_start + offset)
    run(ctl, start1 + late, start1 + p1.duration + 0.1, [])
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 2, [g.message for g in goals]


@pytest.mark.parametrize("catch_up", [0.025, 0.0])
def test_a_late_period_across_a_junction_still_switches_the_outputs_due_before_it(
    dyn, catch_up
) -> None:
    """A 22 ms late period that spans a cycle's vacuum-off (20 ms before its end) and the next
    cycle's start: the vacuum-off is still switched, at the takeover, before the next goal runs
    (it was lost: the world saw the vacuum stay on, the object carried to the next release and
    the next object pass), whether the next goal catches up or slips."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    ctl.set_params(replace(ctl.params, catch_up=catch_up))
    outs = [(0.3 * go.duration, "vacuum", True), (go.duration - 0.02, "vacuum", False)]
    g0 = ctl.submit(plan_of(ctl, go.samples, start, outs), t)
    g1 = ctl.submit(plan_of(ctl, back.samples, start + go.duration), t)
    t = run(ctl, t, start + go.duration - 0.021, log)
    assert [v for _, _, v in g0.fired] == [True]
    t = start + go.duration + 0.001  # the late period
    ctl.step(t)
    assert ctl.goal is g1
    assert [v for _, _, v in g0.fired] == [True, False]
    assert ctl.outputs["vacuum"] is False
    assert ctl.output_events[-1] == (t, "vacuum", False)


def test_a_second_late_period_after_a_catch_up_keeps_the_splice(dyn, conveyor_cycles) -> None:
    """A catch-up splice is written in the step that makes it; a second late period right
    after it must not re-anchor it on the motion it replaced (that refused it, stopped the robot
    with a following-error fault and lost 17 objects in a CI run)."""
    _, p1 = conveyor_cycles
    ctl, goals, _ = _chained_at_place(dyn, conveyor_cycles, "ideal")
    start1 = goals[1].plan.start
    ctl.step(start1 + 0.012)  # late: caught up
    assert ctl.caught_up == 1
    ctl.step(start1 + 0.030)  # late again, at once
    assert ctl.mode is Mode.EXECUTING, ctl.reason
    run(ctl, start1 + 0.030, start1 + p1.duration + 0.1, [])
    assert [g.status for g in goals] == [GoalStatus.SUCCEEDED] * 2, [g.message for g in goals]


def test_catch_up_zero_slips_as_before(dyn) -> None:
    ctl, go, back, log, t, start = _at_pick(dyn)
    ctl.set_params(replace(ctl.params, catch_up=0.0))
    goals, starts = _chain(ctl, go, back, start, 3, t)
    t = run(ctl, t, starts[1] - DT, log)
    t = starts[1] + 0.005
    ctl.step(t)
    assert goals[1].plan.start == pytest.approx(t)
    assert ctl.caught_up == 0


def test_a_watchdog_stop_after_a_stall_starts_from_the_motion_now(dyn) -> None:
    """The loop's watchdog stops the robot before the step of a late period. The motion (and
    the drive following it) went on during the stall: the stop must start from the motion's
    state now, not from the last period's set-point (under load, a 37 ms stall at speed made
    the stop start 0.23 rad behind the robot: following-error fault)."""
    ctl, _ = make(dyn, "servo")
    a, _ = adept_from_home(dyn)
    ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, 0.4 * a.duration, [])
    assert np.abs(ctl.desired[1]).max() > 3.0  # at speed
    t += 0.037  # the stall
    want = ctl.motion.sample(t)
    ctl.stop(t, "watchdog: control loop missed its deadline")
    for got, exp in zip(ctl.desired, want[:3], strict=True):
        np.testing.assert_allclose(got, exp, atol=1e-12)
    ctl.max_following_error = 0.0
    t = run(ctl, t, t + 0.3, [])
    assert ctl.mode is Mode.IDLE, ctl.reason
    assert ctl.max_following_error < 0.02


def test_a_chain_continues_when_the_driver_schedule_slipped_behind_the_stamps(dyn) -> None:
    """The robot's schedule slipped 0.3 s (a late period at a hand-over) while the client keeps
    stamping its chain on its own clock: the next goal's stamp now falls before the last queued
    goal's (slipped) start. It continues that goal (stamps increase), it does not replace it."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    goals, starts = _chain(ctl, go, back, start, 3, t)  # running + 2 queued
    t = run(ctl, t, starts[1] - DT, log)
    t = starts[1] + 0.3  # the late period: goals 1 and 2 slip by 0.3 s (the drive holds)
    ctl.step(t)
    assert goals[2].plan.start == pytest.approx(starts[2] + 0.3)
    nxt = ctl.submit(plan_of(ctl, back.samples, starts[2] + go.duration), t)  # client's slot
    assert nxt.plan.start == pytest.approx(goals[2].plan.start + go.duration)
    assert ctl.queue == [goals[2], nxt]
    t = run(ctl, t, nxt.plan.start + back.duration + 0.05, log)
    assert [g.status for g in [*goals, nxt]] == [GoalStatus.SUCCEEDED] * 4, [
        g.message for g in [*goals, nxt]
    ]


def test_a_cycle_stamped_early_follows_the_running_cycle_instead_of_preempting_it(dyn) -> None:
    """Cycles begin where they end (at PICK). The next one, stamped on a client clock that ran
    ahead of the robot's slipped schedule, lands while the running cycle is still at PICK: the
    robot is at its first point then, yet it must follow on at the end, not preempt the cycle
    (31 of 90 bench cycles were PREEMPTED)."""
    from par4_planner.tools.adept_demo import concatenate

    ctl, go, back, log, t, start = _at_pick(dyn)
    cycle = concatenate(go.samples, back.samples)
    g1 = ctl.submit(plan_of(ctl, cycle, start), t)
    t = run(ctl, t, start + 0.002, log)
    g2 = ctl.submit(plan_of(ctl, cycle, start + 0.004), t)  # at PICK still, at its stamp
    assert g2.plan.start == pytest.approx(start + cycle.t[-1])
    t = run(ctl, t, g2.plan.start + cycle.t[-1] + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert g2.status is GoalStatus.SUCCEEDED, g2.message


def test_a_robot_idle_in_a_gap_of_the_chain_queues_later_goals_behind_the_waiting_one(dyn):
    """A client that fell behind leaves a gap: the running goal ends with the next one still
    waiting for its start, and the robot is idle. A goal arriving then, stamped after the waiting
    one, must queue behind it, not start at once (the waiting one preempted it when it fell due:
    every chain break under load in the bench)."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    g0 = ctl.submit(plan_of(ctl, go.samples, start), t)
    s1 = start + go.duration + 0.2  # a gap of 0.2 s
    g1 = ctl.submit(plan_of(ctl, back.samples, s1), t)
    t = run(ctl, t, start + go.duration + 0.1, log)  # g0 done, g1 waiting, robot idle
    assert g0.status is GoalStatus.SUCCEEDED, g0.message
    assert ctl.mode is Mode.IDLE
    g2 = ctl.submit(plan_of(ctl, go.samples, s1 + back.duration), t)
    assert ctl.queue == [g1, g2]
    t = run(ctl, t, s1 + back.duration + go.duration + 0.05, log)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    assert g2.status is GoalStatus.SUCCEEDED, g2.message


@pytest.mark.parametrize("seed", [0, 1])
def test_a_chain_survives_a_slow_client_and_late_periods(dyn, seed) -> None:
    """15 s of back-to-back cycles with a client like the bench's (3 goals ahead, each stamped
    when sent: its slot in the chain or, when behind, now + twice the longest acceptance), whose
    goals take up to 0.45 s to reach the driver and whose results up to 0.3 s to be read, and
    1 % of periods 2–15 ms late: no goal fails (this simulation broke the chain ~30 times in 30 s
    before goals were queued behind waiting ones, by stamp)."""
    from par4_planner.tools.adept_demo import concatenate

    rng = np.random.default_rng(seed)
    ctl, go, back, _, t, _ = _at_pick(dyn)
    cycle = concatenate(go.samples, back.samples)
    slot, accept, inflight, goals = t + 0.3, 0.05, [], []
    busy_until, arriving = t, None
    end = t + 15.0
    while t < end:
        t += DT if rng.random() > 0.01 else rng.uniform(2e-3, 15e-3)
        ctl.step(t)
        if t < busy_until:
            continue
        if arriving is not None:  # the goal reaches the driver now
            stamp, t_send = arriving
            arriving = None
            g = ctl.submit(plan_of(ctl, cycle, stamp), t)
            goals.append(g)
            inflight.append(g)
            accept, slot = max(accept, t - t_send), stamp + cycle.t[-1]
        elif len(inflight) <= 3:
            delay = rng.uniform(0.0, 0.45) if rng.random() < 0.3 else rng.uniform(0.0, 0.02)
            arriving, busy_until = (max(slot, t + 2 * accept), t), t + delay
        elif inflight[0].done.is_set():
            inflight.pop(0)
            busy_until = t + (rng.uniform(0.0, 0.3) if rng.random() < 0.2 else 0.0)
    done = [g for g in goals if g.done.is_set()]
    assert len(done) > 40
    assert [g.message for g in done if g.code is not ResultCode.SUCCESSFUL] == []


def test_a_time_bound_goal_is_not_run_late_and_the_robot_stays(dyn) -> None:
    """A conveyor cycle that would start after its start_tolerance (a late arrival, or a late
    period at a queued start) ends LATE_START without moving the robot; the next goal of
    the chain, which begins where the robot still is, runs at its own stamp."""
    ctl, go, back, log, t, start = _at_pick(dyn)
    # 1. arriving 40 ms after its stamp (beyond catch_up), 4 ms allowed: refused at once, the
    # robot holds
    late = plan_of(ctl, go.samples, t - 0.04)
    late.start_tolerance = 0.004
    with pytest.raises(GoalRejected) as err:
        ctl.submit(late, t)
    assert err.value.code is ResultCode.LATE_START
    assert "start_time_tolerance" in str(err.value)
    # 2. queued behind a running goal, then a period 30 ms late at its start: aborted when
    # due, the robot stays where the running goal ended; the goal after it (which begins
    # there too) starts on its stamp
    g0 = ctl.submit(plan_of(ctl, go.samples, start), t)
    t1 = start + go.duration
    g1 = ctl.submit(replace(plan_of(ctl, back.samples, t1), start_tolerance=0.004), t)
    g2 = ctl.submit(plan_of(ctl, back.samples, t1 + 0.1), t)
    t = run(ctl, t, t1 - DT, log)
    t = t1 + 0.03
    ctl.step(t)
    assert g0.status is GoalStatus.SUCCEEDED, g0.message
    assert g1.status is GoalStatus.ABORTED
    assert g1.code is ResultCode.LATE_START
    at_place = ctl.desired[0].copy()
    np.testing.assert_allclose(at_place, go.samples.q[-1], atol=1e-9)
    t = run(ctl, t, t1 + 0.1 - DT, log)
    np.testing.assert_allclose(ctl.desired[0], at_place, atol=1e-12)  # not moved meanwhile
    t = run(ctl, t, t1 + 0.1 + back.duration + 0.05, log)
    assert g2.status is GoalStatus.SUCCEEDED, g2.message
    assert g2.started_at == pytest.approx(t1 + 0.1, abs=DT)


def test_a_splice_followed_by_a_late_period_starts_where_the_drive_is(dyn) -> None:
    """A goal spliced in at t_s reaches the drive with the next write; when that period comes
    12.6 ms late (a host stall), the drive has followed the old motion meanwhile. The splice
    starts from where the old motion is then, not from t_s: anchored at t_s, the command
    stepped by Δa·δ²/2 (15 mrad in the ROS test, whose joint states show it)."""
    ctl, _ = make(dyn, "ideal", blend_time=0.15)
    a, _ = adept_from_home(dyn)
    log: list = []
    ctl.submit(plan_of(ctl, a.samples, 0.0), 0.0)
    t = run(ctl, 0.0, a.duration + 0.05, log)
    slow = plan_move(
        dyn.config, PICK, PLACE, MoveOptions(law=Law.TIME_OPTIMAL, a_max=20.0), dynamics=dyn
    )
    ctl.submit(plan_of(ctl, slow.samples, t), t)
    t = run(ctl, t, t + 0.3 * slow.duration, log)
    other = plan_move(
        dyn.config,
        PICK,
        np.array([0.0, 0.2, -0.6, 0.3]),
        MoveOptions(law=Law.TIME_OPTIMAL, a_max=50.0),
        dynamics=dyn,
    )
    old = ctl.motion
    ctl.submit(plan_of(ctl, other.samples, t), t)
    t_late = t + 0.0126
    ctl.step(t_late)  # the first period after the splice, 12.6 ms late
    q_old = old.sample(t_late)[0]
    assert np.abs(ctl.desired[0] - q_old).max() < 1e-4  # where the drive followed the old one
    assert np.abs(ctl.measured[0] - q_old).max() < 1e-4  # and the ideal mock is there
    q_prev = ctl.desired[0].copy()
    ctl.step(t_late + DT)
    step = np.abs(ctl.desired[0] - q_prev).max()
    assert step <= np.abs(ctl.desired[1]).max() * DT * 1.5 + 1e-5  # no jump after it either
