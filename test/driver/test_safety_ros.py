"""Driver safety through ROS (issue 8): the real driver process, as a user drives it."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from driver_helpers import JOINTS, home_joints
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rosutil import set_parameter, wait_until
from trajectory_msgs.msg import JointTrajectory

from par4_driver.control.execution import ResultCode
from par4_driver.ros.conversions import point_msg
from par4_msgs.action import ExecuteTrajectory


def set_param(node, name: str, value):
    """set_parameters on the driver; returns the SetParametersResult."""
    return set_parameter(node, "par4_driver", name, value)


def transition(node, tid: int) -> bool:
    cli = node.create_client(ChangeState, "par4_driver/change_state")
    assert cli.wait_for_service(timeout_sec=10)
    req = ChangeState.Request()
    req.transition.id = tid
    return cli.call(req, timeout_sec=20).success


def traj(points, names=JOINTS) -> JointTrajectory:
    msg = JointTrajectory()
    msg.joint_names = list(names)
    msg.points = points
    return msg


def small_move(dyn, q_now, dx: float = 0.01, t: float = 0.5) -> JointTrajectory:
    """One point dx metres along x from the pose of ``q_now``, at rest, at time t."""
    X = dyn.kin.pose_from_joints(q_now)
    q1 = dyn.kin.joints_from_pose(X + np.array([dx, 0, 0, 0]))
    return traj([point_msg(q1, np.zeros(4), t=t)])


def test_a_goal_sent_while_inactive_is_refused_and_activation_does_not_jump(driver, dyn):
    """Defects 4 and 13: inactive → enable and goals refused, saying why; activation holds."""
    client = driver(hardware={"fidelity": "ideal"}, with_state=False)
    node = client.node
    assert transition(node, Transition.TRANSITION_DEACTIVATE)
    res = client.call(client.enable)
    assert not res.success, res.message
    assert "inactive" in res.message, res.message
    q0 = client.latest_q()
    r = client.result(client.send(traj([point_msg(q0 + 0.2, np.zeros(4), t=1.0)])))
    assert r.error_code == ResultCode.NOT_ACTIVE
    assert "inactive" in r.error_string
    assert "call enable" not in r.error_string
    n0 = len(client.joint_states)
    assert transition(node, Transition.TRANSITION_ACTIVATE)
    time.sleep(1.5)
    q = np.array([[m.position[m.name.index(n)] for n in JOINTS] for m in client.joint_states[n0:]])
    assert len(q) > 20  # a busy test client receives ~90 of the 250 per second
    assert np.abs(q - q0).max() < 1e-6  # held still: no goal ran, no jump
    r = client.result(client.send(small_move(dyn, q0)))
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string


@pytest.mark.parametrize(
    "names", [["joint_4", "joint_3", "joint_2", "joint_1"], ["a1", "a2", "a3", "a4"]]
)
def test_joint_names_parameter_names_the_chains_everywhere(driver, dyn, names):
    """Defect 6: joint_names[i] is the ROS name of chain i + 1, in goals and joint_states."""
    client = driver(
        hardware={"fidelity": "ideal"}, driver_params={"joint_names": names}, with_state=False
    )
    js = client.joint_states[-1]
    assert list(js.name) == names
    q0 = np.array(js.position)  # chains 1..4
    X = dyn.kin.pose_from_joints(q0)
    q1 = dyn.kin.joints_from_pose(X + np.array([0.02, 0.01, 0, 0]))
    # the goal lists the joints in reverse order, by their configured names
    order = [3, 2, 1, 0]
    msg = traj([point_msg(q1[order], np.zeros(4), t=0.5)], [names[i] for i in order])
    r = client.result(client.send(msg))
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string
    time.sleep(0.3)  # settled (the result comes within the goal tolerance)
    js = client.joint_states[-1]
    got = np.array([js.position[js.name.index(n)] for n in names])
    np.testing.assert_allclose(got, q1, atol=5e-3)  # chains differ by > 0.03 rad here
    r = client.result(client.send(traj([point_msg(q1, np.zeros(4), t=0.5)], JOINTS)))
    if set(names) != set(JOINTS):
        assert r.error_code == ResultCode.INVALID_JOINTS


def test_bad_tolerances_huge_times_and_topic_goals_leave_the_driver_running(driver, dyn):
    """Defects 3 and 8 through the action and the topic: refused, the process survives."""
    client = driver(hardware={"fidelity": "ideal"}, with_state=False)
    q0 = client.latest_q()
    ok = small_move(dyn, q0)
    for field, value in (
        ("path_tolerance", [math.nan] * 4),
        ("path_tolerance", [-0.1] * 4),
        ("goal_tolerance", [0.01, 0.01, math.nan, 0.01]),
        ("goal_time_tolerance", Duration(sec=-1)),
    ):
        r = client.result(client.send(ok, **{field: value}))
        assert r.error_code == ResultCode.INVALID_GOAL, (field, r.error_string)
    huge = traj([point_msg(q0, np.zeros(4))])
    huge.points[0].time_from_start = Duration(sec=2**31 - 1)
    t0 = time.monotonic()
    r = client.result(client.send(huge))
    assert r.error_code == ResultCode.INVALID_GOAL
    assert "max_duration" in r.error_string
    assert time.monotonic() - t0 < 2.0
    pub = client.node.create_publisher(JointTrajectory, "joint_trajectory", 10)
    wait_until(lambda: pub.get_subscription_count() > 0, 10, "driver subscription")
    pub.publish(huge)
    client.process.wait_for_output(r"joint_trajectory rejected \(INVALID_GOAL\)", 10)
    r = client.result(client.send(ok))
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string
    assert client.process.proc.poll() is None


BAD_PARAMETERS = [
    ("update_rate", -5.0),
    ("update_rate", 0.0),
    ("update_rate", 1e9),
    ("joint_states_rate", -1.0),
    ("following_error_limit", -1.0),
    ("max_period", -1.0),
    ("stop_velocity", 0.0),
    ("start_tolerance", math.nan),
    ("hardware.plugin", "nonexistent"),
    ("hardware.noise_std", -1.0),
    ("hardware.noise_std", math.nan),
    ("path_tolerance", math.inf),
    ("max_points", 0),
]


def test_run_time_parameters_are_validated_and_applied_or_refused(driver, dyn):
    """Defect 9: every bad value is refused with a reason; live ones apply; the others say
    they take effect at the next configure."""
    client = driver(hardware={"fidelity": "ideal"}, with_state=False)
    node = client.node
    for name, value in BAD_PARAMETERS:
        res = set_param(node, name, value)
        assert not res.successful, (name, value)
        assert res.reason, (name, value)
    res = set_param(node, "update_rate", 500.0)  # valid, but read at configure
    assert not res.successful
    assert "next configure" in res.reason
    # live: a tighter path tolerance is used by the next goal at once
    assert set_param(node, "path_tolerance", 0.04).successful
    assert set_param(node, "hardware.noise_std", 1e-6).successful
    assert set_param(node, "max_duration", 0.2).successful
    r = client.result(client.send(small_move(dyn, client.latest_q())))
    assert r.error_code == ResultCode.INVALID_GOAL
    assert "max_duration = 0.2" in r.error_string
    assert set_param(node, "max_duration", 600.0).successful
    r = client.result(client.send(small_move(dyn, client.latest_q())))
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string


def test_a_burst_of_goals_gets_an_answer_and_a_result_for_every_goal(driver, dyn):
    """Defect 10: 50 goals sent within ~20 ms: 50 responses, 50 results."""
    client = driver(hardware={"fidelity": "ideal"}, with_state=False)
    q0 = client.latest_q()
    X = dyn.kin.pose_from_joints(q0)
    futures = []
    t0 = time.monotonic()
    for k in range(50):
        q1 = dyn.kin.joints_from_pose(X + np.array([0.0002 * k, 0, 0, 0]))
        goal = ExecuteTrajectory.Goal()
        goal.trajectory = traj([point_msg(q1, np.zeros(4), t=0.2)])
        futures.append(client.action.send_goal_async(goal))
    sent = time.monotonic() - t0
    wait_until(lambda: all(f.done() for f in futures), 30, "50 goal responses")
    handles = [f.result() for f in futures]
    assert all(h.accepted for h in handles)
    results = [h.get_result_async() for h in handles]
    wait_until(lambda: all(f.done() for f in results), 30, "50 results")
    codes = [f.result().result.error_code for f in results]
    assert len(codes) == 50
    assert set(codes) <= {ResultCode.SUCCESSFUL, ResultCode.PREEMPTED}, codes
    # requests that arrive together are validated on several executor threads: the last one
    # sent is not always the last one to reach the loop, but the last to reach it succeeds
    assert ResultCode.SUCCESSFUL in codes
    print(
        f"50 goals sent in {sent * 1e3:.0f} ms: {codes.count(0)} succeeded, "
        f"{codes.count(ResultCode.PREEMPTED)} preempted"
    )


def test_enable_reports_a_fault_still_present_and_failures_are_logged(driver, dyn):
    """Defects 11 and 12: enable fails while the encoder drops out, saying so; the fault and
    the goal it ended are logged once each with code and reason."""
    client = driver(hardware={"fidelity": "servo"}, with_state=False)
    node = client.node
    handle = client.send(small_move(dyn, client.latest_q(), 0.05, 1.0))
    time.sleep(0.3)
    assert set_param(node, "hardware.encoder_dropout", True).successful
    r = client.result(handle)
    assert r.error_code == ResultCode.HARDWARE_ERROR, r.error_string
    res = client.call(client.enable)
    assert not res.success
    assert "encoder dropout" in res.message, res.message
    out = client.process.wait_for_output(r"goal \d+ ended HARDWARE_ERROR: .*encoder dropout", 5)
    assert out
    client.process.wait_for_output(r"control loop fault: hardware read failed", 5)
    assert set_param(node, "hardware.encoder_dropout", False).successful
    wait_until(lambda: client.call(client.enable).success, 5, "enable after the fault")
    wait_until(lambda: len(client.joint_states) > 0, 2, "joint states")
    time.sleep(0.1)
    r = client.result(client.send(small_move(dyn, client.latest_q(), -0.01)))
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string
    text = client.process.output
    assert len([ln for ln in text.splitlines() if "ended HARDWARE_ERROR" in ln]) == 1


def test_a_long_goal_does_not_stall_the_loop(driver, dyn):
    """Defect 14: a 50 000-point goal is handed to the loop without a long period (the node
    validates it before it answers: seconds on a loaded 2-core machine)."""
    client = driver(
        hardware={"fidelity": "ideal"},
        # this machine's own floor has single periods of 25-40 ms (bench_driver's bare loop):
        # the watchdog is set above it, and the loop's command handling is what is checked
        driver_params={"max_period": 0.1, "joint_states_rate": 1000.0},
        with_state=False,
    )
    q0 = client.latest_q()
    X0 = dyn.kin.pose_from_joints(q0)
    n, T = 50_000, 4.0
    t = np.linspace(0.0, T, n)
    w = 2 * np.pi / T
    r = 0.005
    X = np.tile(X0, (n, 1))
    X[:, 0] += r * (1.0 - np.cos(w * t))  # a slow 1 cm out and back in x, from rest to rest
    q = dyn.kin.joints_from_pose(X)
    qd = np.gradient(q, t, axis=0)
    msg = traj([point_msg(q[k], qd[k], t=float(t[k])) for k in range(n)])
    diags: list = []
    client.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    time.sleep(1.5)
    goal = ExecuteTrajectory.Goal()
    goal.trajectory = msg
    fut = client.action.send_goal_async(goal)
    wait_until(fut.done, 60, "goal response")
    handle = fut.result()
    r = client.result(handle, timeout=60)
    assert r.error_code == ResultCode.SUCCESSFUL, r.error_string
    n = len(diags)
    wait_until(lambda: len(diags) >= n + 2, 5, "two more diagnostics")

    def loop_stat(key: str) -> float:
        return max(
            float(kv.value)
            for d in diags
            for st in d.status
            if st.name == "par4_driver: control loop"
            for kv in st.values
            if kv.key == key
        )

    worst, handling = loop_stat("period_max_ms"), loop_stat("command_max_ms")
    slow = loop_stat("commands_slow")
    waits = loop_stat("command_waits")
    print(
        f"50k-point goal (500 parts): longest loop period {worst:.2f} ms, longest command "
        f"handling {handling:.2f} ms, periods with handling > 5 ms: {slow:.0f}, periods in "
        f"which it blocked: {waits:.0f}"
    )
    # the defect: the loop waited in recv for the rest of a plan part (27 ms periods) whenever
    # the node was preempted mid-write. A wait is a voluntary context switch of the loop
    # thread; the wall time of the handling also holds the host's stalls (4 periods > 5 ms in
    # one CI run, none of them a wait), so the waits themselves are counted: none allowed
    assert waits == 0
    assert handling < 50.0
    assert client.process.proc.poll() is None
    assert "missed its deadline" not in client.process.output
    # the goal's intake is reported: request -> hand-over, and the CPU of its check within it
    state = {
        kv.key: kv.value
        for st in diags[-1].status
        if st.name == "par4_driver: state"
        for kv in st.values
    }
    intake = [float(v) for v in state["goal_intake_ms"].split("/")]
    check = [float(v) for v in state["goal_check_cpu_ms"].split("/")]
    assert 0.0 < check[0] <= intake[0]  # one goal: p50 = p90 = max
    assert intake[0] == intake[1] == intake[2]


def test_state_of_home_joint_helpers(dyn):
    """The helpers above move the robot through the IGM: the home joints assemble."""
    _, ok = dyn.kin.assemble(home_joints(dyn))
    assert ok.all()
