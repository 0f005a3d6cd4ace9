"""Property test (issue 8): random goals, valid, near the limits and malformed, against the
controller and the ideal mock. Either a goal is rejected with a code, or everything the loop
commands stays within every position, speed, acceleration and torque limit and assembles the
mechanism; the controller never ends in fault.

CI runs a short budget; a longer run: ``PAR4_HYPOTHESIS_EXAMPLES=2000 tools/run python -m pytest
test/driver/test_safety_property.py``.
"""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from par4_driver.control.controller import Controller, ControllerParams, Mode
from par4_driver.control.execution import GoalRejected, ResultCode, plan_from_points
from par4_driver.hardware.mock import MockHardware
from par4_driver.model.config import JOINT_NAMES

DT = 1e-3
NAMES = list(JOINT_NAMES)
EXAMPLES = int(os.environ.get("PAR4_HYPOTHESIS_EXAMPLES", "30"))

offsets = st.tuples(
    st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.15, 0.15), st.floats(-0.6, 0.6)
)
goal = st.fixed_dictionaries(
    {
        "n": st.integers(1, 4),
        "first": st.sampled_from([0.0, 0.002, 0.02, 0.3, 0.6, 1.0]),
        "dts": st.lists(st.floats(0.001, 0.6), min_size=4, max_size=4),
        "poses": st.lists(offsets, min_size=4, max_size=4),
        "kind": st.sampled_from(["pose", "pose", "raw"]),  # raw: joints offset independently
        "raw": st.lists(st.floats(-0.6, 0.6), min_size=4, max_size=4),
        "derivs": st.sampled_from(["none", "zero", "random"]),
        "vscale": st.floats(0.0, 60.0),
        "second_at": st.one_of(st.none(), st.floats(0.0, 1.0)),
        "scale": st.sampled_from([0.02, 0.05, 0.1, 0.3, 1.0]),
    }
)


def build(dyn, ctl, g, rng_seed: int):
    rng = np.random.default_rng(rng_seed)
    n = g["n"]
    t = np.cumsum([g["first"], *g["dts"][: n - 1]])
    X0 = dyn.kin.pose_from_joints(ctl.desired[0])
    if g["kind"] == "pose":
        X = X0 + g["scale"] * np.array(g["poses"][:n]) * np.linspace(0.1, 1.0, n)[:, None]
        try:
            q = dyn.kin.joints_from_pose(X, check_limits=False)
        except Exception:
            q = np.tile(ctl.desired[0], (n, 1)) + np.array(g["raw"])
    else:
        q = np.tile(ctl.desired[0], (n, 1)) + np.array(g["raw"]) * np.linspace(0.1, 1, n)[:, None]
    qd = qdd = []
    if g["derivs"] == "zero":
        qd = np.zeros((n, 4))
    elif g["derivs"] == "random":
        qd = rng.uniform(-1, 1, (n, 4)) * g["vscale"]
        qdd = rng.uniform(-1, 1, (n, 4)) * g["vscale"] * 50
    plan = plan_from_points(
        NAMES,
        t.tolist(),
        np.asarray(q).tolist(),
        np.asarray(qd).tolist(),
        np.asarray(qdd).tolist(),
        [],
        ctl.limits,
    )
    plan.start_now = True
    return plan


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(first=goal, second=goal, seed=st.integers(0, 2**31))
def test_random_goals_are_refused_or_executed_within_every_limit(dyn, first, second, seed):
    hw = MockHardware()
    hw.configure(dyn.config, {"fidelity": "ideal"})
    hw.activate()
    ctl = Controller(dyn.config, hw, ControllerParams())
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    lim = ctl.limits
    t = 0.0
    log = []
    goals = []
    rejections: list[GoalRejected] = []
    for k, g in enumerate((first, second)):
        if k == 1 and g["second_at"] is None:
            break
        if k == 1:
            end = t + g["second_at"]
            while t < end:
                t += DT
                ctl.step(t)
                log.append(tuple(a.copy() for a in ctl.desired))
        try:
            plan = build(dyn, ctl, g, seed + k)
            goals.append(ctl.submit(plan, t))
        except GoalRejected as err:
            event(f"goal {k + 1} rejected: {err.code.name}")
            rejections.append(err)
        else:
            event(f"goal {k + 1} accepted")
    horizon, settle = t + 3.0, t + 0.05
    while t < horizon:
        t += DT
        ctl.step(t)
        log.append(tuple(a.copy() for a in ctl.desired))
        idle = ctl.mode is Mode.IDLE and ctl.motion is None and ctl.pending is None
        if idle and t > settle:
            break
    assert all(isinstance(e.code, ResultCode) and str(e) for e in rejections)
    assert ctl.mode is not Mode.FAULT, ctl.reason
    q = np.array([e[0] for e in log])
    qd = np.array([e[1] for e in log])
    qdd = np.array([e[2] for e in log])
    tol = 1e-6
    assert np.all(q >= lim.position_min - tol)
    assert np.all(q <= lim.position_max + tol)
    assert np.abs(qd).max() <= lim.velocity * (1 + tol)
    assert np.abs(qdd).max() <= lim.acceleration * (1 + tol)
    # what the hardware sees: set-point differences at the loop period
    assert np.abs(np.diff(q, axis=0)).max() <= lim.velocity * DT * 1.01 + 1e-9
    assert np.abs(np.diff(qd, axis=0)).max() <= lim.acceleration * DT * 1.01 + 1e-6
    X, ok = dyn.kin.assemble(q)
    assert ok.all(), f"not assembled at sample {int(np.flatnonzero(~ok)[0])}"
    Xd, Xdd = dyn.kin.pose_acceleration(X, q, qd, qdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    assert np.abs(tau).max() <= dyn.config.drives.torque_peak * 1.001
    for gl in goals:
        assert gl.done.is_set() or gl is ctl.goal
