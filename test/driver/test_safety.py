"""Driver safety without ROS (issue 8): no accepted goal commands a motion the robot cannot make.

Each test reproduces a defect of the hostile-input campaign against ``Controller`` + the mock.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from driver_helpers import PICK, PLACE, make_controller

from par4_driver.control.controller import GoalStatus, Mode
from par4_driver.control.execution import (
    GoalRejected,
    ResultCode,
    check_tolerances,
    plan_from_points,
)
from par4_driver.control.outcomes import Outcome
from par4_driver.model.config import JOINT_NAMES
from par4_planner.motion.cycle import Law, MoveOptions, plan_move

DT = 1e-3
NAMES = list(JOINT_NAMES)


def make(dyn, fidelity: str = "ideal", **params):
    return make_controller(dyn, fidelity, **params)


def points(ctl, t, q, qd=(), qdd=(), eff=(), **kw):
    """A checked-by-the-controller plan, stamped zero (it starts when submitted)."""
    plan = plan_from_points(
        NAMES,
        list(t),
        [list(p) for p in q],
        [list(p) for p in qd],
        [list(p) for p in qdd],
        [list(p) for p in eff],
        ctl.limits,
        **kw,
    )
    plan.start_now = True
    return plan


def run(ctl, t0: float, t1: float, log: list | None = None) -> float:
    t = t0
    while t < t1 - 1e-12:
        t += DT
        ctl.step(t)
        if log is not None:
            log.append((ctl.desired[0].copy(), ctl.desired[1].copy(), ctl.measured[0].copy()))
    return t


def rejected(ctl, plan, now: float) -> GoalRejected:
    before = ctl.desired[0].copy()
    with pytest.raises(GoalRejected) as err:
        ctl.submit(plan, now)
    run(ctl, now, now + 0.05)
    np.testing.assert_allclose(ctl.desired[0], before, atol=1e-12)  # nothing moved
    assert ctl.mode is Mode.IDLE
    return err.value


@pytest.mark.parametrize(
    ("t1", "offset", "with_velocities"), [(0.005, 1.0, False), (0.010, 0.5, True)]
)
def test_first_point_far_away_is_refused(dyn, t1, offset, with_velocities) -> None:
    """Defect 1: the segment from the current state to the first point is checked."""
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    target = q0 + np.array([offset, 0, 0, 0])
    plan = points(ctl, [t1], [target], [np.zeros(4)] if with_velocities else ())
    err = rejected(ctl, plan, 0.0)
    assert err.code is ResultCode.LIMIT_VIOLATED
    # a point the mechanism can reach, 5 cm away in 5 ms: refused by the lead-in's check
    far = dyn.kin.joints_from_pose(np.r_[dyn.kin.home_pose[:3], 0.0] + [0.05, 0, 0, 0])
    plan = points(ctl, [t1], [far], [np.zeros(4)] if with_velocities else ())
    err = rejected(ctl, plan, 0.0)
    assert err.code is ResultCode.LIMIT_VIOLATED
    assert "from the current state to the first point" in str(err)


def test_steep_segment_between_points_is_refused(dyn) -> None:
    """Defect 2: 12 000 rad/s² between points (t = 0.1 → 0.11 s) against a 3000 limit."""
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    off = [0.0, 0.01, 0.21, 0.21]
    plan = points(
        ctl,
        [0.0, 0.1, 0.11, 0.6],
        [q0 + np.array([o, 0, 0, 0]) for o in off],
        [np.zeros(4)] * 4,
    )
    err = rejected(ctl, plan, 0.0)
    assert err.code is ResultCode.LIMIT_VIOLATED
    assert "acceleration" in str(err) or "velocity" in str(err)


@pytest.mark.parametrize("derivs", ["linear", "cubic", "quintic"])
def test_segment_bounds_contain_the_motion_between_the_points(derivs) -> None:
    """The Bernstein bounds the checker clears segments with hold everywhere in the segment:
    against the motion sampled 10⁴ times per second, on random plans of every interpolation."""
    from par4_driver.control.validation import dense_samples, segment_bounds
    from par4_driver.model.limits import JointLimitSet

    rng = np.random.default_rng(7)
    for _ in range(100):
        n = int(rng.integers(2, 12))
        t = np.cumsum(np.r_[0.0, rng.uniform(1e-3, 0.3, n - 1)])
        q = rng.uniform(-0.5, 0.5, (n, 4))
        qd = rng.uniform(-3, 3, (n, 4)) if derivs != "linear" else np.empty((0, 4))
        qdd = rng.uniform(-50, 50, (n, 4)) if derivs == "quintic" else np.empty((0, 4))
        plan = plan_from_points(
            NAMES, t.tolist(), q.tolist(), qd.tolist(), qdd.tolist(), [], JointLimitSet()
        )
        bounds = segment_bounds(plan)
        T, *values = dense_samples(plan, 1e-4, 64)
        seg = np.clip(np.searchsorted(plan.t, T, side="right") - 1, 0, n - 2)
        for k, x in enumerate(values if derivs != "linear" else values[:1]):
            lo, hi = bounds[2 * k][seg], bounds[2 * k + 1][seg]
            eps = 1e-9 * (1.0 + np.abs(x).max())
            assert np.all(x >= lo - eps)
            assert np.all(x <= hi + eps)


def test_a_planned_cycle_is_cleared_by_its_segment_bounds(dyn) -> None:
    """The bounds are tight for planned motion: every segment of a time-optimal move sent as
    1 ms points is cleared without sampling (else the checker pays for the bounds and for the
    samples), and the bounds exceed the motion's own extremes by under 2 % (0.9 % for the
    acceleration of this move: a limit that close above a plan's peak still clears it)."""
    from par4_driver.control.validation import dense_samples, segment_bounds

    ctl, _ = make(dyn)
    move = plan_move(dyn.config, PICK, PLACE, MoveOptions(law=Law.TIME_OPTIMAL), dynamics=dyn)
    s = move.samples
    plan = points(ctl, s.t, s.q, s.qd, s.qdd)
    bounds = segment_bounds(plan)
    assert np.all(ctl.checker._within_limits(*bounds))
    _, *values = dense_samples(plan, 1e-5, 64)
    for k, x in enumerate(values):
        span = np.abs(x).max()
        assert max(-bounds[2 * k].min(), bounds[2 * k + 1].max()) <= span * 1.02


