"""``replay`` with real files and a real listener: timing (rate), bags from elsewhere (unknown
topics and types, stamps out of order, truncated or unclosed files), loops, and the stamp
shift that keeps detections consistent with the belt (the planner's latency compensation)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from bagtest import (
    BUNDLED,
    STORE,
    belt_state,
    frame,
    header,
    listen,
    ns_of,
    truth,
    wait_exit,
    write_bag,
)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosutil import wait_until

from par4_msgs.msg import ConveyorState, ObjectTruth, TrackedObjectArray
from par4_planner.bags.playback import Playback, PlayOptions
from par4_planner.bags.reader import read_bag
from par4_planner.bags.recorder import BagRecorder
from par4_planner.bags.typestore import par4_typestore
from par4_planner.ros.qos import EVENTS_QOS

T0 = 1_700_000_000 * 10**9  # recorded time of the synthetic bags [ns]
TRACKED = "par4_msgs/msg/TrackedObjectArray"


def belt_bag(path, seconds: float = 3.0, hz: float = 50.0, **kw):
    """A belt at 0.5 m/s, stamped 5 ms before it was logged."""
    n = round(seconds * hz)
    msgs = []
    for k in range(n + 1):
        t = T0 + round(k / hz * 1e9)
        msgs.append(("/conveyor/state", t + 5_000_000, belt_state(t, 0.5 * k / hz)))
    return write_bag(path, msgs, **kw)


def play(ros_process, bag, *args: str, ready: str = r"replay ready"):
    return ros_process("replay", args=[str(bag), *args], ready=ready)


@pytest.mark.ros
def test_rate_2_plays_in_half_the_time_with_the_recorded_stamp_spacing(
    ros_process, ros_node, spin, tmp_path
) -> None:
    bag = belt_bag(tmp_path / "belt")
    node = ros_node("rate_test")
    heard = listen(node, ConveyorState, "/conveyor/state")
    with spin(node):
        rep = play(ros_process, bag, "--rate", "2", "--delay", "1", "--wait-for-subscribers")
        assert wait_exit(rep, 20) == 0, rep.output
        wait_until(lambda: len(heard) >= 151, 3, "every belt state")
    span = heard.times[-1] - heard.times[0]
    assert span == pytest.approx(1.5, abs=0.15)  # 3 s of bag at rate 2
    stamps = np.array([ns_of(m.header.stamp) for m in heard.messages])
    # one constant shift: the stamps keep their recorded spacing (the belt stays consistent)
    assert set(np.diff(stamps).tolist()) == {20_000_000}
    assert [m.position for m in heard.messages] == pytest.approx([0.01 * k for k in range(151)])
    # and the first message is stamped as captured 5 ms before it was played
    assert heard.times[0] - stamps[0] * 1e-9 == pytest.approx(0.005, abs=0.1)


@pytest.mark.ros
def test_a_bag_from_elsewhere_lists_what_it_does_not_play(
    ros_process, ros_node, spin, tmp_path
) -> None:
    store = par4_typestore()
    store.register(
        get_types_from_msg("std_msgs/Header header\nstring blob\n", "acme_msgs/msg/Blob")
    )
    blob = store.types["acme_msgs/msg/Blob"]
    # an older TrackedObjectArray, elsewhere: the same name, another definition
    old_store = get_typestore(Stores.ROS2_JAZZY)
    old_store.register(get_types_from_msg("std_msgs/Header header\nstring[] ids\n", TRACKED))
    old_frame = old_store.types[TRACKED](header=header(T0), ids=["x"])
    msgs = []
    for k in range(20):
        t = T0 + k * 50_000_000
        msgs.append(("/conveyor/state", t, belt_state(t, 0.025 * k)))
        msgs.append(("/acme/blobs", t, blob(header=header(t), blob="x" * k)))
        # stamps that go back: every fifth belt state is stamped 0.2 s early
        if k % 5 == 4:
            msgs.append(("/conveyor/state", t + 1, belt_state(t - 200_000_000, 0.025 * k)))
        msgs.append(("/tcp_pose_other", t, belt_state(t, 0.0)))
    bag = write_bag(tmp_path / "elsewhere", msgs, store=store)
    old_bag = write_bag(tmp_path / "old", [("/vision/objects", T0, old_frame)], store=old_store)
    node = ros_node("elsewhere_test")
    heard = listen(node, ConveyorState, "/conveyor/state")
    with spin(node):
        rep = play(
            ros_process, bag, "--topics", "conveyor/state", "acme/blobs", "vision/objects",
            "--wait-for-subscribers",
        )  # fmt: skip
        assert wait_exit(rep, 20) == 0, rep.output
        wait_until(lambda: len(heard) >= 24, 3, "every belt state")
    out = rep.output
    assert "/tcp_pose_other (par4_msgs/msg/ConveyorState, 20 messages): not played" in out
    assert "/acme/blobs skipped: type acme_msgs/msg/Blob is unknown to this ROS environment" in out
    assert "/vision/objects is not in the bag" in out
    assert "/conveyor/state: 4 header stamps go back in time: played in log-time order" in out
    assert "replay done: 24 messages" in out
    assert len(heard) == 24
    rep = play(ros_process, old_bag, "--delay", "0", ready=r"replay( ready|: nothing)")
    assert wait_exit(rep, 20) == 1, rep.output
    assert (
        f"/vision/objects skipped: the bag's definition of {TRACKED} differs from the installed"
        in rep.output
    )
    assert f"replay: nothing to play in {old_bag}" in rep.output


@pytest.mark.ros
def test_with_clock_the_stamps_stay_and_the_recorded_time_goes_out_on_clock(
    ros_process, ros_node, spin, tmp_path
) -> None:
    from rosgraph_msgs.msg import Clock

    bag = belt_bag(tmp_path / "clock", seconds=1.0)
    node = ros_node("clock_test")
    heard = listen(node, ConveyorState, "/conveyor/state")
    clock = listen(node, Clock, "/clock")
    with spin(node):
        rep = play(ros_process, bag, "--clock", "--delay", "1", "--wait-for-subscribers")
        assert wait_exit(rep, 20) == 0, rep.output
        wait_until(lambda: len(heard) >= 51, 3, "every belt state")
    stamps = [ns_of(m.header.stamp) for m in heard.messages]
    assert stamps == [T0 + k * 20_000_000 for k in range(51)]  # as recorded
    ticks = [ns_of(c.clock) for c in clock.messages]
    assert len(ticks) >= 80  # 10 ms apart between the messages, and one with each
    assert all(b >= a for a, b in itertools.pairwise(ticks))
    assert ticks[0] >= T0
    assert ticks[-1] == T0 + 1_000_000_000 + 5_000_000  # the last message's log time


def mcap_messages_before_the_damage(path) -> int:
    """Messages the mcap library's own stream reader yields before the file gives out."""
    from mcap.stream_reader import Message, StreamReader

    count = 0
    try:
        for record in StreamReader(str(path)).records:
            count += isinstance(record, Message)
    except Exception:  # the truncation: the library's own error, whichever it is
        pass
    return count


