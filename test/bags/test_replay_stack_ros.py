"""The key one: the bundled bag replayed into driver (ideal mock) + planner + the world in replay
mode. The world judges the replayed objects as its own; the planner's ledger must agree with it
per object, and nearly every object must be placed. No state node: nothing here reads tcp_pose,
and it took a third of a core of this loaded machine (test_state_ros and the demo run it)."""

from __future__ import annotations

import time

import pytest
from bagtest import BUNDLED, wait_exit
from rosutil import wait_until
from stackutil import explain, ledger, stack_params

from par4_msgs.msg import PickEvent, WorldOutcome
from par4_planner.bags.reader import read_bag
from par4_planner.ros.qos import EVENTS_QOS


@pytest.mark.ros
def test_the_bundled_bag_replayed_into_the_stack_is_picked_and_judged(
    ros_process, ros_node, spin, tmp_path
) -> None:
    bag = read_bag(BUNDLED)
    assert bag.problems == []
    n_messages = len(bag.messages)
    bag.messages = [m for m in bag.messages if m.topic == "/conveyor_sim/truth"]
    ids = {
        bag.typestore.deserialize_cdr(m.data, "par4_msgs/msg/ObjectTruth").object_id
        for m in bag.messages
    }
    assert len(ids) == 150
    # the world of test_stack_ros (joint-state gaps up to 50 ms judged), fed by the replay
    pf = stack_params(tmp_path, "ideal", {"source": "replay"})
    driver = ros_process("driver", params_file=pf, ready=r"active: control loop running")
    planner = ros_process("planner", params_file=pf, ready=r"picking resumes", timeout=60)
    # The world only judges here (the bag has the belt and the camera); in a cell the physics
    # it stands for takes no CPU from the robot's computer: nice 10 (its 35 % of a core took
    # turns with the driver's goal checks on this machine's two shared cores)
    sim = ros_process(
        "conveyor_sim", params_file=pf, ready=r"conveyor_sim ready: source replay", nice=10
    )
    node = ros_node("replay_stack_test")
    events: list[PickEvent] = []
    outcomes: list[WorldOutcome] = []
    node.create_subscription(PickEvent, "pick_events", events.append, EVENTS_QOS)
    node.create_subscription(WorldOutcome, "conveyor_sim/outcomes", outcomes.append, EVENTS_QOS)
    with spin(node):
        replay = ros_process(
            "replay",
            args=[str(BUNDLED), "--delay", "2", "--wait-for-subscribers"],
            ready=r"replay ready",
        )
        assert wait_exit(replay, 120) == 0, replay.output
        assert f"replay done: {n_messages} messages" in replay.output
        # the last objects pass the world's end 3 s after their arrival: in the bag already
        wait_until(lambda: len({o.object_id for o in outcomes}) >= len(ids) - 1, 15, "verdicts")
        time.sleep(1.0)
    book = ledger(events, outcomes)
    print(book.summary())
    # the story of every object not placed or not agreed on, for the failure messages
    odd = sorted({o for o, v in book.world.items() if v != "placed"} | set(book.disagree))
    story = (
        explain(events, outcomes, odd)
        + "\n"
        + "\n".join(
            line
            for p in (driver, planner, sim)
            for line in p.output.splitlines()
            if "WARN" in line or "ERROR" in line or "vacuum" in line
        )
    )
    print(story)
    assert set(book.world) <= ids, set(book.world) - ids
    # This VM's host stalls the machine for 150-330 ms now and then (a bare SCHED_FIFO loop
    # misses its deadlines by as much, bench_driver): the loop then reads no joint state for
    # that long, and a release inside such a gap cannot be seen by the world, which calls it
    # dropped, "where is unknown": a judge without evidence, not a pick the stack failed.
    # Counted apart, at most 2 of 150 (none since the driver stopped dropping the joint
    # states of a backlog, which made 4-5 of them in every run); every other one is placed.
    # A grasp in such a gap is not judged either, and the object passes "unpicked" with the
    # blind switch in its verdict: counted with them.
    unseen = {
        o.object_id
        for o in outcomes
        if ("no joint state" in o.reason and "unknown" in o.reason)
        or "could not be judged" in o.reason
    }
    print(f"releases and grasps the world could not see (joint-state gaps): {sorted(unseen)}")
    assert len(unseen) <= 2, sorted(unseen)
    # Counted apart too, at most 2: objects whose cycle the driver refused as starting late
    # (LATE_START: the loop woke past the 2 ms start tolerance at its start, a host stall) and
    # that were missed, not fitted in again before they left the window.
    late = {
        e.object_id
        for e in events
        if "LATE_START" in e.reason and book.world.get(e.object_id) != "placed"
    }
    print(f"objects lost to a late start: {sorted(late)}")
    assert len(late) <= 2, f"{sorted(late)}\n{story}"
    assert book.placed + len(unseen | late) >= 0.99 * len(ids), f"{book.summary()}\n{story}"
    # the ledger balances, and agrees with the world per object
    assert book.seen == set(book.final), book.seen ^ set(book.final)
    assert book.disagree == [], story
    assert len(set(book.wrong) - unseen) <= 1, book.wrong
