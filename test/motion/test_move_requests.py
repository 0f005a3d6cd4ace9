"""Bad move requests are refused with the field named, and no returned motion breaks a limit.

Each case was found by a hostile-input campaign (a helper session given only the API and its
contract): a torque option above the drives' rating replaced it (motions at 400-545 N·m
against 214.2 came back), a coarse period or a move shorter than a period was checked only at
its samples (a 3.6 µs move at 1.5e6 rad/s came back), period = inf crashed the interpreter,
a_max = 1e-12 hung it, and other values escaped as ZeroDivisionError, ValueError or TypeError.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from motion_helpers import ADEPT

from par4_driver.errors import ConfigError, InvalidMotionRequest, Par4Error, PlanningError
from par4_driver.model.limits import JointLimitSet
from par4_planner.motion.cycle import CHECK_PERIOD, Law, MoveOptions, limit_check, plan_move
from par4_planner.motion.limits import LimitExceeded, require_within_limits
from par4_planner.motion.topp import ToppLimits


def test_a_torque_option_only_lowers_the_drives_rating(config) -> None:
    peak = config.drives.torque_peak
    assert JointLimitSet.from_config(config, torque=500.0).torque == peak
    assert JointLimitSet.from_config(config, torque=100.0).torque == 100.0
    assert ToppLimits(torque=500.0).joint_limits(config).torque == peak
    # a hard move that needs more than the drives give: refused, not planned at 400 N·m
    hard = ((0.0, 0.3, -0.65, 0.0), (-0.6, 0.0, -0.7, 0.5))
    for law in (Law.ADAPTIVE, Law.TIME_OPTIMAL, Law.RUCKIG):
        try:
            move = plan_move(config, *hard, MoveOptions(law=law, a_max=600.0, torque_limit=500.0))
        except PlanningError:
            continue  # LimitExceeded, or the law's own refusal
        assert np.abs(move.samples.tau).max() <= peak * (1 + 1e-9), law


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("a_max", math.inf),
        ("a_max", 0.0),
        ("a_max", -1.0),
        ("a_max", 1e-12),
        ("a_max", None),
        ("a_max", "150"),
        ("j_max", -1.0),
        ("j_max", math.nan),
        ("v_max", 0.0),
        ("rise", math.inf),
        ("corner", -0.01),
        ("corner_speed_factor", math.inf),
        ("corner_speed_factor", 1.0),
        ("duration", 0.0),
        ("duration", -1.0),
        ("duration", 1e12),
        ("period", math.inf),
        ("period", 0.5),
        ("period", 1e-12),
        ("period", 0.0),
        ("torque_limit", 0.0),
        ("torque_limit", math.nan),
        ("law", "warp"),
        ("path", "zigzag"),
    ],
)
def test_bad_options_are_refused_naming_the_field(field: str, value) -> None:
    with pytest.raises(InvalidMotionRequest) as err:
        MoveOptions(**{field: value})
    assert field in str(err.value) or repr(value) in str(err.value), str(err.value)


@pytest.mark.parametrize("goal", ["abcd", [1j, 0, 0, 0], {"x": 1}, [0.0, 0.0, -0.7], None])
def test_bad_poses_are_refused(config, goal) -> None:
    with pytest.raises(InvalidMotionRequest, match="goal pose"):
        plan_move(config, ADEPT[0], goal, MoveOptions(law=Law.ADAPTIVE))


def test_ruckig_refuses_a_zero_length_move_as_the_other_laws_do(config) -> None:
    for law in (Law.RUCKIG, Law.ADAPTIVE, Law.TIME_OPTIMAL):
        with pytest.raises(PlanningError, match="coincide"):
            plan_move(config, ADEPT[0], ADEPT[0], MoveOptions(law=law))


def test_a_move_shorter_than_its_samples_is_checked_between_them(config) -> None:
    """A 5 mm sine move in 5 ms sampled every 10 ms: its two samples are at rest, so a check
    of the samples alone passes; the motion between them does not."""
    opts = MoveOptions(law=Law.SINE_RAMP, duration=0.005, period=0.01, check_limits=False)
    goal = ADEPT[0] + np.array([0.005, 0.0, 0.0, 0.0])
    move = plan_move(config, ADEPT[0], goal, opts)
    limits = JointLimitSet.from_config(config)
    assert move.samples.t.size == 2
    require_within_limits(move.samples, limits)  # the samples alone: nothing to see
    fine = move.trajectory.sample(move.duration / 50)
    with pytest.raises(LimitExceeded):
        require_within_limits(fine, limits)  # the motion breaks a limit
    with pytest.raises(LimitExceeded):
        limit_check(move.trajectory, move.samples, limits)
    with pytest.raises(LimitExceeded):
        plan_move(
            config, ADEPT[0], goal, MoveOptions(law=Law.SINE_RAMP, duration=0.005, period=0.01)
        )
    # an ordinary move at 1 ms is not sampled twice (no cost on the planner's path)
    assert CHECK_PERIOD == 1e-3


def test_conveyor_cycle_settings_and_inputs_are_refused_with_their_reason(config) -> None:
    from par4_planner.conveyor.belt import BeltConfig, BeltEstimator
    from par4_planner.conveyor.intercept import CycleConfig, CyclePlanner, InterceptionError
    from par4_planner.conveyor.tracking import Detection, InvalidDetectionError, Tracker

    with pytest.raises(ConfigError, match=r"cycle period 10\.0 s must be <= 0\.01"):
        CycleConfig(period=10.0)
    with pytest.raises(ConfigError, match="dwell"):
        CycleConfig(dwell=-1.0)
    with pytest.raises(ConfigError, match="place pose"):
        CycleConfig(place=(math.nan, 0.0, -0.65, 0.0))
    far = CyclePlanner(config, CycleConfig(place=(2.0, 0.0, -0.65, 0.0)))
    with pytest.raises(InterceptionError, match="the duration table"):
        far.move_estimate(np.zeros(3))
    with pytest.raises(InvalidDetectionError, match=r"position \(0.1, 0.2\) must be"):
        Detection("a", "box", 1.0, (0.1, 0.2), 0.0).validate(1.0)  # type: ignore[arg-type]
    belt = BeltEstimator(BeltConfig())
    for k in range(30):
        belt.update(100.0 + 0.01 * k, 0.005 * k, 0.5, True)
    track, _ = Tracker(belt).update(Detection("a", "box", 100.25, (-0.7, 0.0, -0.7), 0.0))
    cp = CyclePlanner(config, CycleConfig())
    for v in (0.0, -0.5, math.nan):
        with pytest.raises(InterceptionError, match="running belt"):
            cp.plan(track, belt, v, 100.3)
    assert issubclass(InterceptionError, Par4Error)