@pytest.mark.parametrize("end", [2**31 - 1, 1e5, 3600.0])
def test_validation_is_bounded_whatever_the_duration(dyn, end) -> None:
    """Defect 3: a huge time_from_start costs neither memory nor time (and never crashes)."""
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    t0 = time.perf_counter()
    with pytest.raises(GoalRejected) as err:
        points(ctl, [0.0, end], [q0, q0])
    assert time.perf_counter() - t0 < 0.05
    assert err.value.code is ResultCode.INVALID_GOAL
    assert "max_duration" in str(err.value)
    # raised to 1e6 s, a 2-point goal of 1e5 s is checked in bounded time (by its points)
    t0 = time.perf_counter()
    plan = points(ctl, [0.0, 1e5], [q0, q0], max_duration=1e6)
    ctl.checker.check_plan(plan)
    assert time.perf_counter() - t0 < 0.5


def test_too_many_points_are_refused_with_a_short_message(dyn) -> None:
    """Defects 3 and 13: the point cap comes first; messages stay short whatever the goal."""
    ctl, _ = make(dyn)
    q0 = ctl.desired[0].tolist()
    n = 200_000
    with pytest.raises(GoalRejected) as err:
        points(ctl, np.arange(n) * 1e-3, [q0] * n)
    assert "max_points" in str(err.value)
    t = (np.arange(n) * 1e-3).tolist()
    t[7] = float("nan")
    with pytest.raises(GoalRejected) as err:
        points(ctl, t, [q0] * n, max_points=n)
    assert err.value.code is ResultCode.INVALID_GOAL
    assert len(str(err.value)) < 200, len(str(err.value))
    assert "point 7" in str(err.value)


