"""Typed answers of the controller (control/outcomes.py): command outcomes and fault causes.

Callers branch on ``Outcome`` and ``FaultCause``, not on message text; the messages stay what a
person reads. Each case drives a real controller on the mock.
"""

from __future__ import annotations

import numpy as np
import pytest

from par4_driver.control.controller import Controller, ControllerParams, GoalStatus, Mode
from par4_driver.control.execution import JointTrajectoryPlan, ResultCode
from par4_driver.control.outcomes import CommandResult, Fault, FaultCause, Outcome
from par4_driver.hardware.mock import MockHardware

DT = 1e-3


def controller(config, fidelity: str = "ideal", **hw) -> tuple[Controller, MockHardware]:
    mock = MockHardware()
    mock.configure(config, {"fidelity": fidelity, **hw})
    mock.activate()
    return Controller(config, mock, ControllerParams()), mock


def run(ctl: Controller, t0: float, t1: float) -> float:
    t = t0
    while t < t1 - 1e-12:
        t += DT
        ctl.step(t)
    return t


def move(ctl: Controller, dq: np.ndarray, duration: float, now: float) -> JointTrajectoryPlan:
    """A smooth move by ``dq`` from the held position, starting now."""
    q0 = ctl.desired[0]
    t = np.linspace(0.0, duration, 41)
    s = (1 - np.cos(np.pi * t / duration)) / 2
    plan = JointTrajectoryPlan(t, q0 + np.outer(s, dq), None, None, None, start_now=True)
    plan.start = now
    return plan


def test_a_result_is_ok_only_when_done() -> None:
    assert CommandResult().ok
    assert not CommandResult(Outcome.BUSY, "cannot home while executing").ok
    assert str(Fault(FaultCause.HARDWARE_READ, "hardware read failed: x", 1.0)) == (
        "fault: hardware read failed: x"
    )
    assert FaultCause.HARDWARE_READ.hardware
    assert FaultCause.HARDWARE_WRITE.hardware
    assert not FaultCause.FOLLOWING_ERROR.hardware


def test_enable_without_a_joint_state_is_refused(config) -> None:
    ctl, _ = controller(config)
    res = ctl.enable(0.0)  # before the first period: nothing read yet
    assert res == CommandResult(
        Outcome.NO_JOINT_STATE, "no joint state from the hardware (not read yet)"
    )
    assert ctl.mode is Mode.DISABLED
    # a failing read, even while disabled, is a fault: enable then says so
    ctl, _ = controller(config, encoder_dropout=True)
    ctl.step(0.0)
    res = ctl.enable(0.0)
    assert res.outcome is Outcome.IN_FAULT
    assert "encoder dropout" in res.message


def test_home_while_moving_is_busy_and_at_rest_done(config, dyn) -> None:
    ctl, _ = controller(config)
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    home = ctl.desired[0] + 0.01
    ctl.submit(move(ctl, np.full(4, 0.02), 0.3, 0.0), 0.0)
    res = ctl.home(DT, home)
    assert res == CommandResult(Outcome.BUSY, "cannot home while executing")
    t = run(ctl, 0.0, 0.4)
    assert ctl.home(t, home).ok
    run(ctl, t, t + 2.0)
    np.testing.assert_allclose(ctl.desired[0], home, atol=1e-9)


def test_a_read_fault_aborts_the_goal_as_a_hardware_error(config) -> None:
    ctl, hw = controller(config, fidelity="servo")
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    goal = ctl.submit(move(ctl, np.full(4, 0.05), 0.5, 0.0), 0.0)
    t = run(ctl, 0.0, 0.1)
    hw.inject(encoder_dropout=True)
    t = run(ctl, t, t + 0.01)
    assert ctl.mode is Mode.FAULT
    assert ctl.fault is not None
    assert ctl.fault.cause is FaultCause.HARDWARE_READ
    assert ctl.faults == [ctl.fault]
    assert ctl.reason == str(ctl.fault)
    assert (goal.status, goal.code) == (GoalStatus.ABORTED, ResultCode.HARDWARE_ERROR)
    assert goal.message == str(ctl.fault)
    # enable does not clear it, reset says why it cannot, then clears it once it is gone
    assert ctl.enable(t).outcome is Outcome.IN_FAULT
    assert ctl.reset(t).outcome is Outcome.FAULT_PERSISTS
    hw.inject(encoder_dropout=False)
    t = run(ctl, t, t + 0.5)  # the stop that the fault started runs out
    assert ctl.reset(t).ok
    assert ctl.mode is Mode.IDLE
    assert ctl.fault is None
    assert len(ctl.faults) == 1  # the history stays


def test_a_watchdog_fault_stops_the_goal_and_is_not_a_hardware_error(config) -> None:
    """A stalled axis beyond the watchdog limit while the goal's own path tolerance is wider."""
    ctl, _ = controller(config, fidelity="servo", stall_axis=3)
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    plan = move(ctl, np.full(4, 0.3), 0.5, 0.0)
    plan.path_tolerance = np.full(4, 1.0)  # only the watchdog (0.1 rad) sees it
    goal = ctl.submit(plan, 0.0)
    run(ctl, 0.0, 0.6)
    assert ctl.fault is not None
    assert ctl.fault.cause is FaultCause.FOLLOWING_ERROR
    assert "joint_3 following error" in ctl.fault.detail
    assert (goal.status, goal.code) == (GoalStatus.ABORTED, ResultCode.STOPPED)
    assert ctl.mode is Mode.FAULT


@pytest.mark.parametrize("outcome", list(Outcome))
def test_every_outcome_has_a_distinct_value(outcome) -> None:
    assert list(Outcome).count(outcome) == 1
    assert Outcome(outcome.value) is outcome
