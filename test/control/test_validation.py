"""The driver's last defence (control/validation.py): what ``MotionChecker`` refuses, and why.

Each refusal is provoked by a plan whose *points* pass ``plan_from_points`` (they are within the
joint limits), so only the check of the interpolated motion, of the mechanism or of the model can
catch it; the message must name the time, the joint or pose and the limit.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from par4_driver.control.controller import ControllerParams, execution_limits, motion_checker
from par4_driver.control.execution import GoalRejected, JointTrajectoryPlan, ResultCode
from par4_driver.control.validation import (
    MAX_SAMPLES_PER_SEGMENT,
    GoalBounds,
    MotionChecker,
    dense_times,
)
from par4_driver.errors import ConfigError
from par4_driver.model.limits import JointLimitSet

PARAMS = ControllerParams()


@pytest.fixture(scope="module")
def checker(config, dyn) -> MotionChecker:
    return motion_checker(config, PARAMS, dyn)


@pytest.fixture(scope="module")
def home_q(dyn) -> np.ndarray:
    return dyn.kin.joints_from_pose(dyn.kin.home_pose)


def hold(q: np.ndarray, duration: float = 0.5) -> JointTrajectoryPlan:
    """At rest at joints ``q`` (quintic: positions, velocities, accelerations given)."""
    t = np.array([0.0, duration])
    z = np.zeros((2, 4))
    return JointTrajectoryPlan(t, np.vstack([q, q]), z, z.copy(), None)


def refusal(checker: MotionChecker, plan: JointTrajectoryPlan) -> str:
    with pytest.raises(GoalRejected) as err:
        checker.check_plan(plan)
    assert err.value.code is ResultCode.LIMIT_VIOLATED
    assert not plan.checked
    return str(err.value)


def test_a_feasible_motion_passes_and_is_marked_checked(checker, home_q) -> None:
    plan = hold(home_q)
    checker.check_plan(plan)
    assert plan.checked


def test_an_acceleration_peak_between_points_is_caught(checker, home_q) -> None:
    """A rest-to-rest quintic of 0.2 rad in 15 ms peaks at 10/√3 Δ/T² ≈ 5100 rad/s² mid-way,
    while both points are at rest (zero acceleration)."""
    q1 = home_q + np.array([0.0, 0.2, 0.0, 0.0])
    plan = hold(home_q, 0.015)
    plan.q = np.vstack([home_q, q1])
    words = refusal(checker, plan)
    assert "joint_2 acceleration" in words
    assert "outside [-3000, 3000]" in words


def test_a_velocity_step_of_a_positions_only_plan_is_caught(checker, home_q) -> None:
    t = np.array([0.0, 0.25])
    q = np.vstack([home_q, home_q + np.array([0.0, 0.0, 1.0, 0.0])])  # 4 rad/s, then rest
    words = refusal(checker, JointTrajectoryPlan(t, q, None, None, None))
    assert "point 1: joint_3 speed steps by -4 rad/s" in words
    assert "positions-only points are joined by straight lines" in words


def test_joints_that_close_no_mechanism_are_caught(checker, home_q) -> None:
    """Four joint angles inside their limits need not be a pose of a closed-chain robot."""
    words = refusal(checker, hold(home_q + np.array([0.6, 0.0, 0.0, 0.0])))
    assert "do not close the mechanism" in words


def test_a_pose_outside_the_workspace_is_caught(checker, config, dyn) -> None:
    z_high = config.workspace.z_max + 0.03
    q = dyn.kin.joints_from_pose(np.array([0.0, 0.0, z_high, 0.0]))
    words = refusal(checker, hold(q))
    assert "leaves the workspace: z" in words
    assert f"<= {config.workspace.z_max:.4f} m" in words


def test_efforts_and_model_torques_are_held_to_the_limit_set_torque(config, dyn, home_q) -> None:
    plan = hold(home_q)
    plan.effort = np.full((2, 4), 1.2 * config.drives.torque_peak)
    words = refusal(motion_checker(config, PARAMS, dyn), plan)
    assert "effort" in words
    assert "beyond the drive peak" in words
    # a torque bound below what gravity needs at rest: the model torque is refused
    weak = replace(execution_limits(config), torque=0.5)
    words = refusal(MotionChecker(config, weak, dynamics=dyn), hold(home_q))
    assert "model torque of the motion" in words
    assert "beyond the drive peak 0.5 N m" in words


class _Jolt:
    """A 'stop' of 0.1 s at 5000 rad/s² on joint 1 (beyond the 3000 rad/s² limit)."""

    duration = 0.1

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, ...]] = []

    def __call__(self, q, qd, qdd) -> _Jolt:
        self.calls.append((q, qd, qdd))
        self.q0 = q
        return self

    def at_time(self, t):
        t = np.atleast_1d(t)
        a = np.zeros((t.size, 4))
        a[:, 0] = 5000.0
        return np.repeat(self.q0[None], t.size, axis=0), np.zeros((t.size, 4)), a


def test_the_stop_after_a_plan_ending_at_speed_is_checked(config, dyn, home_q) -> None:
    jolt = _Jolt()
    chk = MotionChecker(config, execution_limits(config), dynamics=dyn, stop=jolt)
    t = np.array([0.0, 0.5])
    qd = np.zeros((2, 4))
    qd[1, 0] = 0.02  # ends moving: the controller stops it, and that stop is checked
    q = np.vstack([home_q, home_q + np.array([0.005, 0.0, 0.0, 0.0])])
    plan = JointTrajectoryPlan(t, q, qd, None, None)
    words = refusal(chk, plan)
    assert "the controlled stop that follows the last point" in words
    assert "joint_1 acceleration 5000" in words
    np.testing.assert_allclose(jolt.calls[0][1], qd[1])  # from the plan's end state
    chk.check_plan(hold(home_q))  # at rest at the end: no stop to check
    assert len(jolt.calls) == 1


def test_the_controller_stop_is_checked_with_the_stop_limits(config, dyn, home_q) -> None:
    """The real stop (Ruckig, ``ControllerParams.stop_limits``) of a plan ending at speed."""
    t = np.array([0.0, 0.5])
    qd = np.zeros((2, 4))
    qd[1, 0] = 0.5
    q = np.vstack([home_q, home_q + np.array([0.1, 0.0, 0.0, 0.0])])
    plan = JointTrajectoryPlan(t, q, qd, None, None)
    motion_checker(config, PARAMS, dyn).check_plan(plan)
    assert plan.checked


def test_the_lead_in_from_the_robot_state_is_checked(checker, home_q) -> None:
    plan = hold(home_q, 0.5)
    plan.t = plan.t + 0.01  # first point 10 ms after the start
    plan.set_lead_in(home_q + np.array([0.0, 0.0, 0.0, 0.1]), np.zeros(4), np.zeros(4))
    with pytest.raises(GoalRejected) as err:
        checker.check_lead_in(plan, np.zeros(4))
    assert "the move from the current state to the first point" in str(err.value)
    assert "joint_4 acceleration" in str(err.value)
    ok = hold(home_q, 0.5)
    ok.t = ok.t + 0.4
    ok.set_lead_in(home_q + np.array([0.0, 0.0, 0.0, 0.01]), np.zeros(4), np.zeros(4))
    checker.check_lead_in(ok, np.zeros(4))


def test_dense_times_cover_every_segment_within_the_sample_bounds() -> None:
    t = np.array([0.0, 0.0005, 0.01, 1.0])
    ts = dense_times(t, 1e-3, kmin=4)
    assert ts[0] == 0.0
    assert ts[-1] == 1.0
    assert set(t).issubset(set(np.round(ts, 12)))
    assert np.all(np.diff(ts) > 0)
    per = [np.count_nonzero((ts >= a) & (ts < b)) for a, b in itertools.pairwise(t)]
    assert per == [4, 10, MAX_SAMPLES_PER_SEGMENT]  # kmin, one per period, the cap


@pytest.mark.parametrize(
    "bad", [{"max_points": 0}, {"max_points": 2.5}, {"max_duration": 0.0}, {"max_duration": 1e9}]
)
def test_goal_bounds_refuse_nonsense(bad) -> None:
    with pytest.raises(ConfigError):
        GoalBounds(**bad)


def test_the_checker_uses_the_limit_set_it_is_given(config, dyn, home_q) -> None:
    slow = replace(JointLimitSet.from_config(config), velocity=0.1)
    t = np.array([0.0, 1.0])
    q = np.vstack([home_q, home_q + np.array([0.2, 0.0, 0.0, 0.0])])
    plan = JointTrajectoryPlan(t, q, np.zeros((2, 4)), np.zeros((2, 4)), None)
    MotionChecker(config, JointLimitSet.from_config(config), dynamics=dyn).check_plan(plan)
    plan.checked = False
    words = refusal(MotionChecker(config, slow, dynamics=dyn), plan)
    assert "joint_1 velocity" in words
    assert "outside [-0.1, 0.1]" in words