@pytest.mark.ros
@pytest.mark.parametrize("damage", ["truncated", "unclosed", "header only"])
def test_a_damaged_bag_plays_what_can_be_read_and_says_so(ros_process, tmp_path, damage) -> None:
    bag = tmp_path / "damaged"
    rec = BagRecorder(bag, flush_period=0.0)  # a chunk per message: as a recorder killed
    rec.open()
    rec.add_topic("/conveyor/state", "par4_msgs/msg/ConveyorState")
    for k in range(100):
        t = T0 + k * 10_000_000
        rec.write(
            "/conveyor/state",
            t,
            bytes(STORE.serialize_cdr(belt_state(t, 0.005 * k), "par4_msgs/msg/ConveyorState")),
        )
    mcap = bag / "damaged.mcap"
    on_disk = mcap.read_bytes()  # what a recorder killed now would leave: flushed chunks
    rec.close()
    data = mcap.read_bytes()
    if damage == "truncated":
        mcap.write_bytes(data[: len(data) // 2])
    elif damage == "unclosed":  # killed before it could close: no summary, no metadata.yaml
        (bag / "metadata.yaml").unlink()
        mcap.write_bytes(on_disk)
    else:
        mcap.write_bytes(data[:30])
    rep = play(ros_process, bag, "--delay", "0", ready=r"replay( ready|: nothing)")
    code = wait_exit(rep, 20)
    out = rep.output
    if damage == "header only":
        assert code == 1, out
        assert f"{mcap}: truncated at byte" in out
        assert "0 messages could be read" in out
        assert f"replay: nothing to play in {bag}" in out
        return
    assert code == 0, out
    if damage == "truncated":
        assert f"{mcap}: truncated at byte" in out
        assert "not a complete bag" in out
        played = int(out.split("replay done: ")[1].split()[0])
        assert 0 < played < 100, out
        assert played == mcap_messages_before_the_damage(mcap)
    else:
        assert "metadata.yaml is missing (the recorder did not close the bag)" in out
        assert f"{mcap}: ends at byte" in out
        assert "replay done: 100 messages" in out
    assert "messages could be read covering" in out


@pytest.mark.ros
def test_loops_get_new_ids_increasing_stamps_and_a_belt_that_runs_on(
    ros_process, ros_node, spin, tmp_path
) -> None:
    msgs = []
    for k in range(21):  # 1 s: a belt at 0.5 m/s, one object seen in every frame
        t = T0 + k * 50_000_000
        msgs.append(("/conveyor/state", t, belt_state(t, 2.0 + 0.025 * k)))
        msgs.append(("/vision/objects", t + 1, frame(t, "a", -0.8 + 0.025 * k, 2.0 + 0.025 * k)))
    msgs.insert(2, ("/conveyor_sim/truth", T0 + 2, truth(T0, "a", -0.8, 2.0)))
    bag = write_bag(tmp_path / "loop", msgs)
    node = ros_node("loop_test")
    belts = listen(node, ConveyorState, "/conveyor/state")
    frames = listen(node, TrackedObjectArray, "/vision/objects")
    truths = listen(node, ObjectTruth, "/conveyor_sim/truth", EVENTS_QOS)
    with spin(node):
        rep = play(ros_process, bag, "--loop", "--delay", "1", "--wait-for-subscribers")
        wait_until(lambda: len(truths) >= 3, 10, "three loops")
        rep.stop()
    assert "replay stopped on SIGINT" in rep.output
    assert [t.object_id for t in truths.messages[:3]] == ["a", "a~1", "a~2"]
    ids = [f.objects[0].id for f in frames.messages]
    assert ids[:21] == ["a"] * 21
    assert ids[21:42] == ["a~1"] * 21
    stamps = [ns_of(b.header.stamp) for b in belts.messages]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    positions = [b.position for b in belts.messages]
    assert all(b > a for a, b in itertools.pairwise(positions))
    # a loop is the span plus one message interval later, in time and in belt travel
    assert stamps[21] - stamps[20] == pytest.approx(50_000_000, abs=2)  # the span ends at +1 ns
    assert positions[21] - positions[20] == pytest.approx(0.025)
    # latched detections move on with the belt: the truth of loop 1 at its own belt position
    t1 = truths.messages[1]
    assert t1.belt_position == pytest.approx(2.0 + 0.5 + 0.025)  # 1 s + 50 ms at 0.5 m/s
    period = ns_of(t1.header.stamp) - ns_of(truths.messages[0].header.stamp)
    assert period == pytest.approx(1_050_000_000, abs=2)


@pytest.mark.ros
def test_shifted_stamps_keep_detections_consistent_with_the_belt_and_the_truth(
    ros_process, ros_node, spin
) -> None:
    """The planner's latency compensation on the replayed bundled bag: where a detection was at
    its capture stamp plus the belt travel since then (from the replayed conveyor/state at
    those stamps) is where the truth says the object is."""
    belt_start = next(
        m.log_time
        for m in read_bag(BUNDLED, ["/conveyor/state"]).messages
        if STORE.deserialize_cdr(m.data, "par4_msgs/msg/ConveyorState").velocity > 0
    )
    offset = (belt_start - read_bag(BUNDLED, ["/conveyor/state"]).messages[0].log_time) * 1e-9
    node = ros_node("shift_test")
    belts = listen(node, ConveyorState, "/conveyor/state")
    frames = listen(node, TrackedObjectArray, "/vision/objects")
    truths = listen(node, ObjectTruth, "/conveyor_sim/truth", EVENTS_QOS)
    with spin(node):
        rep = play(
            ros_process, BUNDLED, "--start-offset", f"{offset:.3f}", "--wait-for-subscribers"
        )
        wait_until(lambda: len(truths) >= 8, 20, "eight objects")
        rep.stop()
    with belts.lock, frames.lock:
        bt = np.array([ns_of(b.header.stamp) for b in belts.messages]) * 1e-9
        bs = np.array([b.position for b in belts.messages])
        frame_list = list(zip(frames.messages, frames.times, strict=True))
    by_id = {t.object_id: t for t in truths.messages}
    now = bt[-1]
    s_now = bs[-1]
    checked = 0
    for f, received in frame_list:
        t_c = ns_of(f.header.stamp) * 1e-9
        # stamped as captured just now: the recorded 30 ms image latency, plus transport
        assert 0.0 < received - t_c < 0.3, received - t_c
        if not bt[0] <= t_c <= now:
            continue
        s_c = float(np.interp(t_c, bt, bs))
        for o in f.objects:
            # the encoder value latched at capture is the replayed belt's at the capture stamp
            assert o.belt_position == pytest.approx(s_c, abs=1e-6)
            tr = by_id[o.id]
            here = o.position.x + (s_now - s_c)  # belt along +x
            truly = tr.position.x + (s_now - tr.belt_position)
            assert here == pytest.approx(truly, abs=3e-3)  # 0.5 mm detection noise
            assert o.position.y == pytest.approx(tr.position.y, abs=3e-3)
            checked += 1
    assert checked >= 50


def test_playback_schedules_by_log_time_rate_and_offset() -> None:
    msgs = read_bag(BUNDLED, ["/conveyor/state"]).messages[:500]
    plan = Playback(msgs, PlayOptions(rate=4.0, start_offset=1.0), now_ns=10**18)
    items = list(plan)
    assert items[0].message.log_time >= msgs[0].log_time + 10**9
    assert items[0].due == 0.0
    assert items[-1].due == pytest.approx(plan.span / 4.0)
    assert items[0].rewrite.stamp_shift_ns == 10**18 - items[0].message.log_time
    assert all(b.due >= a.due for a, b in itertools.pairwise(items))
    short = list(Playback(msgs, PlayOptions(start_offset=1.0, duration=0.5), now_ns=0))
    begin = msgs[0].log_time + 10**9
    assert [i.message for i in short] == [m for m in msgs if begin <= m.log_time < begin + 5e8]
    assert len(short) == pytest.approx(50, abs=1)  # 0.5 s of a 100 Hz belt
    with pytest.raises(ValueError, match=r"duration = -1\.0 s: must be >= 0"):
        PlayOptions(duration=-1.0)
    with pytest.raises(ValueError, match=r"rate = 0\.0: must be a finite factor > 0"):
        PlayOptions(rate=0.0)
    with pytest.raises(ValueError, match=r"start_offset = -1\.0 s"):
        PlayOptions(start_offset=-1.0)
    assert not math.isnan(plan.loop_travel)
