"""The simulated world without ROS: arrivals, belt and encoder, camera, grasp physics, verdicts.

Every property is asserted against the world's own truth (``World.objects``) or against exact
values that follow from the configuration (arrival instants, pass times), with fixed seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from par4_driver.errors import ConfigError
from par4_driver.model.config import load_robot_config
from par4_driver.model.kinematics import Kinematics
from par4_planner.conveyor.world import (
    Belt,
    Frame,
    ObjectState,
    Outcome,
    RequestTracker,
    World,
    WorldConfig,
    arrival_schedule,
    wrap_angle,
    yaw_error,
)

EXACT = {"position_noise": 0.0, "yaw_noise": 0.0}
PLACE_POSE = np.array([0.0, 0.30, -0.65, 0.0])


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics(load_robot_config())


def make_world(kin: Kinematics, **overrides: object) -> World:
    return World(WorldConfig(**overrides), kin, start=0.0)  # type: ignore[arg-type]


def run(world: World, until: float, step: float = 0.005) -> tuple[list[Frame], list]:
    """Advance in ticks of ``step`` like the node does; collect frames and verdicts."""
    frames, verdicts = [], []
    n = round((until - world.now) / step)
    for k in range(1, n + 1):
        up = world.advance(round(world.now + step, 9) if k < n else until)
        frames += up.frames
        verdicts += up.verdicts
    return frames, verdicts


def truth(world: World, oid: str, t: float) -> ObjectState:
    states = {s.id: s for s in world.objects(t)}
    assert oid in states, f"{oid} not in the world at {t}: {sorted(states)}"
    return states[oid]


def feed_tracking(
    world: World,
    kin: Kinematics,
    oid: str,
    t0: float,
    t1: float,
    *,
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    yaw_offset: float = 0.0,
    still: bool = False,
    dt: float = 0.004,
) -> None:
    """Joint states of a tool that follows object ``oid`` from t0 to t1 (IGM of the pose, joint
    speeds from the pose speed); ``still``: the tool holds the object's position at the middle."""
    mid = 0.5 * (t0 + t1)
    for t in np.arange(t0, t1 + 1e-9, dt):
        s = truth(world, oid, mid if still else float(t))
        yaw = wrap_angle(math.remainder(s.yaw, 0.5 * math.pi) + yaw_offset)  # 90 deg symmetry
        X = np.array([*(s.position + np.asarray(offset)), float(kin.plate_angle(yaw))])
        Xd = np.zeros(4) if still else np.array([*s.velocity, 0.0])
        q = kin.joints_from_pose(X)
        assert world.add_joint_state(float(t), q, kin.joint_velocity(X, q, Xd))


def feed_still(world: World, kin: Kinematics, X: np.ndarray, t0: float, t1: float) -> None:
    q = kin.joints_from_pose(X)
    for t in np.arange(t0, t1 + 1e-9, 0.004):
        assert world.add_joint_state(float(t), q, np.zeros(4))


def first_in_reach(world: World, t: float) -> str:
    """The id of the object nearest x = -0.3 at t (well inside the workspace)."""
    states = [s for s in world.objects(t) if not s.attached]
    return min(states, key=lambda s: abs(s.position[0] + 0.3)).id


# ---- arrivals -----------------------------------------------------------------------------------


def test_regular_arrivals_appear_evenly_and_pass_at_the_world_end(kin: Kinematics) -> None:
    world = make_world(kin, **EXACT)
    _, verdicts = run(world, 10.0)
    assert world.stats.arrived == 21  # 120 ppm: one every 0.5 s from t = 0 to t = 10 inclusive
    passed = [v for v in verdicts if v.outcome is Outcome.PASSED]
    # 1.45 m from appear_at to world_end at 0.5 m/s: object k passes at 0.5 k + 2.9 s
    assert len(passed) == 15
    np.testing.assert_allclose([v.time for v in passed], 0.5 * np.arange(15) + 2.9, atol=1e-9)
    assert [v.object_id for v in passed] == [f"obj{k + 1}" for k in range(15)]
    assert all("unpicked" in v.reason for v in passed)
    assert all(math.isnan(v.interception_error) for v in passed)


