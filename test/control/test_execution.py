"""Trajectory interpolation, goal-point validation and splicing (control/execution.py).

Interpolation is checked against polynomials it must reproduce exactly (a Hermite spline of the
degree the points give interpolates that degree without error), the validation by the result
code and the message of each refusal, the splice by its junction and its end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from par4_driver.control.execution import (
    MAX_MESSAGE,
    GoalRejected,
    JointTrajectoryPlan,
    ResultCode,
    SplicedTrajectory,
    plan_from_points,
)
from par4_driver.model.config import JOINT_NAMES
from par4_driver.model.limits import JointLimitSet

NAMES = list(JOINT_NAMES)
WIDE = JointLimitSet(-3.0, 3.0, 100.0, 1e5)
RNG = np.random.default_rng(7)


def poly(coef: np.ndarray, t: np.ndarray, d: int = 0) -> np.ndarray:
    """Derivative ``d`` of per-joint polynomials ``coef`` (deg+1, 4) at times t (n,) → (n, 4)."""
    out = np.zeros((t.size, coef.shape[1]))
    for k in range(d, coef.shape[0]):
        out += coef[k] * (math.factorial(k) / math.factorial(k - d)) * t[:, None] ** (k - d)
    return out


def knots_of(coef: np.ndarray, t: np.ndarray, derivatives: int) -> JointTrajectoryPlan:
    """A plan through the polynomial's values (and ``derivatives`` derivatives) at ``t``."""
    q, qd, qdd = poly(coef, t), poly(coef, t, 1), poly(coef, t, 2)
    return JointTrajectoryPlan(
        t,
        q,
        qd if derivatives >= 1 else None,
        qdd if derivatives >= 2 else None,
        None,
    )


@pytest.mark.parametrize(("degree", "derivatives"), [(1, 0), (3, 1), (5, 2)])
def test_interpolation_reproduces_the_polynomial_of_its_degree(degree, derivatives) -> None:
    coef = RNG.normal(0.0, 0.3, (degree + 1, 4))
    t = np.array([0.0, 0.13, 0.31, 0.5, 0.9])
    plan = knots_of(coef, t, derivatives)
    tau = np.sort(RNG.uniform(0.0, t[-1], 200))
    q, qd, qdd, _ = plan.sample(tau)
    np.testing.assert_allclose(q, poly(coef, tau), atol=1e-12)
    np.testing.assert_allclose(qd, poly(coef, tau, 1), atol=1e-10)
    if degree > 1:
        np.testing.assert_allclose(qdd, poly(coef, tau, 2), atol=1e-8)
    # the loop's scalar path gives the same as the vectorised one
    for x in tau[::37]:
        for a, b in zip(plan.sample(float(x)), plan.sample(np.array([x])), strict=True):
            np.testing.assert_allclose(a, b[0], atol=1e-12)


def test_cubic_interpolation_of_a_quintic_is_not_exact() -> None:
    """The check above can fail: positions and velocities do not pin down a quintic."""
    coef = RNG.normal(0.0, 0.3, (6, 4))
    t = np.array([0.0, 0.3, 0.9])
    q, _, _, _ = knots_of(coef, t, 1).sample(np.array([0.15, 0.6]))
    assert np.abs(q - poly(coef, np.array([0.15, 0.6]))).max() > 1e-4


def test_linear_plan_holds_its_last_point_at_rest_and_effort_is_linear() -> None:
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0] * 4, [1.0] * 4, [1.5] * 4])
    eff = np.array([[0.0] * 4, [10.0] * 4, [20.0] * 4])
    plan = JointTrajectoryPlan(t, q, None, None, eff)
    q1, qd1, qdd1, e1 = plan.sample(0.5)
    np.testing.assert_allclose(q1, 0.5)
    np.testing.assert_allclose(qd1, 1.0)  # the slope of the first segment
    np.testing.assert_allclose(qdd1, 0.0)
    np.testing.assert_allclose(e1, 5.0)
    for x in (2.0, 3.7):  # at and after the end: the last point, at rest
        qe, qde, _, ee = plan.sample(x)
        np.testing.assert_allclose(qe, 1.5)
        np.testing.assert_allclose(qde, 0.0)
        np.testing.assert_allclose(ee, 20.0)
    qv, qdv, _, _ = plan.sample(np.array([-1.0, 2.5]))  # clipped both ways
    np.testing.assert_allclose(qv, [[0.0] * 4, [1.5] * 4])
    np.testing.assert_allclose(qdv[1], 0.0)


