"""``foxglove`` serves the running stack to a real WebSocket client, messages decodable by schema.

The real driver and state executables run as processes, this test's node publishes PickEvents
(and later a ConveyorState, a topic that appears after the bridge started), and the installed
``foxglove`` executable serves them on a free port. A ``websockets`` client speaks the Foxglove
protocol to it: the advertised channels (cdr + ros2msg with every nested ``MSG:`` block), one
message per channel, each payload decoded by ``rosbags`` with nothing but the schema text the
server advertised. Then the bad cases: a port in use, bad options, a bad topic name. The
library entry point (``start_bridge``) is run in this process, as the demo will embed it.
"""

from __future__ import annotations

import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Point, Vector3
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosutil import REPO, installed_executable, spinning, wait_until
from std_msgs.msg import String
from websockets.exceptions import InvalidStatus
from websockets.sync.client import ClientConnection, connect

from par4_driver.model.config import JOINT_NAMES
from par4_msgs.msg import ConveyorState, PickEvent
from par4_planner.ros.foxglove_bridge import (
    DEFAULT_TOPICS,
    BridgeError,
    start_bridge,
    subscription_qos,
)
from par4_planner.ros.msgdef import (
    MSG_SEPARATOR,
    MsgDefinitionError,
    find_msg_file,
    full_definition,
)
from par4_planner.ros.qos import EVENTS_QOS

# foxglove-sdk 0.30 speaks protocol v1 under the subprotocol name foxglove.sdk.v1 (the old name
# foxglove.websocket.v1 is refused with HTTP 400, asserted below); the Foxglove app offers it.
SUBPROTOCOL = "foxglove.sdk.v1"
READY = r"foxglove ready on ws://([\d.]+):(\d+)"
MESSAGE_DATA = 0x01  # binary opcode: u8 op, u32 subscription id, u64 log time [ns], payload


class FoxgloveClient:
    """A Foxglove WebSocket protocol client: channels as advertised, messages by channel."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.server_info: dict = {}
        self.channels: dict[int, dict] = {}  # id -> advertised channel
        self.messages: dict[int, list[tuple[int, bytes]]] = {}  # id -> (log time, payload)

    def _pump(self, timeout: float) -> None:
        """Handle one frame (or none within ``timeout`` [s])."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                self.channels.update({c["id"]: c for c in msg["channels"]})
            elif msg["op"] == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(cid, None)
            return
        op, sub_id, log_time = struct.unpack_from("<BIQ", frame)
        if op == MESSAGE_DATA:
            self.messages.setdefault(sub_id, []).append((log_time, bytes(frame[13:])))

    def wait(self, predicate, timeout: float, what: str) -> None:
        """Handle frames until ``predicate()``; fail naming ``what`` after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                topics = sorted(c["topic"] for c in self.channels.values())
                raise TimeoutError(f"{what} not within {timeout} s (channels: {topics})")
            self._pump(0.1)

    def channel(self, topic: str, timeout: float = 15.0) -> dict:
        """The channel advertised for ``topic`` (waited for)."""
        self.wait(lambda: self.by_topic(topic) is not None, timeout, f"channel {topic}")
        return self.by_topic(topic)  # type: ignore[return-value]

    def by_topic(self, topic: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def subscribe(self, *channels: dict) -> None:
        """Subscribe to ``channels``; the subscription id is the channel id."""
        subs = [{"id": c["id"], "channelId": c["id"]} for c in channels]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def first(self, channel: dict, timeout: float = 10.0) -> tuple[int, bytes]:
        """The first (log time, payload) received on ``channel``."""
        cid = channel["id"]
        self.wait(lambda: cid in self.messages, timeout, f"a message on {channel['topic']}")
        return self.messages[cid][0]


def decode(channel: dict, payload: bytes):
    """Deserialise ``payload`` with a typestore that knows only the channel's advertised schema."""
    assert channel["encoding"] == "cdr", channel
    assert channel["schemaEncoding"] == "ros2msg", channel
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel["schema"], channel["schemaName"]))
    return store.deserialize_cdr(payload, channel["schemaName"])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def params_file(tmp_path: Path) -> Path:
    """nodes.yaml with the driver active at start and its loop watchdog relaxed (shared cores)."""
    data = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    p = data["par4_driver"]["ros__parameters"]
    p.update({"auto_start": True, "max_period": 0.2, "max_overruns_per_s": 1000})
    out = tmp_path / "nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def pick_event(node) -> PickEvent:
    msg = PickEvent(object_id="fox-7", outcome=PickEvent.PICKED, outcome_name="picked")
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = "par4_base"
    msg.pick_position = Point(x=0.05, y=-0.02, z=-0.8)
    msg.interception_error = 0.0012
    msg.cycle_time = 0.41
    return msg