@pytest.mark.parametrize("min_gap", [0.0, 0.06])
def test_poisson_arrivals_have_the_rate_and_the_spread_of_a_poisson_process(
    kin: Kinematics, min_gap: float
) -> None:
    """Mean rate as configured; gaps exponential (coefficient of variation 1) beyond the
    feeder's dead time ``min_gap``, never shorter than it (CV (T − min_gap) / T)."""
    counts, cvs, firsts, shortest = [], [], [], []
    for seed in (1, 2):
        world = make_world(kin, seed=seed, arrival="poisson", min_gap=min_gap, **EXACT)
        _, verdicts = run(world, 300.0, step=0.1)
        counts.append(world.stats.arrived)
        # constant belt speed: the pass instants are the arrival instants shifted by 2.9 s
        times = [v.time for v in verdicts if v.outcome is Outcome.PASSED]
        firsts.append(times[:5])
        gaps = np.diff(times)
        cvs.append(float(np.std(gaps) / np.mean(gaps)))
        shortest.append(float(gaps.min()))
    for n in counts:  # 600 expected in 300 s; 4 sigma = 98
        assert abs(n - 600) < 98, counts
    assert firsts[0] != firsts[1]  # the seed matters
    cv = (0.5 - min_gap) / 0.5  # 120 /min: mean gap 0.5 s
    for got in cvs:  # ~600 gaps: the CV's standard error is ~0.04
        assert abs(got - cv) < 0.15, (cvs, cv)
    assert min(shortest) >= min_gap - 1e-9, shortest
    again = make_world(kin, seed=1, arrival="poisson", min_gap=min_gap, **EXACT)
    _, verdicts = run(again, 300.0, step=0.1)
    assert again.stats.arrived == counts[0]
    assert [v.time for v in verdicts[:5]] == firsts[0]


def test_arrival_schedule_is_the_worlds_own_draws(kin: Kinematics) -> None:
    """``arrival_schedule`` (the conveyor bench's clairvoyant bound plans on it) gives the
    objects a world with the same configuration puts on the belt: instants, lateral
    positions and yaws."""
    world = make_world(kin, seed=3, arrival="poisson", arrival_rate=90.0, **EXACT)
    sched = arrival_schedule(world.config, 80)  # more than arrive in 25 s
    _, verdicts = run(world, 25.0, step=0.05)
    # constant belt speed: each passes (world_end − appear_at) / v = 2.9 s after arriving
    passed = [v.time for v in verdicts if v.outcome is Outcome.PASSED]
    assert len(passed) >= 20
    assert np.allclose(passed, [a[0] + 2.9 for a in sched[: len(passed)]], atol=0.051)
    on_belt = sorted((float(s.position[1]), s.yaw) for s in world.objects(25.0))
    due = sorted((lat, yaw) for ft, lat, yaw in sched if 25.0 - 2.9 < ft <= 25.0)
    assert len(on_belt) == len(due) > 0
    assert np.allclose(on_belt, due, atol=1e-12)


def test_max_objects_and_duration_stop_the_arrivals(kin: Kinematics) -> None:
    world = make_world(kin, max_objects=3)
    run(world, 5.0)
    assert world.stats.arrived == 3
    world = make_world(kin, duration=2.0)
    run(world, 5.0)
    assert world.stats.arrived == 4  # t = 0, 0.5, 1.0, 1.5


def test_a_stopped_belt_stops_objects_the_encoder_and_the_feeder(kin: Kinematics) -> None:
    world = make_world(kin, **EXACT)
    run(world, 1.2)
    before = {s.id: s.position.copy() for s in world.objects(1.2)}
    world.set_belt_speed(1.2, 0.0)
    _frames, _ = run(world, 4.0)
    assert world.stats.arrived == 3  # 0, 0.5, 1.0: none while stopped
    assert not world.belt.encoder(3.0).running
    assert world.belt.encoder(3.0).position == pytest.approx(0.6)
    for s in world.objects(4.0):
        np.testing.assert_allclose(s.position, before[s.id], atol=1e-12)
        assert np.all(s.velocity == 0.0)
    world.set_belt_speed(4.0, -0.5)  # backwards: objects go upstream, still no arrivals
    run(world, 4.4)
    assert world.stats.arrived == 3
    for s in world.objects(4.4):
        assert s.position[0] == pytest.approx(before[s.id][0] - 0.2)
    world.set_belt_speed(4.4, 0.5)
    run(world, 4.65)
    assert world.stats.arrived == 3
    run(world, 4.75)  # the feeder clock (1.2 s at the stop) reaches 1.5 s at 4.7 s: the 4th
    assert world.stats.arrived == 4


