"""The ``conveyor_sim`` executable as a user starts it, talked to over real DDS.

The test plays the robot itself: it publishes real JointState messages of a tool that tracks a
detected object (joints from the IGM) and OutputSwitch messages of the vacuum, and serves
``request_pick`` where the simulator acts as a vision tracker.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosutil import REPO, wait_until
from sensor_msgs.msg import JointState

from par4_driver.model.config import JOINT_NAMES, load_robot_config
from par4_driver.model.kinematics import Kinematics
from par4_msgs.msg import (
    ConveyorState,
    OutputSwitch,
    TrackedObject,
    TrackedObjectArray,
    WorldOutcome,
)
from par4_msgs.srv import RequestPick

pytestmark = pytest.mark.ros

NODE = "par4_conveyor_sim"
READY = r"conveyor_sim ready"
RELIABLE = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
HOME = np.array([0.0, 0.0, -0.625, 0.0])
PLACE = np.array([0.0, 0.30, -0.65, 0.0])


def sim_params(tmp_path: Path, **overrides: object) -> Path:
    """The par4_conveyor_sim section of config/nodes.yaml with overrides, as a params file."""
    data = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    params = data[NODE]["ros__parameters"]
    unknown = set(overrides) - set(params)
    assert not unknown, f"not parameters of {NODE}: {unknown}"
    params.update(overrides)
    out = tmp_path / "conveyor_sim.yaml"
    out.write_text(yaml.safe_dump({NODE: {"ros__parameters": params}}))
    return out


def ns_of(stamp: Time) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def stamp_of(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


# Deep enough that a test process the machine pauses for a moment loses nothing.
DEEP = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)


class Recorder:
    """Messages of one topic with their arrival times [ns] (the test node's clock)."""

    def __init__(self, node, msg_type, topic: str, qos: QoSProfile = DEEP) -> None:
        self.node = node
        self.items: list[tuple[int, object]] = []
        self.lock = threading.Lock()
        node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg) -> None:
        with self.lock:
            self.items.append((self.node.get_clock().now().nanoseconds, msg))

    def messages(self) -> list:
        with self.lock:
            return [m for _, m in self.items]

    def timed(self) -> list[tuple[int, object]]:
        with self.lock:
            return list(self.items)


def set_parameter(node, value: ParameterValue, name: str) -> SetParameters.Response:
    client = node.create_client(SetParameters, f"/{NODE}/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(
        SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    )
    wait_until(future.done, 10.0, f"set_parameters {name}")
    return future.result().results[0]


