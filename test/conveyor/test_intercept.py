"""Belt estimator, tracker and interception (the planner's ROS-free core)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.conveyor.belt import BeltConfig, BeltEstimator, BeltUnusableError
from par4_planner.conveyor.intercept import (
    CycleConfig,
    CyclePlanner,
    InterceptCode,
    InterceptionError,
)
from par4_planner.conveyor.tracking import Detection, InvalidDetectionError, Tracker
from par4_planner.motion.cycle import Law, MoveOptions

V = 0.5  # belt speed [m/s]


@pytest.fixture(scope="module")
def dyn() -> Dynamics:
    return Dynamics(load_robot_config())


def running_belt(t0: float = 100.0, n: int = 30, rollover: float = 0.0) -> BeltEstimator:
    belt = BeltEstimator(BeltConfig(rollover=rollover))
    for k in range(n):
        t = t0 + 0.01 * k
        pos = V * (t - t0)
        belt.update(t, pos % rollover if rollover else pos, V, True)
    return belt


# ---- belt ------------------------------------------------------------------------------


def test_belt_unwraps_rollover_and_extrapolates() -> None:
    belt = running_belt(rollover=0.1)  # wraps every 0.2 s: the 0.29 s of samples wrap once
    last = belt.last
    assert last is not None
    assert last.travel == pytest.approx(V * 0.29, abs=1e-12)
    v, sigma = belt.velocity()
    assert v == pytest.approx(V, abs=1e-9)
    assert sigma < 1e-6
    assert belt.travel(100.5) == pytest.approx(0.25, abs=1e-9)
    # a position latched 30 ms ago, reported wrapped, unwraps next to the current travel
    assert belt.unwrap((V * 0.26) % 0.1) == pytest.approx(V * 0.26, abs=1e-12)


@pytest.mark.parametrize(
    ("case", "words"),
    [
        ("stale", "old"),
        ("stopped", "stopped"),
        ("reversed", "backwards"),
        ("not_running", "running = false"),
        ("empty", "no conveyor/state"),
    ],
)
def test_belt_refuses_to_plan_on_a_bad_state(case: str, words: str) -> None:
    belt = BeltEstimator()
    now = 100.29
    if case != "empty":
        for k in range(30):
            t = 100.0 + 0.01 * k
            speed = {"stopped": 0.0, "reversed": -V}.get(case, V)
            belt.update(t, speed * (t - 100.0), speed, case != "not_running")
        if case == "stale":
            now += 0.5
    with pytest.raises(BeltUnusableError, match=words):
        belt.check(now)


def test_belt_rejects_out_of_order_and_nan_and_keeps_its_state() -> None:
    belt = running_belt()
    before = belt.travel(100.3)
    with pytest.raises(ValueError, match="not newer"):
        belt.update(100.1, 5.0, V, True)
    with pytest.raises(ValueError, match="finite"):
        belt.update(101.0, math.nan, V, True)
    assert belt.travel(100.3) == before
    assert belt.rejected == 2


# ---- tracking --------------------------------------------------------------------------


def det(id_: str, t: float, x: float, y: float = 0.05, belt_pos: float = math.nan, **kw):
    return Detection(id_, kw.get("cls", "box"), t, (x, y, -0.70), kw.get("yaw", 0.3), belt_pos)


def test_tracks_merge_by_id_and_by_belt_position_and_keep_the_freshest() -> None:
    belt = running_belt()
    tr = Tracker(belt)
    # the same object 3 frames apart: it moved with the belt
    a, new_a = tr.update(det("a", 100.10, -0.70, belt_pos=0.05))
    b, new_b = tr.update(det("a", 100.20, -0.65 + 0.001, belt_pos=0.10))
    assert new_a
    assert not new_b
    assert a is b
    assert a.frames == 2
    assert a.detection.stamp == 100.20  # the freshest
    # a new id at the same belt position (the tracker changed its id): the same track
    c, new_c = tr.update(det("a2", 100.25, -0.625, belt_pos=0.125))
    assert c is a
    assert not new_c
    assert "a2" in a.aliases
    # no id, same place: merged; 30 mm away: another object
    d, new_d = tr.update(det("", 100.25, -0.625 + 0.005, belt_pos=0.125))
    e, new_e = tr.update(det("", 100.25, -0.625 + 0.030, belt_pos=0.125))
    assert d is a
    assert not new_d
    assert new_e
    assert e is not a
    # prediction: detected position + belt travel since capture, averaged over the 4
    # detections merged (belt frame: x - travel at capture)
    r = np.mean([-0.70 - 0.05, -0.649 - 0.10, -0.625 - 0.125, -0.62 - 0.125])
    p = a.position(belt, 100.45)
    assert p[0] == pytest.approx(r + V * 0.45, abs=1e-9)
    # a finished object's id is not a new object
    tr.remove(a.id)
    again, new_again = tr.update(det("a2", 100.28, -0.61, belt_pos=0.14))
    assert again is None
    assert not new_again


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("position", (math.nan, 0.0, -0.7), "position.x"),
        ("yaw", math.inf, "yaw"),
        ("confidence", 1.5, "confidence"),
        ("stamp", 200.0, "future"),
        ("stamp", 10.0, "old"),
    ],
)
def test_bad_detections_are_refused_naming_the_field(field: str, value, words: str) -> None:
    d = det("x", 100.0, -0.7)
    d = Detection(**{**{f: getattr(d, f) for f in d.__slots__}, field: value})
    with pytest.raises(InvalidDetectionError, match=words):
        d.validate(now=100.1)


# ---- interception ----------------------------------------------------------------------


@pytest.mark.parametrize("law", [Law.ADAPTIVE, Law.TIME_OPTIMAL])
@pytest.mark.parametrize("t_ready", [100.3, 100.7])
def test_the_cycle_meets_the_object_and_tracks_it_through_the_dwell(dyn, law, t_ready) -> None:
    belt = running_belt()
    track, _ = Tracker(belt).update(det("a", 100.25, -0.60, belt_pos=0.125, yaw=0.3))
    cfg = CycleConfig(options=MoveOptions(law=law, rise=0.02, corner=0.025))
    cp = CyclePlanner(dyn.config, cfg, dyn)
    plan = cp.plan(track, belt, belt.check(100.29), t_ready)
    assert plan.t_start >= t_ready - 1e-9  # never before the robot is free
    assert plan.t_start <= t_ready + cfg.idle_tolerance + 1e-9 or plan.t_pick <= (
        cp.window_times(track, belt, V)[0] + 1e-9
    )  # waits only for the object to enter the window
    # sampled finely (0.1 ms) through the dwell: the tool is on the object, at its velocity
    t = np.linspace(plan.t_pick, plan.t_pick + cfg.dwell, 301)
    c = plan.trajectory.cartesian(t - plan.t_start)
    obj = np.array([track.position(belt, ti) for ti in t])
    assert np.abs(c.X[:, :3] - obj).max() < 2e-5
    # velocity by finite differences of the sampled positions, not the planner's own Xd
    vel = np.diff(c.X[:, :3], axis=0) / np.diff(t)[:, None]
    assert np.abs(vel - [V, 0.0, 0.0]).max() < 1e-3
    # the approach arrives with the belt's velocity: no step at the junctions
    assert plan.trajectory.junction_gaps().max() < 1e-6
    # starts and ends at rest at the place station
    s = plan.samples
    assert np.abs(s.X[0, :3] - cfg.place[:3]).max() < 1e-6
    assert np.abs(s.X[-1, :3] - cfg.place[:3]).max() < 2e-5
    assert np.abs(s.qd[[0, -1]]).max() < 1e-6
    # the grasp yaw equals the object's modulo the box's 90°, and vacuum switches at the grasp
    assert math.remainder(plan.grasp_yaw - 0.3, math.pi / 2) == pytest.approx(0.0, abs=1e-9)
    on, off = plan.outputs
    assert on[1:] == ("vacuum", True)
    assert plan.t_start + on[0] == pytest.approx(plan.t_pick + cfg.grasp_delay)
    assert off[1:] == ("vacuum", False)
    assert plan.t_start + off[0] == pytest.approx(plan.t_release)
    # the joint speeds sent are those of the joint positions: central differences (10 µs)
    # of the resolved q around every 5th sample, pieces' junctions included
    h = 1e-5
    tk = np.clip(s.t[::5], h, plan.duration - h)
    qp = plan.trajectory.sample_at(tk + h).q
    qm = plan.trajectory.sample_at(tk - h).q
    qd = plan.trajectory.sample_at(tk).qd
    assert np.abs((qp - qm) / (2 * h) - qd).max() < 1e-3 * max(1.0, np.abs(qd).max())


def test_an_object_past_the_window_is_late_with_the_reason(dyn) -> None:
    belt = running_belt()
    track, _ = Tracker(belt).update(det("a", 100.25, 0.30, belt_pos=0.125))
    cp = CyclePlanner(dyn.config, CycleConfig(), dyn)
    with pytest.raises(InterceptionError, match="pick window") as e:
        cp.plan(track, belt, V, 100.3)
    assert e.value.code is InterceptCode.LATE
    # timed, as a plan is (the scheduler's planning estimate counts refusals)
    assert 0.0 < e.value.planning_time < 1.0
    assert 0.0 <= e.value.planning_cpu < 1.0


def test_the_grasp_yaw_takes_the_smallest_plate_turn_modulo_symmetry(dyn) -> None:
    belt = running_belt()
    cp = CyclePlanner(dyn.config, CycleConfig(), dyn)
    for yaw in np.linspace(-math.pi, math.pi, 37):
        box, _ = Tracker(belt).update(det("b", 100.2, -0.6, yaw=float(yaw), cls="box"))
        g = cp.grasp_yaw(box, 0.0)
        assert abs(g) <= math.pi / 4 + 1e-9  # a box is never turned more than 45°
        assert math.remainder(g - yaw, math.pi / 2) == pytest.approx(0.0, abs=1e-9)
        odd, _ = Tracker(belt).update(det("c", 100.2, -0.6, yaw=float(yaw), cls="unknown"))
        assert math.remainder(cp.grasp_yaw(odd, 0.0) - yaw, 2 * math.pi) == pytest.approx(
            0.0, abs=1e-9
        )


def test_a_belt_that_starts_is_predicted_with_its_new_speed_at_once() -> None:
    """The encoder's own velocity is used when it reports one: the least-squares slope over
    the window lags a start by half the window (the first object of a run was missed by
    30 mm); without a reported velocity the slope is the estimate."""
    belt = BeltEstimator()
    for k in range(20):  # stopped
        belt.update(100.0 + 0.01 * k, 0.0, 0.0, True)
    for k in range(1, 6):  # started at 100.19 s, 50 ms of samples
        belt.update(100.19 + 0.01 * k, V * 0.01 * k, V, True)
    assert belt.velocity()[0] == pytest.approx(V)
    assert belt.travel(101.24) == pytest.approx(V * 1.05, abs=1e-9)
    blind = BeltEstimator()
    for k in range(30):
        blind.update(100.0 + 0.01 * k, V * 0.01 * k, math.nan, True)
    assert blind.velocity()[0] == pytest.approx(V, abs=1e-9)


# ---- re-targeting ----------------------------------------------------------------------


@pytest.mark.parametrize("running", [False, True])
def test_a_retarget_meets_the_fresher_prediction_on_the_same_schedule(dyn, running) -> None:
    """A fresher detection 1.5 mm off the planned object: the re-targeted cycle is the same
    motion until the blend starts, then meets the new prediction through the whole dwell,
    starts, picks and ends at the same times, at rest at the place station."""
    belt = running_belt()
    tracker = Tracker(belt)
    track, _ = tracker.update(det("a", 100.25, -0.60, belt_pos=0.125, yaw=0.3))
    cp = CyclePlanner(dyn.config, CycleConfig(), dyn)
    plan = cp.plan(track, belt, belt.check(100.29), 100.5)
    # 20 frames later the tracker reports it 4.5 mm further along and 1.5 mm across: the mean
    # of 21 detections moves by about 4.3 / 1.4 mm
    for k in range(1, 21):
        t = 100.25 + 0.01 * k
        tracker.update(
            det(
                "a",
                t,
                -0.60 + V * 0.01 * k + 4.5e-3,
                y=0.05 + 1.5e-3,
                belt_pos=0.125 + V * 0.01 * k,
                yaw=0.3,
            )
        )
    predicted = track.position(belt, plan.t_pick)
    shift = np.linalg.norm(predicted - plan.pick_position)
    assert 2e-3 < shift < 5e-3
    blend_from = plan.t_start + (0.05 if running else 0.0)
    new = cp.retarget(plan, track, belt, blend_from)
    assert (new.t_start, new.t_pick, new.duration) == (plan.t_start, plan.t_pick, plan.duration)
    assert new.samples.t.size == plan.samples.t.size
    # the same motion before the blend (what the driver already runs)
    before = plan.samples.t <= max(blend_from - plan.t_start, 0.0) + 1e-9
    assert before.sum() == (51 if running else 1)
    assert np.abs(new.samples.q[before] - plan.samples.q[before]).max() < 1e-12
    # on the new prediction through the dwell (0.1 ms steps)
    t = np.linspace(plan.t_pick, plan.t_pick + cp.config.dwell, 301)
    c = new.trajectory.cartesian(t - new.t_start)
    obj = np.array([track.position(belt, ti) for ti in t])
    assert np.abs(c.X[:, :3] - obj).max() < 2e-5
    assert np.linalg.norm(new.pick_position - predicted) < 1e-9
    # continuous pieces, at rest at the place station at the end, joint speeds that are the
    # derivative of the joint positions (central differences)
    assert new.trajectory.junction_gaps().max() < 1e-6
    assert np.abs(new.samples.X[-1, :3] - cp.place[:3]).max() < 2e-5
    assert np.abs(new.samples.qd[-1]).max() < 1e-6
    h = 1e-5
    tk = np.clip(new.samples.t[::5], h, new.duration - h)
    qp = new.trajectory.sample_at(tk + h).q
    qm = new.trajectory.sample_at(tk - h).q
    qd = new.trajectory.sample_at(tk).qd
    assert np.abs((qp - qm) / (2 * h) - qd).max() < 1e-3 * max(1.0, np.abs(qd).max())


def test_a_retarget_too_close_to_the_grasp_is_refused(dyn) -> None:
    belt = running_belt()
    track, _ = Tracker(belt).update(det("a", 100.25, -0.60, belt_pos=0.125))
    cp = CyclePlanner(dyn.config, CycleConfig(), dyn)
    plan = cp.plan(track, belt, belt.check(100.29), 100.5)
    with pytest.raises(InterceptionError, match="too close") as e:
        cp.retarget(plan, track, belt, plan.t_pick - 0.03)
    assert e.value.code is InterceptCode.LATE


def test_the_drifting_estimate_predicts_the_planned_moves_so_the_first_approach_holds(
    dyn, monkeypatch
) -> None:
    """``drifting_estimate`` is within 1 ms of the approach and depart plan_trajectory makes
    (the rest-to-rest table alone missed by up to 8 ms), so the pick time's first approach
    plan is kept: each cycle costs two time-optimal solves, not three."""
    from par4_planner.motion import cycle as cycle_mod

    cfg = CycleConfig(
        options=MoveOptions(law=Law.TIME_OPTIMAL, rise=0.02, corner=0.025, topp_step=4e-3)
    )
    robot = dyn.config.with_payload(0.1)
    d = Dynamics(robot)
    cp = CyclePlanner(robot, cfg, d)
    vel = np.array([V, 0.0, 0.0])
    rng = np.random.default_rng(3)
    for _ in range(8):
        p = np.array([rng.uniform(-0.4, 0.3), rng.uniform(-0.12, 0.12), -0.70])
        a = cp._move(cp.place, np.r_[p, 0.0], cfg.options, end_velocity=vel)
        dep = cp._move(np.r_[p, 0.0], cp.place, cfg.options, start_velocity=vel, payload=cp.loaded)
        assert cp.drifting_estimate(p, vel, arrive=True) == pytest.approx(a.duration, abs=1e-3)
        assert cp.drifting_estimate(p, vel, arrive=False) == pytest.approx(dep.duration, abs=1e-3)
    belt = running_belt()
    solves = []
    real = cycle_mod.time_optimal_law

    def counted(*args, **kw):
        solves[-1] += 1
        return real(*args, **kw)

    monkeypatch.setattr(cycle_mod, "time_optimal_law", counted)
    for i in range(12):
        x, y = rng.uniform(-0.72, -0.55), rng.uniform(-0.12, 0.12)
        track, _ = Tracker(belt).update(det(f"o{i}", 100.25, x, y, belt_pos=0.125))
        solves.append(0)
        plan = cp.plan(track, belt, V, 100.3 + rng.uniform(0.0, 0.3))
        assert plan.iterations == 1
    assert solves == [2] * 12