# ---- belt, encoder, camera ----------------------------------------------------------------------


def test_encoder_quantises_and_rolls_over(kin: Kinematics) -> None:
    belt = Belt(0.0, 0.5, resolution=1e-4, rollover=0.25)
    t = np.linspace(0.0, 3.0, 3001)
    pos = np.array([belt.encoder(float(x)).position for x in t])
    assert pos.min() >= 0.0
    assert pos.max() < 0.25
    np.testing.assert_allclose(pos / 1e-4, np.round(pos / 1e-4), atol=1e-6)  # whole counts
    steps = np.diff(pos)
    assert np.sum(steps < -0.2) == 6  # 1.5 m of travel: 6 wraps (the last one at t = 3 s)
    unwrapped = pos[0] + np.concatenate(
        [[0.0], np.cumsum(np.where(steps < -0.2, steps + 0.25, steps))]
    )
    np.testing.assert_allclose(unwrapped, 0.5 * t, atol=1.01e-4)
    belt.set_speed(3.0, -0.5)  # backwards: wraps downwards, never negative
    back = [belt.encoder(3.0 + x).position for x in np.linspace(0.0, 1.0, 101)]
    assert min(back) >= 0.0
    assert max(back) < 0.25
    assert belt.encoder(3.5).velocity == -0.5
    assert belt.encoder(3.5).running
    belt.set_speed(4.0, 0.0)
    assert not belt.encoder(4.5).running


def test_detections_plus_belt_travel_since_capture_give_the_true_position(
    kin: Kinematics,
) -> None:
    """Latency compensation: p_det + d (s(t) − s_capture) = p_true(t) within the noise, with the
    encoder's wrapped, quantised positions as a planner sees them."""
    world = make_world(kin, encoder_resolution=1e-6, encoder_rollover=0.4)
    res = []
    for k in range(1, 1001):  # 5 s in the node's ticks; the truth is read as each frame comes
        for frame in world.advance(k * 0.005).frames:
            assert frame.publish_time - frame.capture_time == pytest.approx(0.030)
            n = frame.capture_time * 30.0
            assert n == pytest.approx(round(n), abs=1e-6)  # the 30 Hz grid from the start
            later = frame.capture_time + 0.3  # the object is in reach by then
            # travel since capture from the wrapped encoder (0.15 m < the 0.4 m rollover)
            travel = (world.belt.encoder(later).position - frame.belt_position) % 0.4
            for det in frame.detections:
                s = truth(world, det.true_id, later)
                res.append(det.position + travel * np.array([1.0, 0.0, 0.0]) - s.position)
                assert abs(wrap_angle(det.yaw - s.yaw)) < math.radians(2.5)  # 5 sigma
    res = np.array(res)
    assert len(res) > 120
    std = res[:, :2].std(axis=0)
    assert np.all((std > 0.4e-3) & (std < 0.6e-3)), std
    assert np.all(np.abs(res[:, :2].mean(axis=0)) < 0.15e-3)
    assert np.max(np.abs(res[:, :2])) < 2.5e-3  # 5 sigma
    assert np.all(np.abs(res[:, 2]) < 1e-12)  # no noise on z