def test_encoder_and_camera_publish_at_their_rates_stamped_at_capture(
    ros_process, ros_node, spin, tmp_path
) -> None:
    proc = ros_process("conveyor_sim", params_file=sim_params(tmp_path, seed=3), ready=READY)
    node = ros_node("sim_topics")
    states = Recorder(node, ConveyorState, "conveyor/state")
    frames = Recorder(node, TrackedObjectArray, "vision/objects")
    with spin(node):
        wait_until(lambda: len(frames.messages()) > 0, 10.0, "a first vision/objects frame")
        time.sleep(0.5)  # discovery's backlog is behind us
        start = len(frames.messages()), len(states.messages())
        wait_until(
            lambda: (
                len(frames.messages()) - start[0] >= 60
                and len(states.messages()) - start[1] >= 200
            ),
            20.0,
            "2 s of frames and encoder states",
        )
        got_frames = frames.timed()[start[0] :]
        got_states = states.messages()[start[1] :]

        # encoder: 100 Hz, stamped at measurement, position = 0.5 m/s x time. Rates are read
        # from the stamps (the sim's clock), not from when this busy test process gets them.
        st = np.array([ns_of(m.header.stamp) for m in got_states]) * 1e-9
        pos = np.array([m.position for m in got_states])
        assert np.median(np.diff(st)) == pytest.approx(0.010, abs=5e-4)
        assert (len(st) - 1) / (st[-1] - st[0]) > 70.0  # few periods lost even on a busy host
        assert np.all(np.diff(st) > 0)
        np.testing.assert_allclose(np.diff(pos), 0.5 * np.diff(st), atol=1e-6)
        assert all(m.running and m.velocity == 0.5 for m in got_states)
        assert all(
            (m.direction.x, m.direction.y, m.direction.z) == (1.0, 0.0, 0.0) for m in got_states
        )
        assert all(m.header.frame_id == "par4_base" for m in got_states)

        # camera: every frame of the 30 Hz grid, stamped with the capture time, arriving at
        # capture + 30 ms (+ the world's 5 ms tick and DDS), never before
        cap = np.array([ns_of(m.header.stamp) for _, m in got_frames])
        periods = np.diff(cap) * 30e-9
        np.testing.assert_allclose(periods, 1.0, atol=1e-5)  # no frame lost, none extra
        latency = np.array([t for t, _ in got_frames]) * 1e-9 - cap * 1e-9
        assert latency.min() >= 0.0299, latency.min()  # never published before capture + 30 ms
        # arrival is when this test process ran the callback: its own backlog under load
        # (185 ms median in one CI run) is in it, so only a gross delay is a sim defect here
        assert np.median(latency) < 0.5, np.median(latency)
        seen = 0
        for _, m in got_frames:
            for obj in m.objects:
                seen += 1
                assert ns_of(obj.stamp) == ns_of(m.header.stamp)
                assert -0.80 - 0.003 <= obj.position.x <= -0.55 + 0.003
                assert abs(obj.position.y) <= 0.12 + 0.003
                assert obj.position.z == pytest.approx(-0.70)
                assert obj.class_name == "box"
                assert math.isnan(obj.velocity.x)
                # the encoder latched at capture: the encoder line through its own samples
                t = ns_of(obj.stamp) * 1e-9
                if st[0] <= t <= st[-1]:
                    assert obj.belt_position == pytest.approx(np.interp(t, st, pos), abs=1e-6)
        assert seen > 50  # ~1 object in view at a time

        # belt_speed is live: 0 stops the belt (running false), other parameters are refused
        res = set_parameter(
            node,
            ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0),
            "belt_speed",
        )
        assert res.successful, res.reason
        n = len(states.messages())
        time.sleep(0.3)
        after = states.messages()[n:]
        stopped = [m for m in after if not m.running]
        assert len(stopped) > 10
        assert after[-len(stopped) :] == stopped  # once stopped, it stays stopped
        assert all(m.velocity == 0.0 for m in stopped)
        assert len({m.position for m in stopped}) == 1
        res = set_parameter(
            node,
            ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=60.0),
            "camera_rate",
        )
        assert not res.successful
        assert "camera_rate is read at start-up" in res.reason
    assert "belt speed set to 0.0 m/s" in proc.output


class Robot:
    """Publishes joint states of tool poses (IGM) and the vacuum output, as the driver does."""

    def __init__(self, node, kin: Kinematics) -> None:
        self.node = node
        self.kin = kin
        self.js = node.create_publisher(JointState, "joint_states", 50)
        self.out = node.create_publisher(OutputSwitch, "digital_outputs", RELIABLE)
        self.last_ns = 0

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def publish(self, t_ns: int, X: np.ndarray, Xd: np.ndarray) -> None:
        q = self.kin.joints_from_pose(X)
        msg = JointState(name=list(JOINT_NAMES))
        msg.header.stamp = stamp_of(t_ns)
        msg.position = q.tolist()
        msg.velocity = self.kin.joint_velocity(X, q, Xd).tolist()
        self.js.publish(msg)
        self.last_ns = t_ns

    def vacuum(self, t_ns: int, on: bool) -> None:
        msg = OutputSwitch(name="vacuum", value=on)
        msg.header.stamp = stamp_of(t_ns)
        self.out.publish(msg)


class Belt:
    """The object's position from its detection and the encoder: p + d (s(t) − s_capture)."""

    def __init__(self, states: Recorder) -> None:
        self.states = states

    def travel(self, t_ns: int) -> float:
        last = self.states.messages()[-1]
        return last.position + last.velocity * (t_ns - ns_of(last.header.stamp)) * 1e-9

    def x(self, det: TrackedObject, t_ns: int) -> float:
        return det.position.x + self.travel(t_ns) - det.belt_position


