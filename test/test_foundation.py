"""The foundation is real: par4_msgs over Fast DDS between processes, and rosbag2 round trips."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Vector3
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosutil import wait_until
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectoryPoint

from par4_driver.model.config import JOINT_NAMES
from par4_driver.ros.compat import ActionClient
from par4_msgs.action import ExecuteTrajectory
from par4_msgs.msg import TrackedObject, TrackedObjectArray
from par4_msgs.srv import RequestPick
from par4_planner.bags.typestore import par4_typestore

PEER = Path(__file__).parent / "peers" / "foundation_peer.py"
JOINTS = list(JOINT_NAMES)


def make_objects(seq: int) -> TrackedObjectArray:
    """A frame with two objects whose every field carries a distinct, checkable value."""
    msg = TrackedObjectArray()
    msg.header = Header(stamp=Time(sec=1000 + seq, nanosec=123_456_789), frame_id="par4_base")
    for k in range(2):
        obj = TrackedObject()
        obj.id = f"obj-{seq}-{k}"
        obj.class_name = "cookie" if k else "biscuit"
        obj.stamp = msg.header.stamp
        obj.position = Point(x=0.1 * k - 0.25, y=-0.3 + 1e-9 * seq, z=-0.7)
        obj.yaw = -3.1 + k
        obj.velocity = Vector3(x=0.5, y=float("nan") if k else 0.0, z=0.0)
        obj.belt_position = 12.345678901234 + seq
        obj.confidence = 0.875
        msg.objects.append(obj)
    return msg


def same_objects(a: TrackedObjectArray, b: TrackedObjectArray) -> bool:
    """Field-wise equality that treats NaN == NaN (messages' __eq__ does not)."""
    import math

    def eq(x: object, y: object) -> bool:
        if isinstance(x, float) and isinstance(y, float):
            return x == y or (math.isnan(x) and math.isnan(y))
        if hasattr(x, "get_fields_and_field_types"):
            return all(eq(getattr(x, f), getattr(y, f)) for f in x.get_fields_and_field_types())
        if isinstance(x, list):
            return len(x) == len(y) and all(eq(p, q) for p, q in zip(x, y, strict=True))
        return x == y

    return eq(a, b)


def test_domain_is_isolated() -> None:
    assert os.environ["ROS_DOMAIN_ID"] != "0"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_tracked_objects_cross_processes_intact(ros_process, ros_node, spin) -> None:
    ros_process(PEER, params={"role": "echo"}, ready="peer ready")
    node = ros_node()
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(TrackedObjectArray, "objects_in", qos)
    received: dict[int, TrackedObjectArray] = {}
    node.create_subscription(
        TrackedObjectArray,
        "objects_out",
        lambda m: received.setdefault(m.header.stamp.sec, m),
        qos,
    )
    with spin(node):
        wait_until(lambda: pub.get_subscription_count() > 0, 20, "the peer's subscription")
        # Discovery of the return path can lag the graph: publish until one echo comes back.
        seq = 0
        deadline = time.monotonic() + 20
        while not received and time.monotonic() < deadline:
            pub.publish(make_objects(seq))
            seq += 1
            time.sleep(0.05)
        assert received, "no TrackedObjectArray came back from the peer process"
        sec, echoed = next(iter(received.items()))
    expected = make_objects(sec - 1000)
    assert same_objects(echoed, expected)
    assert echoed.objects[1].id == f"obj-{sec - 1000}-1"
    assert not same_objects(echoed, make_objects(sec - 999))  # the comparison can fail


def test_request_pick_service_across_processes(ros_process, ros_node, spin) -> None:
    ros_process(PEER, params={"role": "service"}, ready="peer ready")
    node = ros_node()
    client = node.create_client(RequestPick, "request_pick")
    with spin(node):
        assert client.wait_for_service(timeout_sec=20), "request_pick not discovered"
        req = RequestPick.Request()
        req.object.id = "box-17"
        req.object.stamp = Time(sec=50, nanosec=700_000_000)
        res = client.call(req, timeout_sec=10)
        assert res is not None
        assert res.accepted
        assert res.code == RequestPick.Response.ACCEPTED
        assert (res.expected_pick_time.sec, res.expected_pick_time.nanosec) == (51, 200_000_000)
        assert res.queue_length == len("box-17")
        bad = client.call(RequestPick.Request(), timeout_sec=10)
        assert not bad.accepted
        assert bad.code == RequestPick.Response.INVALID
        assert "id" in bad.reason


def _goal(n_points: int) -> ExecuteTrajectory.Goal:
    goal = ExecuteTrajectory.Goal()
    goal.trajectory.joint_names = JOINTS
    for i in range(n_points):
        p = JointTrajectoryPoint(positions=[0.01 * i] * 4, velocities=[0.0] * 4)
        p.time_from_start = Duration(sec=0, nanosec=(i + 1) * 10_000_000)
        goal.trajectory.points.append(p)
    return goal


def test_execute_trajectory_action_across_processes(ros_process, ros_node, spin) -> None:
    ros_process(PEER, params={"role": "action"}, ready="peer ready")
    node = ros_node()
    client = ActionClient(node, ExecuteTrajectory, "execute_trajectory")
    feedback: list[ExecuteTrajectory.Feedback] = []
    with spin(node):
        assert client.wait_for_server(timeout_sec=20), "execute_trajectory not discovered"

        # goal -> feedback -> result
        handle = client.send_goal_async(_goal(5), lambda f: feedback.append(f.feedback))
        wait_until(handle.done, 10, "goal response")
        goal_handle = handle.result()
        assert goal_handle.accepted
        result_future = goal_handle.get_result_async()
        wait_until(result_future.done, 10, "result")
        wrapped = result_future.result()
        assert wrapped.status == GoalStatus.STATUS_SUCCEEDED
        assert wrapped.result.error_code == ExecuteTrajectory.Result.SUCCESSFUL
        wait_until(lambda: len(feedback) == 5, 5, "5 feedback messages")
        assert [round(f.desired.positions[0], 6) for f in feedback] == [
            0.0,
            0.01,
            0.02,
            0.03,
            0.04,
        ]
        assert feedback[-1].progress == pytest.approx(1.0)

        # an empty goal is rejected
        rejected = client.send_goal_async(ExecuteTrajectory.Goal())
        wait_until(rejected.done, 10, "rejection")
        assert not rejected.result().accepted

        # cancel a long goal in flight
        long_handle = client.send_goal_async(_goal(500))
        wait_until(long_handle.done, 10, "long goal response")
        gh = long_handle.result()
        cancel = gh.cancel_goal_async()
        wait_until(cancel.done, 10, "cancel response")
        assert len(cancel.result().goals_canceling) == 1
        res = gh.get_result_async()
        wait_until(res.done, 10, "canceled result")
        assert res.result().status == GoalStatus.STATUS_CANCELED
        assert res.result().result.error_code == ExecuteTrajectory.Result.CANCELED
    client.destroy()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbag_roundtrip_par4_messages(tmp_path: Path, storage: str) -> None:
    store = par4_typestore()
    Obj = store.types["par4_msgs/msg/TrackedObject"]
    Arr = store.types["par4_msgs/msg/TrackedObjectArray"]
    Conv = store.types["par4_msgs/msg/ConveyorState"]
    Hdr = store.types["std_msgs/msg/Header"]
    Stamp = store.types["builtin_interfaces/msg/Time"]
    Pt = store.types["geometry_msgs/msg/Point"]
    Vec = store.types["geometry_msgs/msg/Vector3"]

    frames = []
    for k in range(20):
        stamp = Stamp(sec=100 + k, nanosec=k * 1000)
        obj = Obj(
            id=f"o{k}",
            class_name="cookie",
            stamp=stamp,
            position=Pt(x=0.01 * k, y=-0.2, z=-0.7),
            yaw=0.1 * k,
            velocity=Vec(x=0.5, y=0.0, z=0.0),
            belt_position=0.5 * k,
            confidence=0.9,
        )
        frames.append(Arr(header=Hdr(stamp=stamp, frame_id="par4_base"), objects=[obj]))
    belt = Conv(
        header=Hdr(stamp=Stamp(sec=100, nanosec=0), frame_id="par4_base"),
        position=1.25,
        velocity=0.5,
        direction=Vec(x=1.0, y=0.0, z=0.0),
        running=True,
    )

    bag = tmp_path / f"bag_{storage}"
    storage_plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(bag, version=9, storage_plugin=storage_plugin) as writer:
        c_obj = writer.add_connection("vision/objects", Arr.__msgtype__, typestore=store)
        c_belt = writer.add_connection("conveyor/state", Conv.__msgtype__, typestore=store)
        for k, frame in enumerate(frames):
            writer.write(c_obj, (100 + k) * 10**9, store.serialize_cdr(frame, Arr.__msgtype__))
        writer.write(c_belt, 100 * 10**9, store.serialize_cdr(belt, Conv.__msgtype__))

    read_frames, raw_frames, read_belt = [], [], []
    with Reader(bag) as reader:
        assert reader.message_count == 21
        for conn, _t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "vision/objects":
                read_frames.append(msg)
                raw_frames.append(raw)
            else:
                read_belt.append(msg)
    assert read_frames == frames
    assert read_belt == [belt]
    # The bytes are the real CDR of the installed par4_msgs type: rclpy decodes them too.
    real = deserialize_message(bytes(raw_frames[3]), TrackedObjectArray)
    assert real.objects[0].id == "o3"
    assert real.objects[0].position.x == pytest.approx(0.03)
    assert real.header.stamp.sec == 103


def test_rclpy_is_real_fast_dds() -> None:
    from rclpy.utilities import get_rmw_implementation_identifier

    assert get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"


def test_process_fixture_stops_the_whole_group(ros_process) -> None:
    proc = ros_process(PEER, params={"role": "echo"}, ready="peer ready")
    pid = proc.proc.pid
    assert proc.stop() is not None
    assert proc.proc.poll() is not None
    with pytest.raises(ProcessLookupError):
        os.killpg(pid, 0)  # no member of its process group survives