def test_the_camera_sees_exactly_the_objects_in_its_field_of_view(kin: Kinematics) -> None:
    world = make_world(kin, **EXACT)
    frames: list[Frame] = []
    seen_counts: dict[str, int] = {}
    for k in range(1, 601):  # 3 s in the node's 5 ms ticks; each frame checked as it comes
        now = k * 0.005
        for frame in world.advance(now).frames:
            # due at capture + latency, and handed out at the first tick from then on
            assert frame.publish_time - 1e-12 <= now < frame.publish_time + 0.005
            frames.append(frame)
            t = frame.capture_time
            expected = sorted(
                s.id
                for s in world.objects(t)
                if not s.attached and -0.80 <= s.position[0] <= -0.55
            )
            assert sorted(d.id for d in frame.detections) == expected, t
            for d in frame.detections:
                assert d.position[0] == pytest.approx(truth(world, d.id, t).position[0], abs=1e-12)
                assert math.isnan(d.velocity[0])
                assert d.class_name == "box"
                seen_counts[d.id] = seen_counts.get(d.id, 0) + 1
    assert len(frames) == 90  # captures 0 .. 89/30 s (89/30 + 0.03 <= 3.0 s)
    # 0.25 m of field at 0.5 m/s: 0.5 s, 15 or 16 frames (both ends lie on the frame grid)
    assert {seen_counts[f"obj{k}"] for k in range(1, 6)} <= {15, 16}


def test_same_seed_same_world_however_finely_it_is_advanced(kin: Kinematics) -> None:
    cfg = {"missed_frame_probability": 0.2, "id_change_probability": 0.1, "arrival": "poisson"}
    a, b = make_world(kin, **cfg), make_world(kin, **cfg)
    fa, va = run(a, 6.0, step=0.005)
    fb, vb = run(b, 6.0, step=0.25)
    assert [f.capture_time for f in fa] == [f.capture_time for f in fb]
    for x, y in zip(fa, fb, strict=True):
        assert [d.id for d in x.detections] == [d.id for d in y.detections]
        for dx, dy in zip(x.detections, y.detections, strict=True):
            np.testing.assert_array_equal(dx.position, dy.position)
            assert dx.yaw == dy.yaw
    assert [(v.object_id, v.time) for v in va] == [(v.object_id, v.time) for v in vb]
    c = make_world(kin, seed=7, **cfg)
    fc, _ = run(c, 6.0)
    assert [f.capture_time for f in fc] != [f.capture_time for f in fa]


def test_missed_frames_and_id_changes(kin: Kinematics) -> None:
    world = make_world(kin, missed_frame_probability=0.3, id_change_probability=0.2, **EXACT)
    frames, verdicts = run(world, 10.0)
    assert world.stats.missed_frames + len(frames) == 300
    assert 0.2 < world.stats.missed_frames / 300 < 0.4
    ids_by_truth: dict[str, set[str]] = {}
    for f in frames:
        for d in f.detections:
            ids_by_truth.setdefault(d.true_id, set()).add(d.id)
    assert any(len(ids) > 1 for ids in ids_by_truth.values())  # ids changed ...
    for true_id, ids in ids_by_truth.items():
        assert true_id in ids  # ... the world's id is the first one reported
    every = [i for ids in ids_by_truth.values() for i in ids]
    assert len(every) == len(set(every))  # a tracker id never names two objects
    assert {v.object_id for v in verdicts} <= set(ids_by_truth)


# ---- grasp physics ------------------------------------------------------------------------------


def grasp_scene(kin: Kinematics, **overrides: object) -> tuple[World, str]:
    world = make_world(kin, **{**EXACT, **overrides})
    run(world, 1.0)
    return world, first_in_reach(world, 1.1)


def place(world: World, kin: Kinematics, t0: float, X: np.ndarray = PLACE_POSE) -> list:
    """Carry to X (a jump in the joint states: the world judges the release, not the path)."""
    feed_still(world, kin, X, t0, t0 + 0.1)
    world.vacuum(t0 + 0.05, False)
    return run(world, t0 + 0.15)[1]


def test_a_grasp_within_tolerance_carries_the_object_to_the_place_station(
    kin: Kinematics,
) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.2)
    world.vacuum(1.1013, True)  # between two joint samples
    _frames, verdicts = run(world, 1.2)
    assert verdicts == []
    held = truth(world, oid, 1.15)
    assert held.attached
    tool = world.tool_state(1.15)
    assert tool is not None
    np.testing.assert_allclose(held.position, tool.position, atol=1e-6)  # moves with the tool
    verdicts = place(world, kin, 1.3)
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.PLACED)]
    v = verdicts[0]
    assert v.interception_error < 1e-5  # the Hermite interpolation of 4 ms joint samples
    assert v.velocity_error < 1e-4
    assert v.yaw_error < 1e-6
    assert v.grasp_time == 1.1013
    assert v.time == pytest.approx(1.35)
    np.testing.assert_allclose(v.release_position, PLACE_POSE[:3], atol=1e-9)
    assert world.stats.placed == 1
    assert oid not in world.object_ids()
    later, _ = run(world, 4.0)
    assert oid not in {d.true_id for f in later for d in f.detections}


