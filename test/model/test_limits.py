"""One joint-limit type (model/limits.py) shared by validation, Ruckig moves and the planner.

The type's own rules, then each user held to a *changed* limit set: a check that ignored the
limits it is given would pass the default robot and fail here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from par4_driver.control.controller import ControllerParams, execution_limits
from par4_driver.control.moves import AxisLimits, joint_move, stop_move
from par4_driver.errors import ConfigError, PlanningError
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.limits import JointLimitSet
from par4_planner.motion import limits as planner_limits
from par4_planner.motion.cycle import Law, MoveOptions, plan_move
from par4_planner.motion.limits import check_limits
from par4_planner.motion.paths import cycle_path
from par4_planner.motion.topp import ToppLimits, time_optimal_law
from par4_planner.motion.trajectory import PathTrajectory

PICK = np.array([-0.1525, 0.0, -0.625, 0.0])
PLACE = np.array([0.1525, 0.0, -0.625, 0.0])


def test_from_config_caps_the_speed_by_the_drives_and_takes_their_peak_torque(
    default_config,
) -> None:
    slow_drives = replace(default_config, drives=replace(default_config.drives, speed_max=20.0))
    lim = JointLimitSet.from_config(slow_drives)
    jl = default_config.joint_limits
    assert (lim.position_min, lim.position_max) == (jl.position_min, jl.position_max)
    assert lim.velocity == 20.0
    assert lim.speed == 20.0  # the planner's name
    assert lim.acceleration == jl.acceleration_max
    assert lim.torque == default_config.drives.torque_peak
    assert lim.jerk == math.inf
    assert JointLimitSet.from_config(default_config, torque=50.0).torque == 50.0
    # the driver's goal limits and the planner's check are the same object kind and values
    assert execution_limits(default_config) == JointLimitSet.from_config(default_config)
    assert planner_limits.JointLimitSet is JointLimitSet


@pytest.mark.parametrize(
    ("bad", "words"),
    [
        ({"velocity": math.nan}, "velocity = nan: must be a number"),
        ({"position_min": 1.0, "position_max": 1.0}, "must be < position_max"),
        ({"acceleration": 0.0}, "acceleration = 0.0: must be > 0"),
        ({"jerk": -1.0}, "jerk = -1.0: must be > 0"),
        ({"torque": "100"}, "torque = '100': must be a number"),
    ],
)
def test_nonsense_limits_are_refused_naming_the_bound(bad, words) -> None:
    with pytest.raises(ConfigError) as err:
        JointLimitSet(**bad)
    assert words in str(err.value)


def test_unbounded_by_default() -> None:
    lim = JointLimitSet()
    assert all(
        math.isinf(getattr(lim, f))
        for f in ("position_max", "velocity", "acceleration", "torque", "jerk")
    )
    assert lim.position_min == -math.inf


def test_ruckig_moves_respect_the_limit_set_they_are_given() -> None:
    lim = JointLimitSet(velocity=2.0, acceleration=20.0, jerk=500.0)
    move = joint_move(np.zeros(4), np.array([0.5, -0.3, 0.1, 0.0]), lim)
    t = np.linspace(0.0, move.duration, 2001)
    _, qd, qdd = move.at_time(t)
    assert np.abs(qd).max() <= 2.0 + 1e-9
    assert np.abs(qdd).max() <= 20.0 + 1e-9
    assert np.abs(qd).max() > 1.9  # the bound is reached: a faster move would break it
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.abs(jerk).max() <= 500.0 * 1.01
    # the same move under per-axis Ruckig bounds built from it
    same = joint_move(np.zeros(4), np.array([0.5, -0.3, 0.1, 0.0]), AxisLimits.of(lim))
    assert same.duration == pytest.approx(move.duration)
    with pytest.raises(PlanningError, match="jerk limits"):
        joint_move(np.zeros(4), np.ones(4), JointLimitSet(velocity=1.0, acceleration=1.0))


def test_the_controller_stop_uses_its_stop_limits() -> None:
    p = ControllerParams(stop_velocity=10.0, stop_acceleration=100.0, stop_jerk=1e4)
    assert p.stop_limits == JointLimitSet(velocity=10.0, acceleration=100.0, jerk=1e4)
    assert p.home_limits.velocity == p.home_velocity
    stop = stop_move(np.zeros(4), np.full(4, 5.0), np.zeros(4), p.stop_limits)
    _, qd, qdd = stop.at_time(np.linspace(0.0, stop.duration, 500))
    assert np.abs(qdd).max() <= 100.0 + 1e-9
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    assert stop.duration >= 5.0 / 100.0  # at most 100 rad/s² to lose 5 rad/s


def test_the_planner_check_holds_samples_to_the_limit_set(default_config) -> None:
    move = plan_move(default_config, PICK, PLACE, MoveOptions(law=Law.TIME_OPTIMAL))
    lim = JointLimitSet.from_config(default_config)
    assert check_limits(move.samples, lim) == []
    peak_speed = float(np.abs(move.samples.qd).max())
    tight = replace(lim, velocity=0.5 * peak_speed)
    (v,) = check_limits(move.samples, tight)
    assert (v.limit, v.bound) == ("speed", pytest.approx(0.5 * peak_speed))


def test_the_time_optimal_law_holds_to_its_joint_limits(default_config) -> None:
    dyn = Dynamics(default_config)
    path = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)
    free = time_optimal_law(path, default_config, ToppLimits(150.0, 1e5), dyn=dyn)
    speed = float(np.abs(PathTrajectory(path, free, dyn).sample(1e-3).qd).max())
    cap = 0.6 * speed
    joints = replace(JointLimitSet.from_config(default_config), velocity=cap)
    law = time_optimal_law(path, default_config, ToppLimits(150.0, 1e5, joints=joints), dyn=dyn)
    s = PathTrajectory(path, law, dyn).sample(1e-4)
    assert np.abs(s.qd).max() <= cap * (1 + 1e-3)
    assert law.duration > free.duration
    # ``torque`` overrides the joint set's torque (the torque-minimal law's knob)
    assert ToppLimits(torque=90.0, joints=joints).joint_limits(default_config).torque == 90.0
    assert ToppLimits().joint_limits(default_config) == JointLimitSet.from_config(default_config)
