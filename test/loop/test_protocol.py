"""The node ↔ loop protocol (loop/protocol.py) and its two ends (loop/process.py).

Messages round-trip through their wire form and pickle; the event pipe never blocks and drops
only joint states; the command reader hands out whole commands only; the loop answers each
command as the protocol says, inactive and active; and one real loop process runs a goal.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import pickle
import socket
import struct
import threading
import time

import numpy as np
import pytest

from par4_driver.control.controller import ControllerParams, GoalStatus, Mode
from par4_driver.control.execution import GoalRejected, JointTrajectoryPlan, ResultCode
from par4_driver.control.outcomes import CommandResult, Outcome
from par4_driver.errors import HardwareError, Par4Error
from par4_driver.loop import protocol as pr
from par4_driver.loop.process import LoopClient, LoopSpec, _CommandReader, _EventPipe, _Loop
from par4_driver.model.config import default_config_path

PLAN = JointTrajectoryPlan(
    np.array([0.0, 0.1]), np.zeros((2, 4)), None, None, None, outputs=[(0.05, "vacuum", True)]
)
#: one instance of every message, with fields of the types the two ends send
SAMPLES: list[pr.Message] = [
    pr.Activate(),
    pr.Deactivate(),
    pr.Shutdown(),
    pr.Enable(),
    pr.Reset(),
    pr.Stop("stop service"),
    pr.Home([0.1, 0.2, 0.3, 0.4]),
    pr.Stage(0, 250, {"t": np.arange(3.0)}),
    pr.Submit(None, 12.5),
    pr.Submit(PLAN, 3.0),
    pr.Cancel(7),
    pr.SetParams(ControllerParams(path_tolerance=0.02)),
    pr.Inject({"stall_axis": 2}),
    pr.Status(),
    pr.Ok(pr.ModeResult(CommandResult(Outcome.IN_FAULT, "in fault (x)"), Mode.FAULT)),
    pr.Ok(pr.Submitted(3, 101.25)),
    pr.Ok(),
    pr.Err("GoalRejected", -9, "driver is fault"),
    pr.JointStateEvent(123, [0.1] * 4, [0.0] * 4, [1.5] * 4),
    pr.OutputEvent(124, "vacuum", True, 0.05),
    pr.FeedbackEvent(3, ([0.0] * 4, [0.0] * 4, [0.0] * 4), ([0.0] * 4,) * 3, 0.5),
    pr.GoalDoneEvent(3, "succeeded", 0, "", [0.0] * 4, [0.0] * 4, 100.0),
    pr.LogEvent("warning", "goal 3 ended PREEMPTED"),
    pr.ExitEvent(-9),
]


def same(a: object, b: object) -> bool:
    """Dataclass equality that compares numpy arrays by value."""
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        return all(
            same(getattr(a, f.name), getattr(b, f.name))
            for f in dataclasses.fields(a)  # type: ignore[arg-type]
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)  # type: ignore[arg-type]
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


def all_message_classes() -> set[type]:
    out, todo = set(), [pr.Message]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            todo.append(sub)
            if getattr(pr, sub.__name__, None) is sub:  # not the class dataclass(slots) replaced
                out.add(sub)
    return out - {pr.Command, pr.Event}


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_every_message_round_trips_through_its_wire_form_and_pickle(msg) -> None:
    wire = pr.encode(msg)
    assert type(wire) is tuple
    assert wire[0] == msg.TAG
    back = pr.decode(pickle.loads(pickle.dumps(wire, protocol=pickle.HIGHEST_PROTOCOL)))
    assert type(back) is type(msg)
    assert same(back, msg)
    assert same(pickle.loads(pickle.dumps(msg)), msg)  # the dataclass itself pickles too


def test_every_message_class_is_on_the_wire_with_its_own_tag() -> None:
    classes = all_message_classes()
    assert {type(m) for m in SAMPLES} == classes  # a new message needs a sample here
    tags = [cls.TAG for cls in classes]
    assert len(set(tags)) == len(tags)
    for cls in classes:
        assert cls.__dataclass_params__.frozen is False  # cheap __init__ (module docstring)
        assert hasattr(cls, "__slots__")


def test_an_unknown_tag_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown loop message tag 'jump'"):
        pr.decode(("jump", 1))


def test_commands_that_need_an_active_loop_say_so() -> None:
    needs = {cls.__name__ for cls in all_message_classes() if getattr(cls, "NEEDS_ACTIVE", False)}
    assert needs == {"Enable", "Reset", "Home", "Submit"}


# ---- the two pipe ends ------------------------------------------------------------------------


def test_the_event_pipe_drops_joint_states_and_keeps_the_rest_in_order() -> None:
    reader, writer = mp.Pipe(duplex=False)
    pipe = _EventPipe(writer)
    js = pr.JointStateEvent(1, [0.0] * 4, [0.0] * 4, [0.0] * 4)
    n = 0
    while not pipe.backlog:  # fill the pipe until a write does not fit
        pipe.put(pr.LogEvent("info", f"line {n}"))
        n += 1
    pipe.put(js)  # dropped, never queued: a newer one follows within ms
    pipe.put(pr.LogEvent("info", "after"))
    assert pipe.dropped == 1
    assert [pr.decode(w).text for w in pipe.backlog][-1] == "after"
    got = []
    while len(got) < n + 1:
        while reader.poll(0.2):
            got.append(pr.decode(reader.recv()))
        pipe.flush()
    assert [e.text for e in got] == [f"line {k}" for k in range(n)] + ["after"]
    with pytest.raises(ValueError, match="exceeds PIPE_BUF"):
        pipe.put(pr.LogEvent("info", "x" * 10_000))
    pipe.close()


def test_the_command_reader_hands_out_whole_commands_only() -> None:
    node, loop = mp.Pipe()
    reader = _CommandReader(loop)
    assert reader.take() == []
    data = pickle.dumps(pr.encode(pr.Home([0.1, 0.2, 0.3, 0.4])))
    frame = struct.pack("!i", len(data)) + data
    sock = socket.socket(fileno=os.dup(node.fileno()))
    sock.sendall(frame[:7])  # the node preempted in the middle of a command
    assert reader.take() == []
    sock.sendall(frame[7:])
    node.send(pr.encode(pr.Cancel(4)))  # and one more, written as the node does
    assert reader.take() == [pr.Home([0.1, 0.2, 0.3, 0.4]), pr.Cancel(4)]
    sock.close()
    node.close()
    with pytest.raises(EOFError):
        reader.take()


# ---- the loop's answers (in this process, no clock) ------------------------------------------


@pytest.fixture
def loop():
    node_cmd, loop_cmd = mp.Pipe()
    evt_r, evt_w = mp.Pipe(duplex=False)
    spec = LoopSpec(str(default_config_path()), "mock", {"fidelity": "ideal"}, ControllerParams())
    lp = _Loop(spec, loop_cmd, _EventPipe(evt_w))
    lp.node_cmd, lp.evt_r = node_cmd, evt_r
    yield lp
    lp.events.close()


def reply(lp: _Loop, cmd: pr.Command, now: float = 1.0) -> pr.Message:
    lp._reply(cmd, now)
    return pr.decode(lp.node_cmd.recv())


def test_an_inactive_loop_refuses_what_needs_it_with_its_outcome(loop) -> None:
    err = reply(loop, pr.Submit(PLAN, 1.0))
    assert err == pr.Err("GoalRejected", int(ResultCode.NOT_ACTIVE), err.message)
    assert "inactive (lifecycle)" in err.message
    enable = reply(loop, pr.Enable()).value
    assert enable.result.outcome is Outcome.INACTIVE
    assert enable.mode is Mode.DISABLED
    assert reply(loop, pr.Home([0.0] * 4)).value.outcome is Outcome.INACTIVE
    assert reply(loop, pr.Status()).value["mode"] == "disabled"
    assert reply(loop, pr.Deactivate()) == pr.Ok()  # nothing to stop
    assert loop.running
    assert reply(loop, pr.Shutdown()) == pr.Ok()
    assert not loop.running


def test_an_active_loop_answers_each_command_as_the_protocol_says(loop) -> None:
    res = reply(loop, pr.Activate()).value
    assert res == CommandResult(Outcome.DONE)
    assert loop.active
    ok = reply(loop, pr.Enable()).value
    assert (ok.result.ok, ok.mode) == (True, Mode.IDLE)
    q0 = loop.ctl.desired[0]
    plan = JointTrajectoryPlan(np.array([0.0, 0.2]), np.vstack([q0, q0]), None, None, None)
    plan.start_now = True
    sub = reply(loop, pr.Submit(plan, 1.0)).value
    assert isinstance(sub, pr.Submitted)
    assert sub.goal_id in loop.goals
    assert reply(loop, pr.Cancel(sub.goal_id)) == pr.Ok()
    assert reply(loop, pr.Stop("test")).value in (Mode.IDLE, Mode.STOPPING)
    assert reply(loop, pr.Inject({"stall_axis": 1})) == pr.Ok()
    assert loop.hw.params.stall_axis == 1
    err = reply(loop, pr.Inject({"kp": 1.0}))
    assert err.kind == HardwareError.__name__
    assert "cannot change at run time" in err.message
    home = reply(loop, pr.Home([0.0] * 4)).value
    assert home.outcome in (Outcome.DONE, Outcome.BUSY)
    assert reply(loop, pr.SetParams(ControllerParams(goal_tolerance=0.01))) == pr.Ok()
    assert loop.ctl.params.goal_tolerance == 0.01
    # deactivation waits for the controlled stop: answered later (deferred)
    loop._reply(pr.Deactivate(), 2.0)
    assert loop.deferred is not None
    assert not loop.node_cmd.poll(0.05)
    loop._finish_deferred(5.0)
    assert pr.decode(loop.node_cmd.recv()) == pr.Ok()
    assert not loop.active


# ---- a real loop process ---------------------------------------------------------------------


def test_a_loop_process_runs_a_goal_and_reports_it_with_typed_events() -> None:
    events: list[pr.Event] = []
    spec = LoopSpec(
        str(default_config_path()),
        "mock",
        {"fidelity": "ideal"},
        ControllerParams(),
        # the watchdog is tested on its own (test_driver_ros); here a host stall of 22.9 ms
        # (this VM's host preempts it) tripped the default 20 ms and aborted the goal
        max_period=0.2,
        realtime_priority=0,
    )
    client = LoopClient(spec, events.append)
    try:
        assert client.call(pr.Activate()).ok
        t_end = time.monotonic() + 5.0
        while not any(isinstance(e, pr.JointStateEvent) for e in events):
            assert time.monotonic() < t_end, "no joint state from the loop"
            time.sleep(0.01)
        js = next(e for e in events if isinstance(e, pr.JointStateEvent))
        q0 = np.asarray(js.position)
        q1 = q0 + np.array([0.0, 0.0, 0.0, 0.02])
        t = np.linspace(0.0, 0.3, 31)
        s = (1 - np.cos(np.pi * t / t[-1])) / 2
        plan = JointTrajectoryPlan(
            t, q0 + np.outer(s, q1 - q0), None, None, None, outputs=[(0.1, "vacuum", True)]
        )
        plan.start, plan.start_now = time.monotonic(), True
        goal = client.submit(plan, time.monotonic())
        assert goal.done.wait(5.0)
        assert goal.status is GoalStatus.SUCCEEDED, goal.message
        assert goal.code is ResultCode.SUCCESSFUL
        assert goal.started_at is not None
        outs = [e for e in events if isinstance(e, pr.OutputEvent)]
        assert [(o.name, o.value) for o in outs] == [("vacuum", True)]
        assert outs[0].time_from_start == pytest.approx(0.1, abs=0.01)
        mode_result = client.call(pr.Enable())
        assert mode_result.result.ok
        assert mode_result.mode is Mode.IDLE
        assert client.call(pr.Stop("test")) is Mode.IDLE  # at rest: nothing to stop
        assert client.call(pr.Status())["goal_ends"] == {"SUCCESSFUL": 1}
        with pytest.raises(Par4Error, match="cannot change at run time"):
            client.call(pr.Inject({"kp": 1.0}))
        far = JointTrajectoryPlan(
            np.array([0.0]), (q0 + 1.0)[None], None, None, None, start_now=True
        )
        far.start = time.monotonic()
        with pytest.raises(GoalRejected) as err:  # 1 rad away: refused by the loop's check
            client.submit(far, time.monotonic())
        assert err.value.code in (ResultCode.DISCONTINUOUS_START, ResultCode.LIMIT_VIOLATED)
    finally:
        client.close()
    assert client.exitcode == 0
    assert not any(isinstance(e, pr.ExitEvent) for e in events)  # asked to end: no exit event


def test_a_loop_process_that_dies_sends_an_exit_event_and_aborts_its_goals() -> None:
    events: list[pr.Event] = []
    got_exit = threading.Event()

    def on_event(e: pr.Event) -> None:
        events.append(e)
        if isinstance(e, pr.ExitEvent):
            got_exit.set()

    spec = LoopSpec(str(default_config_path()), "mock", {"fidelity": "ideal"}, ControllerParams())
    client = LoopClient(spec, on_event)
    client.process.kill()
    assert got_exit.wait(10.0)
    assert next(e for e in events if isinstance(e, pr.ExitEvent)).exitcode == -9
    with pytest.raises(Par4Error, match="not running"):
        client.call(pr.Status())
    client.close()


def test_a_slow_reader_gets_every_joint_state_in_order() -> None:
    """joint_states is a record (the world judges releases on it, bags keep it): a node that
    falls 300 ms behind (a goal being validated holds its process) still publishes every joint
    state of the backlog, in order, not only the newest (that left holes of 176-328 ms)."""
    events: list[pr.Event] = []
    slow_until = [0.0]

    def on_event(e: pr.Event) -> None:
        if time.monotonic() < slow_until[0]:
            time.sleep(0.3)  # one handler call holds the reader 300 ms
            slow_until[0] = 0.0
        events.append(e)

    spec = LoopSpec(
        str(default_config_path()),
        "mock",
        {"fidelity": "ideal"},
        ControllerParams(),
        realtime_priority=0,
    )
    client = LoopClient(spec, on_event)
    try:
        assert client.call(pr.Activate()).ok
        time.sleep(0.3)
        slow_until[0] = time.monotonic() + 1.0
        time.sleep(1.0)
    finally:
        client.close()
    stamps = np.array([e.stamp_ns for e in events if isinstance(e, pr.JointStateEvent)]) * 1e-9
    assert stamps.size > 150
    gaps = np.diff(stamps)
    assert gaps.min() > 0  # in order
    assert gaps.max() < 0.05, f"a {gaps.max() * 1e3:.0f} ms hole in the joint states"