def test_a_grasp_after_a_decelerating_approach_is_judged_on_the_samples_after_it(
    kin: Kinematics,
) -> None:
    """The tool comes down decelerating at 150 m/s² (the planner's a_max) and tracks the
    object from t_c on; the vacuum closes 5 ms later and the joint stream has a 28 ms gap
    around it (a loaded machine; the stack tests interpolate gaps up to 50 ms). Interpolated
    across the gap, the tool seemed more than the 0.05 m/s tolerance off the object (a false
    failed grasp); judged on the first sample after the switch, it is on it."""
    world, oid = grasp_scene(kin, max_joint_gap=0.05)
    t_c, a = 1.1, 150.0

    def sample(t: float) -> None:
        s = truth(world, oid, t)
        yaw = wrap_angle(math.remainder(s.yaw, 0.5 * math.pi))
        lag = max(t_c - t, 0.0)  # above the object, coming down, until t_c
        up, down = np.array([0.0, 0.0, 0.5 * a * lag**2]), np.array([0.0, 0.0, -a * lag])
        X = np.array([*(s.position + up), float(kin.plate_angle(yaw))])
        Xd = np.array([*(s.velocity + down), 0.0])
        q = kin.joints_from_pose(X)
        assert world.add_joint_state(t, q, kin.joint_velocity(X, q, Xd))

    for t in [*np.arange(1.07, t_c - 0.019 + 1e-9, 0.004), *np.arange(t_c + 0.009, 1.2, 0.004)]:
        sample(float(t))
    world.vacuum(t_c + 0.005, True)
    _frames, verdicts = run(world, 1.2)
    assert verdicts == []
    assert truth(world, oid, 1.15).attached
    verdicts = place(world, kin, 1.3)
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.PLACED)]
    assert verdicts[0].velocity_error < 1e-4
    assert verdicts[0].interception_error < 1e-5
    assert verdicts[0].grasp_time == t_c + 0.005
    # the interpolation across the gap, what the grasp was judged on before
    tool = world.tool_state(t_c + 0.005)
    assert tool is not None
    dv = float(np.linalg.norm(tool.velocity - [0.5, 0.0, 0.0]))  # the belt's velocity
    assert dv > world.config.grasp_velocity_tolerance, dv


def test_a_grasp_10_mm_off_fails_and_the_object_stays_on_the_belt(kin: Kinematics) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.2, offset=(0.0, 0.010, 0.0))
    world.vacuum(1.1, True)
    _, verdicts = run(world, 1.2)
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.FAILED_GRASP)]
    v = verdicts[0]
    assert v.interception_error == pytest.approx(0.010, abs=1e-5)
    assert "position error 10.00 mm > 5.00 mm" in v.reason
    assert not truth(world, oid, 1.2).attached
    assert place(world, kin, 1.3) == []  # nothing was carried
    _, verdicts = run(world, 5.0)
    passed = [v for v in verdicts if v.object_id == oid]
    assert [v.outcome for v in passed] == [Outcome.PASSED]
    assert "after 1 failed grasp(s)" in passed[0].reason


def test_a_failed_grasp_can_be_followed_by_a_good_one(kin: Kinematics) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.1, offset=(0.0, 0.0, 0.008))  # 8 mm above it
    world.vacuum(1.05, True)
    world.vacuum(1.07, False)
    feed_tracking(world, kin, oid, 1.104, 1.3)
    world.vacuum(1.2, True)
    _, verdicts = run(world, 1.3)
    assert [v.outcome for v in verdicts] == [Outcome.FAILED_GRASP]
    assert verdicts[0].interception_error == pytest.approx(0.008, abs=1e-5)
    verdicts = place(world, kin, 1.4)
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.PLACED)]


