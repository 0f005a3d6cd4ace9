"""``record`` on a live world: a complete bag after SIGINT or SIGTERM, read back by an independent
mcap reader (mcap + mcap-ros2-support) or by rclpy itself, and replayed from sqlite3 storage."""

from __future__ import annotations

import os
import signal
import time

import pytest
import yaml
from bagtest import listen, ns_of, wait_exit
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosutil import wait_until
from stackutil import stack_params

from par4_msgs.msg import ConveyorState, ObjectTruth, TrackedObjectArray, WorldOutcome
from par4_planner.ros.qos import EVENTS_QOS

TOPICS = ["vision/objects", "conveyor/state", "conveyor_sim/truth", "conveyor_sim/outcomes"]
TYPES = {
    "/vision/objects": TrackedObjectArray,
    "/conveyor/state": ConveyorState,
    "/conveyor_sim/truth": ObjectTruth,
    "/conveyor_sim/outcomes": WorldOutcome,
}


@pytest.fixture
def world(ros_process, tmp_path):
    """conveyor_sim alone, 240 objects per minute: passes (outcomes) from 2.9 s on."""
    pf = stack_params(tmp_path, "ideal", {"arrival_rate": 240.0})
    return ros_process("conveyor_sim", params_file=pf, ready=r"conveyor_sim ready")


def record(ros_process, out, storage: str, topics=TOPICS):
    proc = ros_process(
        "record",
        args=["-o", str(out), "--storage", storage, "--topics", *topics],
        ready=r"record ready",
    )
    for topic in topics:
        proc.wait_for_output(rf"record: subscribed /{topic} ", 10)
    return proc


def stop(proc, sig: signal.Signals) -> tuple[int, int]:
    """Send ``sig`` to the recorder; (its exit status, the time of the signal [ns])."""
    t = time.time_ns()
    os.killpg(proc.proc.pid, sig)
    return wait_exit(proc, 20), t


