"""What the laws claim to bound, checked by a second method (issue 9): the acceleration-only bound
at the full a_max, path jerk vs the tool's Cartesian jerk, exact peaks, the torque-minimal law."""

from __future__ import annotations

import numpy as np
import pytest
from motion_helpers import ADEPT

from par4_driver.errors import PlanningError
from par4_planner.motion.cycle import Law, MoveOptions, PathShape, plan_move
from par4_planner.motion.paths import cycle_path
from par4_planner.motion.topp import (
    ToppLimits,
    cartesian_jerk_peak,
    time_optimal_law,
    time_scaled,
    torque_minimal_law,
)
from par4_planner.motion.trajectory import PathTrajectory


@pytest.fixture(scope="module")
def adept_path():
    return cycle_path(ADEPT[0][:3], ADEPT[1][:3], rise=0.0, corner=0.025)


def fd_jerk_peak(path, law, h: float = 2e-5) -> float:
    """‖x⃛‖ by third central differences of the positions (independent of the analytic terms)."""
    t = np.arange(2 * h, law.duration - 2 * h, h / 4)
    p = [path.evaluate(law.evaluate(t + k * h)[0]).p for k in (-1.5, -0.5, 0.5, 1.5)]
    return float(np.linalg.norm((p[3] - 3 * p[2] + 3 * p[1] - p[0]) / h**3, axis=1).max())


def test_acceleration_only_bound_uses_the_full_a_max(config, dyn, adept_path) -> None:
    """accel_fraction = 1.0 works (it raised "exceeded by 0.00 %") and the law reaches a_max."""
    law = time_optimal_law(
        adept_path, config, ToppLimits(150.0, 1e12), dyn=dyn, ds=2.5e-4, accel_fraction=1.0
    )
    peak = PathTrajectory(adept_path, law, dyn).peaks().acceleration
    assert 150.0 * 0.9999 <= peak <= 150.0 * 1.0001
    assert 2 * law.duration == pytest.approx(0.2338, abs=0.0005)  # MOTION.md: 0.234 s
    at99 = time_optimal_law(
        adept_path, config, ToppLimits(150.0, 1e12), dyn=dyn, ds=2.5e-4, accel_fraction=0.99
    )
    assert law.duration < at99.duration
    with pytest.raises(PlanningError, match="accel_fraction"):
        time_optimal_law(adept_path, config, dyn=dyn, accel_fraction=1.5)


@pytest.mark.parametrize("j_max", [5e3, 2e4, 1e5])
def test_path_jerk_and_cartesian_jerk_bounds_hold(config, dyn, adept_path, j_max) -> None:
    """j_max bounds the path jerk |s⃛| (what it claims); the tool's Cartesian jerk is bounded only
    with ``cartesian_jerk``, and then it holds, measured by finite differences of positions."""
    law = time_optimal_law(adept_path, config, ToppLimits(150.0, j_max), dyn=dyn)
    t = np.linspace(0, law.duration, 40001)
    assert np.abs(law.evaluate(t)[3]).max() <= j_max * (1 + 1e-6)
    free = cartesian_jerk_peak(adept_path, law)
    assert fd_jerk_peak(adept_path, law) == pytest.approx(free, rel=0.02)
    if j_max < 5e4:
        assert free > 1.5 * j_max  # the curvature terms: why cartesian_jerk exists
    bounded = time_optimal_law(
        adept_path, config, ToppLimits(150.0, j_max, cartesian_jerk=j_max), dyn=dyn
    )
    peak = cartesian_jerk_peak(adept_path, bounded)
    assert peak <= j_max * (1 + 1e-6)
    assert fd_jerk_peak(adept_path, bounded) <= j_max * 1.02
    assert peak >= 0.9 * j_max  # not slower than it needs to be
    assert bounded.duration >= law.duration - 1e-12


def test_exact_peaks_converge_and_exceed_the_control_samples(config, dyn) -> None:
    move = plan_move(config, ADEPT[0], ADEPT[1], MoveOptions(check_limits=False), dynamics=dyn)
    fine, finer = move.trajectory.peaks(), move.trajectory.peaks(5e-6)
    np.testing.assert_allclose(fine.torque, finer.torque, rtol=1e-4)
    assert fine.acceleration == pytest.approx(finer.acceleration, rel=1e-4)
    coarse = np.abs(move.samples.tau).max(axis=0)
    assert np.all(fine.torque >= coarse - 1e-9)
    assert move.summary()["peak_torque_1"] == fine.torque[0]


def test_torque_minimal_law_meets_the_time_at_the_lowest_torque(config, dyn, adept_path) -> None:
    """At the half ellipse's time: exactly that duration, an achieved peak at most the limit it
    was solved under, lower than every other law at equal time, and minimal: 2 % less torque
    cannot make that time."""
    opts = MoveOptions(law=Law.SINE_RAMP, check_limits=False)
    ell = plan_move(config, ADEPT[0], ADEPT[1], opts, dynamics=dyn)
    T = ell.duration
    lim = ToppLimits(2000.0, 1e8)
    law, tau = torque_minimal_law(adept_path, config, T, lim, dyn=dyn, ds=5e-4)
    assert law.duration == pytest.approx(T, rel=1e-12)
    peak = PathTrajectory(adept_path, law, dyn).peaks().torque.max()
    assert peak <= tau * 1.01
    assert peak < 0.55 * ell.trajectory.peaks().torque.max()  # about −52 % on this path
    slower = time_optimal_law(
        adept_path, config, ToppLimits(2000.0, 1e8, torque=0.98 * tau), dyn=dyn, ds=5e-4
    )
    assert slower.duration > T
    # planner law: same figure through plan_move, on either path shape
    for shape in (PathShape.CLOTHOID, PathShape.HALF_ELLIPSE):
        mv = plan_move(
            config,
            ADEPT[0],
            ADEPT[1],
            MoveOptions(
                law=Law.TORQUE_MINIMAL,
                duration=T,
                path=shape,
                a_max=2000.0,  # the half ellipse itself peaks above 150 m/s² (centripetal)
                j_max=1e6,
                check_limits=False,
            ),
            dynamics=dyn,
        )
        assert mv.duration == pytest.approx(T, rel=1e-12)
        assert mv.trajectory.peaks().torque.max() < ell.trajectory.peaks().torque.max()
    with pytest.raises(PlanningError, match="too short"):
        torque_minimal_law(adept_path, config, 0.05, dyn=dyn)
    with pytest.raises(PlanningError, match="duration is required"):
        plan_move(config, ADEPT[0], ADEPT[1], MoveOptions(law=Law.TORQUE_MINIMAL), dynamics=dyn)
    with pytest.raises(PlanningError, match="cannot be sped up"):
        time_scaled(law, 0.5 * T)
