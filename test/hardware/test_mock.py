"""The mock hardware plugin (hardware/mock.py): both fidelities, every fault, its parameters.

The mock is stepped like the control loop steps it: ``write`` a command, ``read`` one period
later, at simulated monotonic times (1 kHz).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from par4_driver.errors import HardwareError
from par4_driver.hardware.interface import HardwareInterface, JointCommand, ReturnType
from par4_driver.hardware.mock import Fidelity, MockHardware, MockParams

DT = 1e-3


def mock(config, **params) -> MockHardware:
    hw = MockHardware()
    hw.configure(config, params)
    hw.activate()
    return hw


def drive(hw: MockHardware, q_of_t, t0: float, t1: float, v_of_t=None) -> tuple[float, list]:
    """Command ``q_of_t(t)`` every period from t0 to t1; return the end time and the readings."""
    t, log = t0, []
    while t < t1 - 1e-12:
        v = np.zeros(4) if v_of_t is None else v_of_t(t)
        hw.write(t, JointCommand(np.asarray(q_of_t(t), dtype=float), v))
        t += DT
        rc, reading = hw.read(t)
        log.append((t, rc, reading))
    return t, log


def test_the_mock_is_a_hardware_interface_and_fidelity_is_an_enum(config) -> None:
    hw = mock(config, fidelity="ideal")
    assert isinstance(hw, HardwareInterface)
    assert hw.params.fidelity is Fidelity.IDEAL
    assert MockParams(fidelity=Fidelity.SERVO).fidelity is Fidelity.SERVO
    assert hw.status()["fidelity"] == "ideal"
    with pytest.raises(HardwareError, match=r"mock.fidelity = 'perfect': must be 'ideal' or"):
        MockParams(fidelity="perfect")


def test_parameter_defaults_are_plain_values_that_configure_the_mock(config) -> None:
    defaults = MockHardware.parameter_defaults()
    assert defaults["fidelity"] == "servo"
    assert type(defaults["fidelity"]) is str  # a ROS parameter: no enum
    assert "initial_position" not in defaults  # None has no ROS parameter type
    MockHardware.check_parameters(defaults)
    with pytest.raises(HardwareError, match=r"unknown parameter\(s\) \['kpp'\]"):
        MockHardware.check_parameters({"kpp": 1.0})
    with pytest.raises(HardwareError, match=r"mock\.stall_axis = 5"):
        MockHardware.check_parameters({"stall_axis": 5})


# ---- ideal ------------------------------------------------------------------------------------


def test_ideal_state_is_the_command_held_over_the_period(config) -> None:
    hw = mock(config, fidelity="ideal")
    hw.read(0.0)
    q0 = hw.q.copy()
    v = np.array([0.1, -0.2, 0.3, 0.0])
    hw.write(0.0, JointCommand(q0, v))
    rc, r = hw.read(DT)
    assert rc is ReturnType.OK
    np.testing.assert_allclose(r.position, q0 + v * DT, atol=hw.resolution)
    np.testing.assert_allclose(r.velocity, v)
    # the effort is the model torque of the commanded motion: gravity holds the arms at rest
    hw.write(DT, JointCommand(q0))
    _, r = hw.read(2 * DT)
    assert np.all(np.abs(r.effort) > 0.1)


def test_positions_are_quantised_by_the_encoder(config) -> None:
    hw = mock(config, fidelity="ideal", encoder_counts=1000, gear_ratio=1.0)
    hw.write(0.0, JointCommand(hw.q + 0.0123))
    _, r = hw.read(DT)
    counts = r.position / hw.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert hw.resolution == pytest.approx(2 * math.pi / 1000)
    assert np.abs(r.position - hw.q).max() <= hw.resolution / 2 + 1e-12


def test_noise_is_seeded(config) -> None:
    a = mock(config, fidelity="ideal", noise_std=1e-4, seed=3)
    b = mock(config, fidelity="ideal", noise_std=1e-4, seed=3)
    c = mock(config, fidelity="ideal")
    ra, rb, rc = (hw.read(0.0)[1].position for hw in (a, b, c))
    np.testing.assert_array_equal(ra, rb)
    assert np.abs(ra - rc).max() > 1e-6


def test_a_late_master_is_bridged_by_the_commands_trajectory(config) -> None:
    """A buffered drive: a command older than AHEAD_AFTER is replaced by its ``ahead``, for
    ``buffer_time`` (0.25 s: this VM's host stalls reach 150-330 ms)."""
    hw = mock(config, fidelity="ideal")
    q0 = hw.q.copy()

    def ahead(t: float):
        return q0 + 0.5 * t, np.full(4, 0.5), np.zeros(4), np.zeros(4)

    hw.write(0.0, JointCommand(q0, ahead=ahead))
    _, r = hw.read(0.01)  # 10 ms late: where the trajectory is then, not the held command
    np.testing.assert_allclose(r.position, q0 + 0.005, atol=hw.resolution)
    _, r = hw.read(0.2)  # a 200 ms stall, inside the 250 ms buffer: still on the trajectory
    np.testing.assert_allclose(r.position, q0 + 0.5 * 0.2, atol=hw.resolution)
    _, r = hw.read(0.4)  # beyond the buffer (buffer_time): holds where the buffer ended
    np.testing.assert_allclose(r.position, q0 + 0.5 * hw.params.buffer_time, atol=hw.resolution)
    np.testing.assert_allclose(r.velocity, 0.0)


def test_digital_outputs_are_logged_when_they_change(config) -> None:
    hw = mock(config, fidelity="ideal")
    q = hw.q.copy()
    for t, on in ((0.0, True), (DT, True), (2 * DT, False)):
        hw.write(t, JointCommand(q, outputs={"vacuum": on}))
    assert hw.output_log == [(0.0, "vacuum", True), (2 * DT, "vacuum", False)]


# ---- servo ------------------------------------------------------------------------------------


def test_servo_follows_a_move_with_a_small_following_error(config) -> None:
    hw = mock(config)  # servo is the default
    assert hw.params.fidelity is Fidelity.SERVO
    q0 = hw.q.copy()
    amp, w = 0.05, 2 * math.pi * 2.0

    def q_of_t(t: float) -> np.ndarray:
        return q0 + amp * (1 - math.cos(w * t))

    def v_of_t(t: float) -> np.ndarray:
        return np.full(4, amp * w * math.sin(w * t))

    _, log = drive(hw, q_of_t, 0.0, 0.5, v_of_t)
    err = max(np.abs(r.position - q_of_t(t)).max() for t, _, r in log)
    assert err < 2e-3  # rad, on a 0.1 rad, 2 Hz motion
    assert all(rc is ReturnType.OK for _, rc, _ in log)
    # a drive that did not move would lag by the whole motion: the check above can fail
    assert np.abs(q_of_t(0.25) - q0).max() > 0.05


def test_servo_torque_saturates_at_the_reduced_drive_limit(config) -> None:
    hw = mock(config, torque_scale=0.1)
    q0 = hw.q.copy()
    _, log = drive(hw, lambda t: q0 + 0.3, 0.0, 0.05)  # a 0.3 rad step: saturates the drive
    limit = 0.1 * config.drives.torque_peak
    efforts = np.array([r.effort for _, _, r in log])
    assert np.abs(efforts).max() <= limit + 1e-9
    assert np.abs(efforts).max() > 0.99 * limit


def test_a_stalled_axis_does_not_move(config) -> None:
    hw = mock(config, stall_axis=2)
    q0 = hw.q.copy()
    _, log = drive(hw, lambda t: q0 + 0.5 * t, 0.0, 0.2, lambda t: np.full(4, 0.5))
    moved = log[-1][2].position - q0
    assert abs(moved[1]) < 1e-6
    assert np.all(np.abs(moved[[0, 2, 3]]) > 0.05)
    assert "stall_axis=2" in hw.status()["faults"]


@pytest.mark.parametrize("fidelity", ["ideal", "servo"])
def test_encoder_dropout_fails_reads_until_it_is_gone_and_recovered(config, fidelity) -> None:
    hw = mock(config, fidelity=fidelity)
    hw.inject(encoder_dropout=True)
    rc, reading = hw.read(DT)
    assert rc is ReturnType.ERROR
    assert reading is None
    assert "encoder dropout" in hw.error
    assert "encoder dropout is still on" in hw.recover()
    hw.inject(encoder_dropout=False)
    assert hw.recover() == ""
    assert hw.error == ""
    assert hw.read(2 * DT)[0] is ReturnType.OK


@pytest.mark.parametrize("fidelity", ["ideal", "servo"])
def test_latency_makes_commands_take_effect_cycles_late(config, fidelity) -> None:
    hw = mock(config, fidelity=fidelity, latency_cycles=3)
    q0 = hw.q.copy()
    targets = [q0 + 0.001 * k for k in range(6)]
    for k, q in enumerate(targets):
        hw.write(k * DT, JointCommand(q))
    # six commands written, three held back: the one in effect is the third (index 2)
    np.testing.assert_allclose(hw.cmd.position, targets[2])
    hw0 = mock(config, fidelity=fidelity)
    for k, q in enumerate(targets):
        hw0.write(k * DT, JointCommand(q))
    np.testing.assert_allclose(hw0.cmd.position, targets[-1])


def test_a_slow_bus_blocks_the_read(config) -> None:
    hw = mock(config, fidelity="ideal", bus_delay=0.02)
    t0 = time.monotonic()
    hw.read(DT)
    assert time.monotonic() - t0 >= 0.02


def test_inject_changes_live_parameters_only_and_validates(config) -> None:
    hw = mock(config, fidelity="ideal")
    assert MockHardware.live_parameters() == MockHardware.LIVE
    hw.inject(torque_scale=0.5, noise_std=1e-5)
    assert (hw.params.torque_scale, hw.params.noise_std) == (0.5, 1e-5)
    with pytest.raises(HardwareError, match=r"\['kp'\] cannot change at run time"):
        hw.inject(kp=1.0)
    before = hw.params
    with pytest.raises(HardwareError, match="stall_axis"):
        hw.inject(stall_axis=9)
    assert hw.params is before  # nothing changed


def test_recover_restarts_a_simulated_robot_in_an_impossible_state(config) -> None:
    hw = mock(config, fidelity="ideal")
    start = hw.q.copy()
    hw.q = hw.q + np.array([0.6, 0.0, 0.0, 0.0])  # no mechanism has these joints
    assert hw.recover() == ""
    assert hw.simulator_resets == 1
    np.testing.assert_allclose(hw.q, start)
    assert hw.recover() == ""  # a sound state: nothing to restart
    assert hw.simulator_resets == 1


def test_an_inactive_mock_does_not_move(config) -> None:
    hw = mock(config, fidelity="ideal")
    hw.deactivate()
    q0 = hw.q.copy()
    hw.write(0.0, JointCommand(q0 + 0.1, np.ones(4)))
    hw.read(0.01)
    np.testing.assert_allclose(hw.q, q0)