def test_lead_in_starts_at_the_robot_state_and_meets_the_first_point() -> None:
    coef = RNG.normal(0.0, 0.2, (6, 4))
    t = np.array([0.4, 0.7, 1.0])
    plan = knots_of(coef, t, 2)
    state = (np.full(4, 0.05), np.full(4, -0.1), np.full(4, 0.3))
    plan.set_lead_in(*state)
    for got, want in zip(plan.sample(0.0)[:3], state, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    q0, qd0, qdd0, _ = plan.sample(0.4)
    np.testing.assert_allclose(q0, plan.q[0], atol=1e-12)
    np.testing.assert_allclose(qd0, plan.qd[0], atol=1e-10)
    np.testing.assert_allclose(qdd0, plan.qdd[0], atol=1e-8)
    # vectorised sampling uses the lead-in before the first knot too
    qv = plan.sample(np.array([0.0, 0.2, 0.8]))[0]
    np.testing.assert_allclose(qv[0], state[0], atol=1e-12)
    np.testing.assert_allclose(qv[1], plan.sample(0.2)[0], atol=1e-12)
    np.testing.assert_allclose(qv[2], poly(coef, np.array([0.8]))[0], atol=1e-12)


# ---- plan_from_points -------------------------------------------------------------------------


def points(n: int = 3, *, q0: float = 0.1) -> dict:
    t = [0.1 * k for k in range(n)]
    return {
        "joint_names": NAMES,
        "times": t,
        "positions": [[q0 + 0.01 * k + 0.001 * j for j in range(4)] for k in range(n)],
        "velocities": [],
        "accelerations": [],
        "efforts": [],
        "limits": WIDE,
    }


def rejected(**changes) -> GoalRejected:
    with pytest.raises(GoalRejected) as err:
        plan_from_points(**(points() | changes))
    return err.value


def test_points_in_any_joint_order_give_a_plan_in_chain_order() -> None:
    p = points()
    order = [2, 0, 3, 1]
    names = [NAMES[j] for j in order]
    pos = [[row[j] for j in order] for row in p["positions"]]
    vel = [[10.0 * (j + 1) * 0.01 for j in order] for _ in pos]
    plan = plan_from_points(**(p | {"joint_names": names, "positions": pos, "velocities": vel}))
    np.testing.assert_allclose(plan.q, np.asarray(p["positions"]))
    np.testing.assert_allclose(plan.qd[0], [0.1, 0.2, 0.3, 0.4])
    assert plan.qdd is None
    assert plan.effort is None
    assert plan.duration == pytest.approx(0.2)


def test_outputs_are_sorted_and_checked() -> None:
    outs = [(0.2, "vacuum", False), (0.05, "vacuum", True)]
    plan = plan_from_points(**points(), outputs=outs, known_outputs=("vacuum",))
    assert plan.outputs == [(0.05, "vacuum", True), (0.2, "vacuum", False)]
    err = rejected(outputs=[(0.1, "laser", True)], known_outputs=("vacuum",))
    assert err.code is ResultCode.INVALID_GOAL
    assert "unknown output 'laser'" in str(err)
    err = rejected(outputs=[(0.5, "vacuum", True)], known_outputs=("vacuum",))
    assert "outside the trajectory" in str(err)


@pytest.mark.parametrize(
    ("changes", "code", "words"),
    [
        ({"times": [], "positions": []}, ResultCode.INVALID_GOAL, "no points"),
        ({"max_points": 2}, ResultCode.INVALID_GOAL, "at most max_points = 2"),
        ({"max_duration": 0.15}, ResultCode.INVALID_GOAL, "at most max_duration = 0.15"),
        ({"joint_names": [*NAMES[:3], "joint_9"]}, ResultCode.INVALID_JOINTS, "joint_9"),
        ({"joint_names": [*NAMES[:3], NAMES[0]]}, ResultCode.INVALID_JOINTS, "exactly"),
        ({"times": [0.0, 0.2, 0.2]}, ResultCode.NON_MONOTONIC_TIME, "point 2 at 0.200000 s"),
        ({"times": [0.0, -0.1, 0.2]}, ResultCode.INVALID_GOAL, "point 1 is -0.1 s"),
        ({"times": [0.0, math.nan, 0.2]}, ResultCode.INVALID_GOAL, "point 1 is nan s"),
        (
            {"positions": [[0.1] * 4, [0.1, 0.1, math.inf, 0.1], [0.1] * 4]},
            ResultCode.INVALID_GOAL,
            "positions of point 1, joint index 2 is inf",
        ),
        (
            {"positions": [[0.1] * 4, [0.1] * 3, [0.1] * 4]},
            ResultCode.INVALID_GOAL,
            "point 1 (t = 0.1000 s) has 3",
        ),
        ({"accelerations": [[0.0] * 4] * 3}, ResultCode.INVALID_GOAL, "without velocities"),
        (
            {"positions": [[0.1] * 4, [0.1, 3.5, 0.1, 0.1], [0.1] * 4]},
            ResultCode.LIMIT_VIOLATED,
            "joint_2 position 3.5 rad outside [-3, 3]",
        ),
        (
            {"velocities": [[0.0] * 4, [0.0, 0.0, 0.0, -150.0], [0.0] * 4]},
            ResultCode.LIMIT_VIOLATED,
            "joint_4 velocity -150 rad/s outside [-100, 100]",
        ),
    ],
)
def test_each_bad_goal_is_refused_with_its_code_and_what_is_wrong(changes, code, words) -> None:
    err = rejected(**changes)
    assert err.code is code
    assert words in str(err), str(err)


def test_a_huge_bad_goal_gets_a_short_message() -> None:
    names = [f"joint_{'x' * 5000}_{k}" for k in range(4)]
    err = rejected(joint_names=names)
    assert err.code is ResultCode.INVALID_JOINTS
    assert len(str(err)) <= MAX_MESSAGE


# ---- splice -----------------------------------------------------------------------------------


def quintic_plan(start: float = 0.0) -> JointTrajectoryPlan:
    coef = RNG.normal(0.0, 0.2, (6, 4))
    plan = knots_of(coef, np.linspace(0.0, 1.0, 6), 2)
    plan.start = start
    return plan


def test_splice_starts_in_the_given_state_and_ends_on_the_plan() -> None:
    plan = quintic_plan(start=10.0)
    now, blend = 10.3, 0.05
    state = tuple(a + d for a, d in zip(plan.sample(0.3)[:3], (0.01, -0.2, 5.0), strict=True))
    m = SplicedTrajectory(plan, state, now, blend)
    for got, want in zip(m.sample(now)[:3], state, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)
    for t in (now + blend, now + blend + 0.2):  # from the end of the blend: the plan itself
        for got, want in zip(m.sample(t)[:3], plan.sample(t - plan.start)[:3], strict=True):
            np.testing.assert_allclose(got, want, atol=1e-9)
    # continuous in between: small steps give small changes (no jump inside the blend)
    ts = now + np.linspace(0.0, blend, 501)
    q = np.array([m.sample(float(t))[0] for t in ts])
    assert np.abs(np.diff(q, axis=0)).max() < 1e-3
    assert m.peak_correction_acceleration() >= 5.0


def test_without_splice_the_motion_is_the_plan() -> None:
    plan = quintic_plan(start=2.0)
    m = SplicedTrajectory(plan)
    assert m.peak_correction_acceleration() == 0.0
    for got, want in zip(m.sample(2.4), plan.sample(0.4), strict=True):
        np.testing.assert_allclose(got, want)