@pytest.mark.parametrize(
    ("yaw_offset_deg", "grasped"),
    [(90.0, True), (-87.0, True), (4.0, True), (-6.0, False), (45.0, False), (180.0, True)],
)
def test_the_grasp_yaw_counts_modulo_the_class_symmetry(
    kin: Kinematics, yaw_offset_deg: float, grasped: bool
) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.2, yaw_offset=math.radians(yaw_offset_deg))
    world.vacuum(1.1, True)
    _, verdicts = run(world, 1.2)
    assert truth(world, oid, 1.15).attached is grasped
    if grasped:
        assert verdicts == []
    else:
        assert [v.outcome for v in verdicts] == [Outcome.FAILED_GRASP]
        err = math.degrees(verdicts[0].yaw_error)
        assert err == pytest.approx(abs(math.remainder(yaw_offset_deg, 90.0)), abs=1e-6)
        assert f"yaw error {err:.2f} deg > 5.00 deg (modulo 90 deg)" in verdicts[0].reason
        assert verdicts[0].interception_error < 1e-5


def test_yaw_error_helper() -> None:
    q = 0.5 * math.pi
    assert yaw_error(math.radians(91.0), 0.0, q) == pytest.approx(math.radians(1.0))
    assert yaw_error(math.radians(-179.0), math.radians(179.0), 2 * math.pi) == pytest.approx(
        math.radians(2.0)
    )
    assert yaw_error(math.radians(45.0), 0.0, q) == pytest.approx(math.radians(45.0))
    assert wrap_angle(-math.pi) == math.pi


def test_a_tool_that_does_not_move_with_the_belt_fails_the_grasp(kin: Kinematics) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.2, still=True)  # on it at t = 1.1, but at rest
    world.vacuum(1.1, True)
    _, verdicts = run(world, 1.2)
    assert [v.outcome for v in verdicts] == [Outcome.FAILED_GRASP]
    assert verdicts[0].velocity_error == pytest.approx(0.5, abs=1e-6)
    assert verdicts[0].interception_error < 1e-9
    assert "velocity error 0.500 m/s > 0.050 m/s" in verdicts[0].reason


def test_a_release_away_from_the_place_station_drops_the_object(kin: Kinematics) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.2)
    world.vacuum(1.1, True)
    run(world, 1.2)
    verdicts = place(world, kin, 1.3, np.array([0.0, 0.30, -0.675, 0.0]))  # 25 mm low
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.DROPPED)]
    assert "released 25.0 mm from the place station" in verdicts[0].reason
    assert verdicts[0].interception_error < 1e-5  # the grasp itself was good
    assert world.stats.dropped == 1
    assert world.stats.placed == 0


def test_a_vacuum_switch_waits_for_the_joint_state_that_covers_it(kin: Kinematics) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.096)
    world.vacuum(1.1, True)  # the joint states of that instant have not arrived yet
    frames, _ = run(world, 1.19)
    assert not truth(world, oid, 1.12).attached  # not judged yet ...
    # ... and the camera holds back the frames captured after the switch (34/30 s, due at 1.163)
    assert [f.capture_time * 30 for f in frames] == pytest.approx([30, 31, 32, 33])
    feed_tracking(world, kin, oid, 1.1, 1.25)
    frames, _ = run(world, 1.25)
    assert truth(world, oid, 1.18).attached
    assert [f.capture_time * 30 for f in frames] == pytest.approx([34, 35, 36])


def test_without_newer_joint_states_a_switch_is_extrapolated_after_grasp_wait(
    kin: Kinematics,
) -> None:
    world, oid = grasp_scene(kin)
    feed_tracking(world, kin, oid, 1.0, 1.096)
    world.vacuum(1.1, True)  # 4 ms after the newest sample
    run(world, 1.19)
    assert not truth(world, oid, 1.15).attached
    run(world, 1.21)  # grasp_wait = 0.1 s has passed
    verdicts = place(world, kin, 1.3)
    assert [(v.object_id, v.outcome) for v in verdicts] == [(oid, Outcome.PLACED)]
    assert verdicts[0].interception_error < 1e-4  # 4 ms extrapolated at the measured speed


