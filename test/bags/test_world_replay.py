"""The world's truth and its replay mode without ROS: a world fed the generated world's encoder
readings and truths holds the same objects at the same places and judges them the same way."""

from __future__ import annotations

import math

import numpy as np
import pytest

from par4_driver.errors import ConfigError
from par4_driver.model.config import load_robot_config
from par4_driver.model.kinematics import Kinematics
from par4_planner.conveyor.world import (
    Outcome,
    ReplayBelt,
    Source,
    Truth,
    World,
    WorldConfig,
    wrap_angle,
)

EXACT = {"position_noise": 0.0, "yaw_noise": 0.0}
PLACE_POSE = np.array([0.0, 0.30, -0.65, 0.0])


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics(load_robot_config())


class Pair:
    """A generating world and a replaying one, fed what the first one publishes, tick by tick:
    encoder readings every 10 ms (``conveyor/state``) and each truth as it is emitted."""

    def __init__(self, kin: Kinematics, **overrides: object) -> None:
        cfg = {**EXACT, **overrides}
        self.gen = World(WorldConfig(**cfg), kin)  # type: ignore[arg-type]
        self.rep = World(WorldConfig(**cfg, source=Source.REPLAY), kin)  # type: ignore[arg-type]
        self.truths: list[Truth] = []
        self.verdicts: dict[str, list] = {"gen": [], "rep": []}
        self.ticks = 0

    def run(self, until: float, step: float = 0.005) -> None:
        while self.gen.now < until - 1e-9:
            t = round(self.gen.now + step, 9)
            self.ticks += 1
            up = self.gen.advance(t)
            if self.ticks % 2 == 0:
                r = self.gen.belt.encoder(t)
                assert self.rep.add_belt_state(t, r.position, r.velocity, r.running)
            for truth in up.truths:
                assert self.rep.add_truth(truth) is None
            self.truths += up.truths
            self.verdicts["gen"] += up.verdicts
            self.verdicts["rep"] += self.rep.advance(t).verdicts


def test_replay_belt_interpolates_extrapolates_and_unwraps() -> None:
    belt = ReplayBelt(rollover=1.0)
    for k in range(300):  # 0.5 m/s for 3 s, read every 10 ms, wrapping at 1 m
        t = 0.01 * k
        assert belt.add(t, math.fmod(0.5 * t, 1.0), 0.5, True)
    assert belt.position(1.005) == pytest.approx(0.5025)
    assert belt.position(2.995) == pytest.approx(1.4975)  # unwrapped past the rollover
    assert belt.position(3.1) == pytest.approx(1.55)  # extrapolated after the last reading
    assert belt.position(-0.2) == pytest.approx(-0.1)  # and before the first
    assert belt.speed(1.0) == 0.5
    assert belt.unwrap(0.25, 2.5) == pytest.approx(1.25)
    assert belt.encoder(2.5).position == pytest.approx(0.25)
    assert not belt.add(2.0, 0.0, 0.5, True)  # older than the last: refused
    assert not belt.add(4.0, math.nan, 0.5, True)
    assert belt.rejected == 2
    # a pass is judged on recorded motion only: 1.6 m is reached after the last reading
    assert belt.reaches(1.2, 0.0, 10.0) == pytest.approx(2.4)
    assert belt.reaches(1.6, 0.0, 10.0) is None
    assert ReplayBelt().position(1.0) == 0.0  # nothing read yet: a standing belt


def test_truths_come_with_the_first_frame_and_say_where_each_object_was_put(
    kin: Kinematics,
) -> None:
    pair = Pair(kin, encoder_rollover=0.7, encoder_resolution=1e-5)
    pair.run(6.0)
    c = pair.gen.config
    assert [t.object_id for t in pair.truths] == [f"obj{k}" for k in range(1, 13)]
    for k, truth in enumerate(pair.truths):
        assert truth.stamp == pytest.approx(0.5 * k)  # 120 ppm, the first at the start
        assert truth.position[0] == pytest.approx(c.appear_at)
        assert abs(truth.position[1]) <= c.lateral_spread
        assert truth.position[2] == c.grasp_height
        assert truth.belt_travel == pytest.approx(0.25 * k)
        assert truth.belt_position == pytest.approx(math.fmod(0.25 * k, 0.7), abs=1e-5)
        assert truth.class_name == "box"
        assert truth.symmetry == pytest.approx(0.5 * math.pi)