def metadata(bag) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def offered(meta: dict, topic: str) -> dict:
    for t in meta["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == topic:
            return t["topic_metadata"]["offered_qos_profiles"][0]
    raise KeyError(topic)


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_recorded_world_reads_back_whole_with_an_independent_mcap_reader(
    world, ros_process, tmp_path, sig
) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "bag"
    proc = record(ros_process, bag, "mcap")
    time.sleep(4.0)
    code, t_signal = stop(proc, sig)
    assert code == 0, proc.output
    assert f"record stopped on {sig.name}" in proc.output
    assert f"bag complete: {bag}" in proc.output
    assert "record: 1." in proc.output  # progress about once per second
    meta = metadata(bag)
    assert meta["storage_identifier"] == "mcap"
    # the publishers' QoS is in the metadata: the world's verdicts and truths are latched
    assert offered(meta, "/conveyor_sim/truth")["durability"] == "transient_local"
    assert offered(meta, "/conveyor_sim/outcomes")["durability"] == "transient_local"
    assert offered(meta, "/vision/objects")["durability"] == "volatile"
    assert offered(meta, "/vision/objects")["reliability"] == "reliable"

    counts: dict[str, int] = {}
    last_ns = 0
    with (bag / "bag.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None  # closed: summary and footer written
        decoded = list(reader.iter_decoded_messages())
    frames, truths, outcomes = [], [], []
    first_seen: dict[str, int] = {}  # object id -> log time of the first frame with it [ns]
    for schema, channel, message, msg in decoded:
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        last_ns = max(last_ns, message.log_time)
        if channel.topic == "/vision/objects":
            for o in msg.objects:
                first_seen.setdefault(o.id, message.log_time)
        assert schema.name == f"par4_msgs/msg/{type(msg).__name__}"
        # the bytes are the ones rclpy received: rclpy decodes them to the same values
        real = deserialize_message(message.data, TYPES[channel.topic])
        assert real.header.stamp.sec == msg.header.stamp.sec
        assert real.header.stamp.nanosec == msg.header.stamp.nanosec
        if channel.topic == "/vision/objects":
            frames.append(msg)
            assert [o.id for o in real.objects] == [o.id for o in msg.objects]
        elif channel.topic == "/conveyor_sim/truth":
            truths.append(msg)
        elif channel.topic == "/conveyor_sim/outcomes":
            outcomes.append(msg)
        else:
            assert msg.velocity == pytest.approx(0.5)
            assert msg.running
    assert summary.statistics.message_count == meta["message_count"] == len(decoded)
    assert set(counts) == set(TYPES), counts
    assert counts["/conveyor/state"] >= 300  # 100 Hz for 4 s
    # nothing lost at the end: the last message arrived around the signal (the recorder
    # writes until its loop sees the flag, within 50 ms)
    assert abs(t_signal - last_ns) < 0.3e9, (t_signal - last_ns) * 1e-9
    # the truth is latched: every object seen has its truth, even one first seen before the
    # recorder subscribed (then the history delivers it). Not one first seen in the last 0.5 s:
    # its truth (published 0.13 s before its first frame, on another reader) may still have
    # been on its way when the signal cut the recording (a CI run on a loaded host: the last
    # object, seen in the last frames, had no truth in the bag)
    seen = {oid for oid, ns in first_seen.items() if ns < t_signal - 0.5e9}
    assert len(seen) >= 5
    assert seen <= {t.object_id for t in truths}
    assert len(truths) >= 10
    for t in truths:
        assert t.class_name == "box"
        assert t.position.z == pytest.approx(-0.70)
        assert t.belt_travel == pytest.approx(t.belt_position)  # exact encoder, no rollover
    assert {o.outcome_name for o in outcomes} == {"passed"}  # no robot: every object passes


@pytest.mark.ros
def test_topics_that_appear_later_are_recorded_and_a_sqlite3_bag_replays(
    ros_process, ros_node, spin, tmp_path
) -> None:
    bag = tmp_path / "bag3"
    topics = ["vision/objects", "conveyor/state", "conveyor_sim/truth"]
    proc = ros_process(
        "record",
        args=["-o", str(bag), "--storage", "sqlite3", "--topics", *topics],
        ready=r"record ready: recording 0 of 3 topics .* waiting for /vision/objects",
    )
    pf = stack_params(tmp_path, "ideal", {"arrival_rate": 240.0})
    ros_process("conveyor_sim", params_file=pf, ready=r"conveyor_sim ready")
    for topic in topics:  # found by the periodic discovery
        proc.wait_for_output(rf"record: subscribed /{topic} ", 10)
    time.sleep(3.0)
    assert stop(proc, signal.SIGINT)[0] == 0, proc.output
    assert metadata(bag)["storage_identifier"] == "sqlite3"
    assert (bag / "bag3.db3").exists()
    with Reader(bag) as reader:
        recorded = {c.topic: c.msgcount for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == "/vision/objects"]
        bag_stamps = [
            ns_of(deserialize_message(raw, TrackedObjectArray).header.stamp)
            for _, _, raw in reader.messages(connections=conns)
        ]
    # played beside the live world on remapped topics, so the two do not mix
    node = ros_node("sqlite_replay")
    heard = {
        "/vision/objects": listen(node, TrackedObjectArray, "/replayed/objects"),
        "/conveyor/state": listen(node, ConveyorState, "/replayed/state"),
        "/conveyor_sim/truth": listen(node, ObjectTruth, "/replayed/truth", EVENTS_QOS),
    }
    with spin(node):
        launched = time.time()
        rep = ros_process(
            "replay",
            args=[
                str(bag),
                "--remap",
                "vision/objects:=replayed/objects",
                "--remap",
                "conveyor/state:=replayed/state",
                "--remap",
                "conveyor_sim/truth:=replayed/truth",
                "--wait-for-subscribers",
            ],
            ready=r"replay ready",
        )
        assert wait_exit(rep, 30) == 0, rep.output
        wait_until(
            lambda: all(len(heard[t]) >= recorded[t] for t in heard), 5, "every message replayed"
        )
    assert {t: len(h) for t, h in heard.items()} == recorded
    frames = heard["/vision/objects"].messages
    truths = {t.object_id for t in heard["/conveyor_sim/truth"].messages}
    assert {o.id for f in frames for o in f.objects} <= truths
    # stamped as captured now: every stamp moved by one constant, which puts the first frame
    # after the replay's launch, no frame stamped after it was received, and a typical frame
    # received within 0.3 s of its stamp (the first few may come in one burst as the DDS
    # finishes matching: a CI run received the first five 0.35-0.2 s late, 33 ms apart)
    stamps = [ns_of(f.header.stamp) for f in frames]
    shifts = {s - b for s, b in zip(stamps, bag_stamps, strict=True)}
    assert len(shifts) == 1, shifts
    assert stamps[0] * 1e-9 > launched, (stamps[0] * 1e-9, launched)
    lag = sorted(t - s * 1e-9 for s, t in zip(stamps, heard["/vision/objects"].times, strict=True))
    assert lag[0] > 0.0, lag
    assert lag[len(lag) // 2] < 0.3, lag


@pytest.mark.ros
def test_duration_ends_a_recording_with_nothing_to_record_and_bad_arguments_are_refused(
    ros_process, tmp_path
) -> None:
    bag = tmp_path / "empty"
    proc = ros_process(
        "record",
        args=["-o", str(bag), "--duration", "1.5", "--topics", "no_such/topic"],
        ready=r"record ready: recording 0 of 1 topics .* waiting for /no_such/topic",
    )
    assert wait_exit(proc, 15) == 0, proc.output
    assert "record stopped after --duration" in proc.output
    with Reader(bag) as reader:  # a complete, empty bag
        assert reader.message_count == 0
    again = ros_process("record", args=["-o", str(bag)])
    assert wait_exit(again, 15) == 2
    assert f"record: output {bag} exists already: choose another -o DIR" in again.output
    bad = ros_process("record", args=["-o", str(tmp_path / "x"), "--storage", "rosbag1"])
    assert wait_exit(bad, 15) == 2
    assert "invalid choice: 'rosbag1'" in bad.output
    assert not (tmp_path / "x").exists()