def test_a_vacuum_on_nothing_and_without_joint_states_is_logged_not_judged(
    kin: Kinematics,
) -> None:
    world, oid = grasp_scene(kin)
    world.vacuum(1.0, True)  # no joint state at all
    up = world.advance(1.2)
    assert up.verdicts == ()
    assert any("not judged: no joint state" in n for n in up.notes)
    world.vacuum(1.21, False)
    feed_still(world, kin, PLACE_POSE, 1.2, 1.3)  # far from the belt
    world.vacuum(1.25, True)
    up = world.advance(1.3)
    assert up.verdicts == ()
    assert any("no object within 30 mm" in n for n in up.notes)
    assert world.stats.unjudged_switches == 1
    assert world.stats.empty_grasps == 1
    # the objects on the belt then pass with the blind switch in their verdict: the judge had
    # no evidence (the one in reach may have been grasped); those that came later do not
    world.vacuum(1.31, False)
    feed_still(world, kin, PLACE_POSE, 1.305, 8.0)
    verdicts = {v.object_id: v for v in run(world, 8.0)[1]}
    assert verdicts[oid].outcome is Outcome.PASSED
    assert "1 vacuum-on switch(es) meanwhile could not be judged" in verdicts[oid].reason
    assert "t = 1.0000 s" in verdicts[oid].reason
    c = world.config
    crossing = (c.world_end - c.appear_at) / world.belt.speed(1.0)  # appear → world's end [s]
    later = [v for v in verdicts.values() if v.time > 1.0 + crossing + 0.01]
    assert later  # objects that appeared after the blind switch
    assert not [v.object_id for v in later if "could not be judged" in v.reason]


def test_the_request_tracker_asks_once_per_tracker_id_after_three_frames(kin: Kinematics) -> None:
    world = make_world(kin, id_change_probability=0.05, **EXACT)
    frames, _ = run(world, 6.0)
    tracker = RequestTracker(3)
    asked: dict[str, int] = {}
    for i, frame in enumerate(frames):
        for det in tracker.observe(frame):
            tracker.sent(det.id)
            asked[det.id] = i
    counts: dict[str, list[int]] = {}
    for i, frame in enumerate(frames):
        for det in frame.detections:
            counts.setdefault(det.id, []).append(i)
    for tid, seen in counts.items():
        if len(seen) >= 3:
            assert asked[tid] == seen[2]  # at its third frame, once
        else:
            assert tid not in asked
    assert len(counts) > len({d.true_id for f in frames for d in f.detections})  # ids changed


# ---- configuration ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"arrival": "burst"}, "arrival = 'burst': must be one of regular, poisson"),
        ({"camera_fov": (-0.5, -0.6)}, "camera_fov = (-0.5, -0.6): need finite u_min < u_max"),
        ({"belt_direction": (0.0, 0.0, 1.0)}, "must be a non-zero horizontal vector"),
        ({"missed_frame_probability": 1.5}, "missed_frame_probability = 1.5: must be a prob"),
        ({"arrival_rate": 0.0}, "arrival_rate = 0.0: must be a finite number > 0"),
        ({"min_gap": 0.5}, "min_gap = 0.5 s: must be below the mean gap 0.5000 s"),
        ({"min_gap": -0.1}, "min_gap = -0.1"),
        ({"grasp_near": 0.001}, "grasp_near = 0.001 m: must be >= grasp_position_tolerance"),
        ({"seed": -1}, "seed = -1: must be an integer >= 0"),
    ],
)
def test_a_bad_configuration_is_refused_naming_the_value(overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        WorldConfig(**overrides)
    assert message in str(info.value)


def test_the_belt_direction_is_normalised_and_sets_the_lateral_axis(kin: Kinematics) -> None:
    cfg = WorldConfig(belt_direction=(0.0, 2.0, 0.0), belt_centre=0.1, **EXACT)
    np.testing.assert_allclose(cfg.direction, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(cfg.lateral, [-1.0, 0.0, 0.0])
    world = World(cfg, kin)
    run(world, 0.5)
    s = world.objects(0.5)[0]
    assert s.position[1] == pytest.approx(-0.85 + 0.25)  # along +y now
    assert abs(s.position[0] + 0.1) <= 0.12 + 1e-12  # about the centre line x = -0.1
    np.testing.assert_allclose(s.velocity, [0.0, 0.5, 0.0])