def test_the_replayed_world_holds_the_objects_where_the_generated_one_does(
    kin: Kinematics,
) -> None:
    pair = Pair(kin, encoder_rollover=0.7)
    pair.run(8.0)
    for t in (2.0, 5.0, 7.99):
        gen = {s.id: s for s in pair.gen.objects(t)}
        rep = {s.id: s for s in pair.rep.objects(t)}
        seen = {k for k in gen if not k.startswith("unseen")}
        assert seen == set(rep), (t, sorted(gen), sorted(rep))
        for oid in seen:
            np.testing.assert_allclose(rep[oid].position, gen[oid].position, atol=1e-9)
            np.testing.assert_allclose(rep[oid].velocity, gen[oid].velocity, atol=1e-12)
            assert rep[oid].yaw == pytest.approx(gen[oid].yaw)
    gen_passed = [(v.object_id, v.time) for v in pair.verdicts["gen"]]
    rep_passed = [(v.object_id, v.time) for v in pair.verdicts["rep"]]
    assert len(gen_passed) == 11  # 1.45 m to the end at 0.5 m/s: at 2.9 s, then every 0.5 s
    assert [o for o, _ in rep_passed] == [o for o, _ in gen_passed]
    for (_, tg), (_, tr) in zip(gen_passed, rep_passed, strict=True):
        assert tr == pytest.approx(tg, abs=1e-9)
    assert all(v.outcome is Outcome.PASSED for v in pair.verdicts["rep"])


def test_a_replayed_grasp_and_place_are_judged_as_the_generated_ones(kin: Kinematics) -> None:
    pair = Pair(kin)
    pair.run(1.0)
    # the object nearest x = -0.3 at 1.1 s, tracked by the tool from 1.0 to 1.2 s
    states = [s for s in pair.gen.objects(1.1) if not s.attached]
    oid = min(states, key=lambda s: abs(s.position[0] + 0.3)).id
    for t in np.arange(1.0, 1.2 + 1e-9, 0.004):
        s = {o.id: o for o in pair.gen.objects(float(t))}[oid]
        yaw = wrap_angle(math.remainder(s.yaw, 0.5 * math.pi) + 0.01)  # 0.57 deg off
        X = np.array([*(s.position + np.array([0.0, 0.001, 0.0])), float(kin.plate_angle(yaw))])
        q = kin.joints_from_pose(X)
        qd = kin.joint_velocity(X, q, np.array([*s.velocity, 0.0]))
        for w in (pair.gen, pair.rep):
            assert w.add_joint_state(float(t), q, qd)
    for w in (pair.gen, pair.rep):
        w.vacuum(1.1013, True)
    pair.run(1.3)
    q_place = kin.joints_from_pose(PLACE_POSE)
    for t in np.arange(1.3, 1.4 + 1e-9, 0.004):
        for w in (pair.gen, pair.rep):
            assert w.add_joint_state(float(t), q_place, np.zeros(4))
    for w in (pair.gen, pair.rep):
        w.vacuum(1.35, False)
    pair.run(1.45)
    gen = [v for v in pair.verdicts["gen"] if v.object_id == oid]
    rep = [v for v in pair.verdicts["rep"] if v.object_id == oid]
    assert [v.outcome for v in gen] == [Outcome.PLACED]
    assert [v.outcome for v in rep] == [Outcome.PLACED]
    assert rep[0].interception_error == pytest.approx(0.001, abs=1e-5)
    assert rep[0].interception_error == pytest.approx(gen[0].interception_error, abs=1e-9)
    assert rep[0].yaw_error == pytest.approx(gen[0].yaw_error, abs=1e-9)
    assert rep[0].time == gen[0].time
    assert pair.rep.stats.placed == 1


def test_replay_mode_refuses_what_it_cannot_take(kin: Kinematics) -> None:
    rep = World(WorldConfig(source="replay"), kin)  # type: ignore[arg-type]
    gen = World(WorldConfig(), kin)
    truth = Truth("a", 0.0, (-0.8, 0.0, -0.7), 0.0, "box", 0.5 * math.pi, 0.0)
    assert rep.add_truth(truth) is None
    assert "known already" in str(rep.add_truth(truth))
    bad = Truth("b", 0.0, (math.nan, 0.0, -0.7), 0.0, "box", 0.5 * math.pi, 0.0)
    assert "need finite values" in str(rep.add_truth(bad))
    sym = Truth("c", 0.0, (-0.8, 0.0, -0.7), 0.0, "box", 0.0, 0.0)
    assert "symmetry" in str(rep.add_truth(sym))
    with pytest.raises(ConfigError, match="source: replay"):
        rep.set_belt_speed(1.0, 0.3)
    with pytest.raises(ConfigError, match="replay only"):
        gen.add_belt_state(0.0, 0.0, 0.5, True)
    with pytest.raises(ConfigError, match="replay only"):
        gen.add_truth(truth)
    with pytest.raises(ConfigError, match="source = 'recorded': must be one of generate, replay"):
        WorldConfig(source="recorded")  # type: ignore[arg-type]
    # no arrivals, no frames: only what was put on the belt
    up = rep.advance(2.0)
    assert up.frames == ()
    assert up.truths == ()
    assert rep.object_ids() == ["a"]