def run_foxglove(*args: str, timeout: float = 20.0) -> subprocess.CompletedProcess[str]:
    """Run the installed executable to its end (the bad cases); output captured."""
    return subprocess.run(
        [str(installed_executable("foxglove")), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


# --- the executable against the real stack ---------------------------------------------------


def test_serves_the_stack_decodable_from_the_advertised_schemas(
    ros_process, ros_node, tmp_path
) -> None:
    """Default topics: joint_states, tcp_pose, robot_markers and pick_events are advertised (cdr,
    ros2msg, nested definitions) and each message decodes to plausible values; topics nobody
    publishes are waited for and get a channel when they appear; SIGTERM ends it with 0."""
    pf = params_file(tmp_path)
    ros_process("driver", params_file=pf, ready=r"active: control loop running")
    ros_process("state", params_file=pf, ready=r"state node ready")
    node = ros_node("foxglove_check")
    events = node.create_publisher(PickEvent, "pick_events", EVENTS_QOS)
    sent = pick_event(node)
    # published again and again: the protocol has no latching, a client gets what comes after
    # its subscription
    node.create_timer(0.2, lambda: events.publish(sent))
    with spinning(node):
        fox = ros_process("foxglove", args=["--port", "0"], ready=READY, timeout=20.0)
        host, port = re.search(READY, fox.output).groups()  # type: ignore[union-attr]
        assert host == "127.0.0.1"
        url = f"ws://127.0.0.1:{port}"
        with (  # the old subprotocol name: refused (HTTP 400)
            pytest.raises(InvalidStatus),
            connect(url, subprotocols=["foxglove.websocket.v1"]),
        ):
            pass

        with connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            client = FoxgloveClient(ws)
            assert client.ws.subprotocol == SUBPROTOCOL
            wanted = {
                "/joint_states": "sensor_msgs/msg/JointState",
                "/tcp_pose": "geometry_msgs/msg/PoseStamped",
                "/robot_markers": "visualization_msgs/msg/MarkerArray",
                "/pick_events": "par4_msgs/msg/PickEvent",
            }
            channels = {topic: client.channel(topic) for topic in wanted}
            assert client.server_info.get("name", "").startswith("par4"), client.server_info
            for topic, ch in channels.items():
                assert ch["schemaName"] == wanted[topic], ch
                assert (ch["encoding"], ch["schemaEncoding"]) == ("cdr", "ros2msg"), ch
                assert f"{MSG_SEPARATOR}\nMSG: std_msgs/Header\n" in ch["schema"], topic
                assert "MSG: builtin_interfaces/Time\n" in ch["schema"], topic
                assert ch["schema"] == full_definition(wanted[topic])
            assert "MSG: visualization_msgs/Marker\n" in channels["/robot_markers"]["schema"]
            assert "MSG: geometry_msgs/Point\n" in channels["/pick_events"]["schema"]
            # nobody publishes these: no channel, the bridge keeps waiting
            assert client.by_topic("/conveyor/state") is None
            assert client.by_topic("/vision/objects") is None

            client.subscribe(*channels.values())
            now = time.time_ns()
            got = {topic: client.first(ch) for topic, ch in channels.items()}
            for topic, (log_time, _) in got.items():  # receive time, ns since the epoch
                assert abs(log_time - now) < 30e9, (topic, log_time, now)

            js = decode(channels["/joint_states"], got["/joint_states"][1])
            assert list(js.name) == list(JOINT_NAMES)
            assert len(js.position) == 4
            assert all(math.isfinite(q) for q in js.position)

            pose = decode(channels["/tcp_pose"], got["/tcp_pose"][1])
            assert pose.header.frame_id == "par4_base"
            p = pose.pose.position
            assert all(math.isfinite(v) for v in (p.x, p.y, p.z)), p
            assert 0 < math.dist((p.x, p.y, p.z), (0, 0, 0)) < 2.0, p
            q = pose.pose.orientation
            assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, abs_tol=1e-6)

            markers = decode(channels["/robot_markers"], got["/robot_markers"][1])
            assert len(markers.markers) >= 3
            assert {m.header.frame_id for m in markers.markers} == {"par4_base"}

            ev = decode(channels["/pick_events"], got["/pick_events"][1])
            assert (ev.object_id, ev.outcome, ev.outcome_name) == ("fox-7", 0, "picked")
            assert (ev.pick_position.x, ev.pick_position.y, ev.pick_position.z) == (
                0.05,
                -0.02,
                -0.8,
            )
            assert (ev.interception_error, ev.cycle_time) == (0.0012, 0.41)
            assert ev.header.stamp.sec == sent.header.stamp.sec

            # a default topic that appears now gets its channel (periodic discovery)
            belt = node.create_publisher(ConveyorState, "conveyor/state", 10)
            state = ConveyorState(position=1.25, velocity=0.3, running=True)
            state.direction = Vector3(x=1.0)
            node.create_timer(0.1, lambda: belt.publish(state))
            ch = client.channel("/conveyor/state", timeout=10.0)
            assert ch["schemaName"] == "par4_msgs/msg/ConveyorState"
            assert "MSG: geometry_msgs/Vector3\n" in ch["schema"]
            client.subscribe(ch)
            cs = decode(ch, client.first(ch)[1])
            assert (cs.position, cs.velocity, cs.direction.x, cs.running) == (
                1.25,
                0.3,
                1.0,
                True,
            )
        fox.proc.send_signal(signal.SIGTERM)
        assert fox.proc.wait(10.0) == 0, fox.output
    assert "Traceback" not in fox.output, fox.output
    for topic in ("/joint_states", "/tcp_pose", "/robot_markers", "/pick_events"):
        assert f"forwarding {topic} (" in fox.output, fox.output
    # QoS follows the publishers: the events topic is reliable and transient local
    assert "forwarding /pick_events (par4_msgs/msg/PickEvent, reliable, transient_local)" in (
        fox.output
    )


# --- bad options: a clear error and a non-zero exit ------------------------------------------


def test_port_in_use_is_a_clear_error() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = run_foxglove("--port", str(port))
    assert res.returncode == 1, res
    assert f"foxglove: error: cannot serve on 127.0.0.1:{port}" in res.stderr, res.stderr
    assert "Address already in use" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr + res.stdout, res
    assert "foxglove ready" not in res.stdout


@pytest.mark.parametrize(
    ("args", "code", "says"),
    [
        (["--topics", "joint_states,bad name"], 1, "bad topic name 'bad name'"),
        (["--topics", " , "], 2, "--topics: give at least one topic"),
        (["--port", "70000"], 2, "--port 70000: out of range"),
        (["--discovery-period", "0"], 2, "--discovery-period 0.0: must be > 0"),
        (["--bogus"], 2, "unrecognized arguments: --bogus"),
    ],
    ids=["topic-name", "no-topics", "port-range", "period", "unknown-option"],
)
def test_bad_options_exit_non_zero_naming_the_value(args, code, says) -> None:
    res = run_foxglove("--port", str(free_port()), *args)
    assert res.returncode == code, res
    assert says in res.stderr, res.stderr
    assert "Traceback" not in res.stderr, res.stderr


# --- the library entry point (what `demo --foxglove` embeds) ----------------------------------


def test_start_bridge_in_process_forwards_and_stop_frees_the_port(ros_node) -> None:
    """An embedded bridge on the caller's node: a topic of a best-effort publisher is forwarded
    raw (bytes as published), a listed topic is waited for; stop() releases the port."""
    node = ros_node("foxglove_embedded")
    pub_node = ros_node("foxglove_pub")
    chatter = pub_node.create_publisher(String, "fox_chatter", qos_profile_sensor_data)
    node_topics = ["fox_chatter", "fox_never"]
    with spinning(node, pub_node):
        bridge = start_bridge(node, node_topics, port=0, discovery_period=0.1)
        try:
            assert bridge.port > 0
            assert bridge.url == f"ws://127.0.0.1:{bridge.port}"
            wait_until(lambda: "/fox_chatter" in bridge.channels, 10.0, "fox_chatter discovered")
            assert bridge.channels == {"/fox_chatter": "std_msgs/msg/String"}
            assert bridge.waiting() == ["/fox_never"]
            # a reliable subscription would not match this best-effort publisher
            qos = subscription_qos(node.get_publishers_info_by_topic("/fox_chatter"))
            assert qos.reliability.name == "BEST_EFFORT"
            with pytest.raises(BridgeError, match="in use"):  # a second one on the same port
                start_bridge(node, node_topics, port=bridge.port)

            with connect(bridge.url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
                client = FoxgloveClient(ws)
                ch = client.channel("/fox_chatter")
                assert ch["schema"] == find_msg_file("std_msgs/msg/String").read_text(), ch
                client.subscribe(ch)
                pub_node.create_timer(0.05, lambda: chatter.publish(String(data="hello fox")))
                _, payload = client.first(ch)
                assert payload == serialize_message(String(data="hello fox"))  # raw CDR
                assert decode(ch, payload).data == "hello fox"
        finally:
            bridge.stop()
        with pytest.raises(ConnectionRefusedError):  # nobody listens there any more
            socket.create_connection(("127.0.0.1", bridge.port), timeout=2.0).close()
        again = start_bridge(node, node_topics, port=bridge.port)  # the port can be served again
        again.stop()


def test_start_bridge_refuses_bad_arguments(ros_node) -> None:
    node = ros_node("foxglove_bad")
    with pytest.raises(BridgeError, match="no topics"):
        start_bridge(node, [], port=0)
    with pytest.raises(BridgeError, match="port 65536 is out of range"):
        start_bridge(node, DEFAULT_TOPICS, port=65536)
    with pytest.raises(BridgeError, match="bad topic name '9lives'"):
        start_bridge(node, ["9lives"], port=0)


# --- the ros2msg definitions ------------------------------------------------------------------


def test_full_definition_is_the_msg_files_depth_first_each_type_once() -> None:
    text = full_definition("par4_msgs/msg/PickEvent")
    blocks = text.split(f"\n{MSG_SEPARATOR}\n")
    assert blocks[0] == find_msg_file("par4_msgs/msg/PickEvent").read_text().rstrip("\n")
    names = [b.split("\n", 1)[0] for b in blocks[1:]]
    # Header's own Time first (depth first), Time once though PickEvent has three more
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Point",
    ]
    for block in blocks[1:]:
        name, body = block.split("\n", 1)
        assert body.rstrip("\n") == find_msg_file(name[5:]).read_text().rstrip("\n")
    # the pip-installed ROS wheels' .msg files are found too (share/ of the Python prefix)
    assert find_msg_file("sensor_msgs/JointState").name == "JointState.msg"


def test_full_definition_names_what_is_missing() -> None:
    with pytest.raises(MsgDefinitionError, match=r"no \.msg file for 'par4_msgs/msg/Nope'; tried"):
        full_definition("par4_msgs/msg/Nope")
    with pytest.raises(MsgDefinitionError, match="not of the form pkg/msg/Type"):
        full_definition("JointState")
    with pytest.raises(MsgDefinitionError) as err:
        find_msg_file("no_pkg/Missing")
    assert str(Path(sys.prefix) / "share" / "no_pkg" / "msg" / "Missing.msg") in str(err.value)