def pick(
    robot: Robot,
    belt: Belt,
    det: TrackedObject,
    *,
    offset: float = 0.0,
    place: bool = True,
) -> int:
    """Track ``det`` (tool ``offset`` [m] beside it in y) from x = -0.42 m, close the vacuum at
    x = -0.32 m, then carry it to the place station and open the vacuum there (or open it in
    passing). Returns the vacuum's closing stamp [ns]."""
    yaw = math.remainder(det.yaw, 0.5 * math.pi)  # the box's 90 deg symmetry
    theta = float(robot.kin.plate_angle(yaw))
    closed = opened = 0  # vacuum stamps [ns]
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        t = robot.now_ns()
        x = belt.x(det, t)
        if x < -0.42:
            robot.publish(t, HOME, np.zeros(4))
        elif x < -0.28:
            X = np.array([x, det.position.y + offset, det.position.z, theta])
            robot.publish(t, X, np.array([0.5, 0.0, 0.0, 0.0]))
            if not closed and x >= -0.32:
                # at this joint state's stamp: a test thread that a busy host pauses must not
                # leave the instant uncovered (interpolation between samples is unit-tested)
                closed = t
                robot.vacuum(closed, True)
        elif not place:  # open it here, at a joint state of its own
            X = np.array([x, det.position.y + offset, det.position.z, theta])
            robot.publish(t, X, np.array([0.5, 0.0, 0.0, 0.0]))
            robot.vacuum(t, False)
            return closed
        else:
            robot.publish(t, PLACE, np.zeros(4))
            if not opened and x > -0.25:  # the tool has been at the station for 60 ms
                opened = t + 1_000_000
                robot.vacuum(opened, False)
            elif opened and x > -0.20:
                return closed
        time.sleep(0.004)
    raise TimeoutError(f"object {det.id} never reached the pick window")


def test_a_tracked_grasp_is_placed_and_one_10_mm_off_fails(
    ros_process, ros_node, spin, tmp_path
) -> None:
    params = sim_params(
        tmp_path,
        seed=5,
        arrival_rate=60.0,
        position_noise=0.0,
        yaw_noise_deg=0.0,
        max_joint_gap=0.2,  # a test thread that a busy host pauses must not spoil the release
    )
    proc = ros_process("conveyor_sim", params_file=params, ready=READY)
    kin = Kinematics(load_robot_config())
    node = ros_node("sim_grasp")
    states = Recorder(node, ConveyorState, "conveyor/state")
    frames = Recorder(node, TrackedObjectArray, "vision/objects")
    outcomes = Recorder(node, WorldOutcome, "conveyor_sim/outcomes")
    robot = Robot(node, kin)
    belt = Belt(states)

    def upstream_object(exclude: set[str]) -> TrackedObject:
        """The newest detection of an object that is still upstream of the pick window."""

        def find() -> TrackedObject | None:
            for m in reversed(frames.messages()):
                for obj in m.objects:
                    if obj.id not in exclude and belt.x(obj, robot.now_ns()) < -0.45:
                        return obj
            return None

        wait_until(lambda: find() is not None, 10.0, "a detection upstream of the pick window")
        return find()

    with spin(node):
        wait_until(lambda: robot.js.get_subscription_count() > 0, 10, "joint_states subscriber")
        wait_until(lambda: robot.out.get_subscription_count() > 0, 10, "digital_outputs sub")
        # the publisher sees the world's reader before the reader has matched it: a first
        # switch sent at once was lost now and then ("vacuum switched off: already so")
        time.sleep(0.5)
        wait_until(lambda: len(states.messages()) > 2, 10, "conveyor/state")
        first = upstream_object(set())
        t_fail = pick(robot, belt, first, offset=0.010, place=False)
        second = upstream_object({first.id})
        t_ok = pick(robot, belt, second)

        def verdicts() -> dict[tuple[str, str], WorldOutcome]:
            return {(m.object_id, m.outcome_name): m for m in outcomes.messages()}

        wait_until(
            lambda: {(first.id, "failed_grasp"), (second.id, "placed")} <= set(verdicts()),
            5.0,
            "the two grasp verdicts",
        )
        placed = verdicts()[(second.id, "placed")]
        assert placed.outcome == WorldOutcome.PLACED
        assert placed.interception_error < 1e-3, placed.interception_error  # sub-millimetre
        assert placed.velocity_error < 0.01
        assert ns_of(placed.grasp_time) == t_ok
        assert -0.32 <= placed.grasp_position.x < -0.30
        assert placed.release_position.y == pytest.approx(0.30, abs=1e-6)
        assert placed.reason == ""
        failed = verdicts()[(first.id, "failed_grasp")]
        assert failed.outcome == WorldOutcome.FAILED_GRASP
        assert failed.interception_error == pytest.approx(0.010, abs=5e-4)
        assert ns_of(failed.header.stamp) == ns_of(failed.grasp_time) == t_fail
        assert "position error" in failed.reason
        assert math.isnan(failed.release_position.x)
        # the object that was missed stays on the belt and leaves the world at its end
        wait_until(lambda: (first.id, "passed") in verdicts(), 5.0, "the missed object passing")
        passed = verdicts()[(first.id, "passed")]
        assert "after 1 failed grasp(s)" in passed.reason
        assert math.isnan(passed.interception_error)
        assert (second.id, "passed") not in verdicts()
    assert f"outcome {second.id}: placed" in proc.output
    assert proc.stop() == 0  # Ctrl-C: a clean exit with the world's counts
    assert "1 placed, 0 dropped" in proc.output
    assert "1 failed grasps" in proc.output