def test_cancelling_a_queued_goal_takes_effect(dyn) -> None:
    """Defect 5: a canceled queued goal never starts, never preempts, ends CANCELED."""
    ctl, _ = make(dyn)
    a = plan_move(dyn.config, np.r_[dyn.kin.home_pose[:3], 0.0], PICK, MoveOptions(), dynamics=dyn)
    b = plan_move(dyn.config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    s = a.samples
    g1 = ctl.submit(points(ctl, s.t, s.q, s.qd, s.qdd), 0.0)
    s2 = b.samples
    queued = points(ctl, s2.t, s2.q, s2.qd, s2.qdd)
    queued.start, queued.start_now = a.duration, False  # back to back
    g2 = ctl.submit(queued, 0.001)
    assert ctl.pending is g2
    ctl.cancel(g2, 0.002)
    log: list = []
    run(ctl, 0.002, a.duration + 0.3, log)
    assert g2.status is GoalStatus.CANCELED
    assert g2.code is ResultCode.CANCELED
    assert g1.status is GoalStatus.SUCCEEDED, g1.message
    np.testing.assert_allclose(ctl.desired[0], s.q[-1], atol=1e-9)  # never went to PLACE


def test_a_joint_moved_alone_is_refused_as_not_assemblable(dyn) -> None:
    """Defect 7: joint_1 alone +0.5 rad over 2 s is inside every joint limit, but the closed
    chain cannot follow."""
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    plan = points(ctl, [0.0, 2.0], [q0, q0 + np.array([0.5, 0, 0, 0])], [np.zeros(4)] * 2)
    err = rejected(ctl, plan, 0.0)
    assert err.code is ResultCode.LIMIT_VIOLATED
    assert "do not close the mechanism" in str(err)
    assert "at t = " in str(err)


def test_leaving_the_workspace_is_refused(dyn) -> None:
    """Defect 7: an assemblable motion that leaves the nominal workspace (z above z_max)."""
    ctl, _ = make(dyn)
    X0 = np.r_[dyn.kin.home_pose[:3], 0.0]
    ws = dyn.config.workspace
    X1 = X0 + np.array([0, 0, ws.z_max - X0[2] + 0.02, 0])
    q1 = dyn.kin.joints_from_pose(X1, check_limits=False)
    plan = points(ctl, [0.0, 3.0], [ctl.desired[0], q1], [np.zeros(4)] * 2)
    err = rejected(ctl, plan, 0.0)
    assert "leaves the workspace" in str(err)


def test_tolerances_and_efforts_are_validated(dyn) -> None:
    """Defect 8: negative or NaN tolerances and absurd efforts are refused, never ignored."""
    ok = np.full(4, 0.01)
    for path, goal, gtt in (
        (np.full(4, -0.1), ok, 0.0),
        (np.full(4, np.nan), ok, 0.0),
        (ok, np.full(4, -0.1), 0.0),
        (ok, np.r_[0.01, 0.01, np.nan, 0.01], 0.0),
        (ok, ok, -1.0),
        (ok[:3], ok, 0.0),
    ):
        with pytest.raises(GoalRejected) as err:
            check_tolerances(path, goal, gtt)
        assert err.value.code is ResultCode.INVALID_GOAL
    check_tolerances(ok, ok, 0.0)
    ctl, _ = make(dyn)
    q0 = ctl.desired[0]
    plan = points(ctl, [0.0, 1.0], [q0, q0], [np.zeros(4)] * 2, [], [np.full(4, 1e6)] * 2)
    err = rejected(ctl, plan, 0.0)
    assert "effort" in str(err)
    assert "drive peak" in str(err)


def test_enable_after_a_fault_says_what_is_still_wrong(dyn) -> None:
    """Defect 11 and 'Also': reset/enable never report success while the fault is present, and
    bring the mock back to a known state once it is gone."""
    ctl, hw = make(dyn, "servo")
    hw.inject(encoder_dropout=True)
    t = run(ctl, 0.0, 0.01)
    assert ctl.mode is Mode.FAULT
    res = ctl.reset(t)
    assert res.outcome is Outcome.FAULT_PERSISTS
    assert "encoder dropout" in res.message
    assert ctl.mode is Mode.FAULT
    assert ctl.enable(t).outcome is Outcome.IN_FAULT  # enable alone never clears a fault
    hw.inject(encoder_dropout=False)
    t = run(ctl, t, t + 0.01)
    assert ctl.reset(t).ok
    assert ctl.mode is Mode.IDLE
    # a simulated robot driven into a state no mechanism can be in: reset re-initialises it
    hw.q = hw.q + np.array([0.6, 0, 0, 0])
    t = run(ctl, t, t + 0.01)
    assert ctl.reset(t).ok
    assert hw.simulator_resets == 1
    q0 = ctl.desired[0]
    goal = ctl.submit(points(ctl, [1.0], [q0 + 0.0], [np.zeros(4)]), t)
    run(ctl, t, t + 1.2)
    assert goal.status is GoalStatus.SUCCEEDED, goal.message


def test_a_single_point_at_the_current_position_succeeds(dyn) -> None:
    """Defect 13: a single point at t = 0 at the current position (stamp zero) is no stale
    goal, even when the loop ran between the node's clock reading and the submission."""
    ctl, _ = make(dyn)
    t = run(ctl, 0.0, 0.02)
    plan = points(ctl, [0.0], [ctl.desired[0]])
    plan.start, plan.start_now = t - 0.004, True  # the node read its clock 4 ms earlier
    goal = ctl.submit(plan, t)
    run(ctl, t, t + 0.1)
    assert goal.status is GoalStatus.SUCCEEDED, goal.message


def test_positions_only_goal_ends_at_its_last_point(dyn) -> None:
    """A positions-only single point (linear lead-in) ends *at* the point, at rest: before, the
    line's speed was kept at the end and a controlled stop overshot the target."""
    ctl, _ = make(dyn)
    X1 = np.r_[dyn.kin.home_pose[:3], 0.0] + [0.02, 0.0, 0.0, 0.0]
    q1 = dyn.kin.joints_from_pose(X1)
    goal = ctl.submit(points(ctl, [1.0], [q1]), 0.0)
    run(ctl, 0.0, 1.1)
    assert goal.status is GoalStatus.SUCCEEDED, goal.message
    np.testing.assert_allclose(ctl.desired[0], q1, atol=1e-12)
    assert np.abs(ctl.desired[1]).max() == 0.0


def test_a_splice_beyond_the_torque_limit_is_refused(dyn) -> None:
    """A time-optimal move (peak torque) cannot be spliced mid-motion into another one: the
    correction's acceleration adds to the plan's. Refused, and the first goal goes on."""
    ctl, _ = make(dyn)
    a = plan_move(dyn.config, np.r_[dyn.kin.home_pose[:3], 0.0], PICK, MoveOptions(), dynamics=dyn)
    s = a.samples
    ctl.submit(points(ctl, s.t, s.q, s.qd, s.qdd), 0.0)
    t = run(ctl, 0.0, a.duration + 0.05)
    b = plan_move(dyn.config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    s = b.samples
    g1 = ctl.submit(points(ctl, s.t, s.q, s.qd, s.qdd), t)
    t0 = t
    t = run(ctl, t, t + 0.5 * b.duration)
    other = plan_move(
        dyn.config,
        PICK,
        np.array([0.0, 0.2, -0.6, 0.3]),
        MoveOptions(law=Law.TIME_OPTIMAL),
        dynamics=dyn,
    )
    o = other.samples
    with pytest.raises(GoalRejected) as err:
        ctl.submit(points(ctl, o.t, o.q, o.qd, o.qdd), t)
    assert err.value.code is ResultCode.LIMIT_VIOLATED
    assert "splice" in str(err.value)
    run(ctl, t, t0 + b.duration + 0.2)
    assert g1.status is GoalStatus.SUCCEEDED, g1.message


def test_assembly_check_has_no_false_rejections(dyn) -> None:
    """The assembly check accepts every pose of the workspace (its IGM joints), finds the pose
    the IGM came from, and refuses joint vectors that cannot close."""
    from par4_driver.model.workspace import random_workspace_poses

    X = random_workspace_poses(dyn.config, 5000, seed=11)
    q = dyn.kin.joints_from_pose(X)
    Xa, ok = dyn.kin.assemble(q)
    assert ok.all()
    np.testing.assert_allclose(Xa, X, atol=1e-9)
    bad = q.copy()
    bad[:, 0] += 0.8
    _, ok = dyn.kin.assemble(bad)
    assert ok.mean() < 0.01
    _, ok = dyn.kin.assemble(np.array([[np.nan, 0, 0, 0], [10.0, 10.0, 10.0, 10.0]]))
    assert not ok.any()