def test_request_mode_calls_request_pick_once_per_object_without_blocking(
    ros_process, ros_node, spin, tmp_path
) -> None:
    requests: list[tuple[int, RequestPick.Request]] = []
    slow: list[int] = []  # when the server sat on the first request [ns]
    lock = threading.Lock()
    server = ros_node("sim_planner")
    watcher = ros_node("sim_watch")

    def serve(req: RequestPick.Request, res: RequestPick.Response) -> RequestPick.Response:
        with lock:
            requests.append((server.get_clock().now().nanoseconds, req))
            n = len(requests)
        if n == 1:
            t0 = server.get_clock().now().nanoseconds
            time.sleep(1.0)  # a slow planner: the simulator must go on meanwhile
            slow.extend([t0, server.get_clock().now().nanoseconds])
            res.accepted, res.code, res.queue_length = True, RequestPick.Response.ACCEPTED, 1
            res.expected_pick_time = req.object.stamp
        else:
            res.accepted, res.code = False, RequestPick.Response.LATE
            res.reason = f"too late for the test ({n})"
        return res

    server.create_service(RequestPick, "request_pick", serve)
    states = Recorder(watcher, ConveyorState, "conveyor/state")
    frames = Recorder(watcher, TrackedObjectArray, "vision/objects")
    # the belt starts stopped (the feeder with it) until the simulator has found the service:
    # a tracker that has no planner yet offers an object again at its next frame
    params = sim_params(tmp_path, tracker="request", max_objects=3, seed=11, belt_speed=0.0)
    with spin(server, watcher):
        proc = ros_process("conveyor_sim", params_file=params, ready=READY)
        wait_until(lambda: server.count_clients("request_pick") > 0, 10.0, "the sim's client")
        res = set_parameter(
            watcher,
            ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.5),
            "belt_speed",
        )
        assert res.successful, res.reason
        # 3 objects, 0.5 s apart, each 0.5 s in view: all requests are in by ~1.2 s; wait
        # until the last one has left the field of view (~1.6 s) to see that none repeats
        wait_until(lambda: len(requests) >= 3, 10.0, "three request_pick calls")
        time.sleep(0.8)
        proc.wait_for_output(r"request_pick obj3: refused LATE \(3\)", 5.0)
        assert watcher.count_publishers("conveyor/state") == 1
        assert watcher.count_publishers("vision/objects") == 0
    assert frames.messages() == []
    with lock:
        got = list(requests)
    assert [r.object.id for _, r in got] == ["obj1", "obj2", "obj3"]
    for t_recv, r in got:
        # the third frame the object is in view: u = -0.80 + 2 or 3 frames of 1/60 m
        assert -0.770 < r.object.position.x < -0.745, r.object.position.x
        assert r.object.class_name == "box"
        assert (r.place_position.x, r.place_position.y, r.place_position.z) == (0.0, 0.30, -0.65)
        assert math.isnan(r.place_yaw)
        assert not math.isnan(r.object.belt_position)
        assert (t_recv - ns_of(r.object.stamp)) * 1e-9 > 0.0299  # sent once the frame is out
    out = proc.output
    assert "request_pick obj1: accepted" in out
    assert "request_pick obj2: refused LATE (3): too late for the test (2)" in out
    # the executor never waited for the slow answer: the encoder went on at 100 Hz meanwhile
    st = np.array([ns_of(m.header.stamp) for m in states.messages()])
    during = st[(st >= slow[0]) & (st <= slow[1])]
    assert len(during) > 60, len(during)  # a blocked executor: none
    assert np.max(np.diff(during)) < 0.5e9
