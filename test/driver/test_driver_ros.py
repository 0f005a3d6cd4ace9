"""Driver and state node as real processes: lifecycle, cycles, rejections, splice, stop, faults."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest
from driver_helpers import (
    JOINTS,
    PICK,
    PLACE,
    DriverClient,
    adept_from_home,
    home_joints,
    output,
    params_file,
    trajectory_msg,
)
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rosutil import set_parameter, spinning, wait_until
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from par4_driver.control.execution import ResultCode
from par4_driver.ros.conversions import point_msg
from par4_planner.motion.cycle import Law, MoveOptions, plan_move


def test_lifecycle_transitions(ros_process, ros_node, tmp_path) -> None:
    pf = params_file(tmp_path, {"auto_start": False})
    proc = ros_process("driver", params_file=pf)
    node = ros_node("lifecycle_test")
    get = node.create_client(GetState, "par4_driver/get_state")
    change = node.create_client(ChangeState, "par4_driver/change_state")
    states: list[JointState] = []
    node.create_subscription(JointState, "joint_states", states.append, 50)
    with spinning(node):
        assert get.wait_for_service(timeout_sec=20)

        # A response can be lost when the service is discovered before its reply path is
        # matched (a known DDS start-up race): retry the idempotent query, and confirm a
        # transition whose reply was lost by querying the state.
        def state() -> str:
            for _ in range(4):
                res = get.call(GetState.Request(), timeout_sec=5)
                if res is not None:
                    return res.current_state.label
            raise TimeoutError("get_state never answered")

        goal_state = {
            Transition.TRANSITION_CONFIGURE: "inactive",
            Transition.TRANSITION_ACTIVATE: "active",
            Transition.TRANSITION_DEACTIVATE: "inactive",
            Transition.TRANSITION_CLEANUP: "unconfigured",
        }

        def transition(tid: int) -> bool:
            req = ChangeState.Request()
            req.transition.id = tid
            res = change.call(req, timeout_sec=10)
            return res.success if res is not None else state() == goal_state[tid]

        assert state() == "unconfigured"
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert state() == "inactive"
        assert not states  # nothing is published before activation
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert state() == "active"
        wait_until(lambda: len(states) > 20, 10, "joint_states while active")
        assert transition(Transition.TRANSITION_DEACTIVATE)
        t_off = node.get_clock().now().nanoseconds * 1e-9
        assert state() == "inactive"
        proc.wait_for_output(r"configured: robot 'par4'", 1)
        assert transition(Transition.TRANSITION_CLEANUP)
        assert state() == "unconfigured"
        time.sleep(0.3)  # asserting an absence: give a late message time to show up
        late = [m for m in states if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > t_off]
        assert late == []  # publication stopped with the loop

        # unconfigured, the services answer and say why; a second life cycle works
        stop = node.create_client(Trigger, "par4_driver/stop")
        assert stop.wait_for_service(timeout_sec=10)
        res = None
        for _ in range(3):  # a new client's first reply can be lost (see state())
            res = res or stop.call(Trigger.Request(), timeout_sec=5)
        assert res is not None
        assert not res.success
        assert "not configured" in res.message
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert transition(Transition.TRANSITION_ACTIVATE)
        n = len(states)
        wait_until(lambda: len(states) > n + 20, 10, "joint_states after re-activation")
        assert proc.proc.poll() is None, proc.output


def test_a_dead_loop_process_is_reported_and_work_refused(
    ros_process, ros_node, tmp_path, dyn
) -> None:
    """The control loop process dies (killed): the node says so, keeps running, refuses work."""
    pf = params_file(tmp_path, {"auto_start": True}, {"fidelity": "ideal"})
    proc = ros_process("driver", params_file=pf, ready=r"active: control loop running")
    pid = int(proc.wait_for_output(r"control loop process (\d+)", 5).group(1))
    node = ros_node("dead_loop_test")
    client = DriverClient(node)
    with spinning(node):
        client.wait_ready()
        a, b = adept_from_home(dyn)
        # a first goal works (and completes the DDS discovery of the action's reply paths)
        res = client.result(client.send(trajectory_msg(a.samples)))
        assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
        os.kill(pid, signal.SIGKILL)
        proc.wait_for_output(r"control loop process exited unexpectedly \(code -9\)", 10)
        res = client.result(client.send(trajectory_msg(b.samples)))
        assert res.error_code == ResultCode.HARDWARE_ERROR
        assert "not running" in res.error_string
        stop = client.call(client.stop)
        assert not stop.success
        assert "not running" in stop.message
        assert proc.proc.poll() is None  # the node itself is alive


def test_unknown_plugin_fails_configure_with_names(ros_process, tmp_path) -> None:
    pf = params_file(tmp_path, hardware={"plugin": "ethercat_imaginary"})
    proc = ros_process("driver", params_file=pf)
    line = proc.wait_for_output(r"configure failed", 20)
    assert "ethercat_imaginary" in line.string
    assert "installed: ['mock']" in line.string


def test_bad_plugin_parameter_fails_configure(ros_process, tmp_path) -> None:
    pf = params_file(tmp_path, hardware={"fidelity": "perfect"})
    proc = ros_process("driver", params_file=pf)
    line = proc.wait_for_output(r"configure failed", 20)
    assert "'perfect'" in line.string


def now_s(client) -> float:
    """The test node's ROS time [s]."""
    return client.node.get_clock().now().nanoseconds * 1e-9


def _path_error(client, dyn, moves, start_times) -> float:
    """Largest distance of the received tcp_pose positions to the planned Cartesian paths."""
    dense = np.vstack([m.trajectory.sample(1e-5).X[:, :3] for m in moves])
    pts = np.array(
        [
            [p.pose.position.x, p.pose.position.y, p.pose.position.z]
            for p in client.poses
            if p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 >= start_times[0]
        ]
    )
    assert len(pts) > 20, "no tcp_pose received during the motion"
    d = np.empty(len(pts))
    for k in range(0, len(pts), 256):
        chunk = pts[k : k + 256]
        d[k : k + 256] = np.min(np.linalg.norm(chunk[:, None, :] - dense[None], axis=2), axis=1)
    return float(d.max())


@pytest.mark.parametrize("fidelity", ["ideal", "servo"])
def test_adept_cycle_through_action(driver, dyn, fidelity) -> None:
    client = driver(hardware={"fidelity": fidelity})
    a, b = adept_from_home(dyn)
    t0 = client.node.get_clock().now().nanoseconds * 1e-9
    res = client.result(client.send(trajectory_msg(a.samples)))
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
    t_send = client.node.get_clock().now().nanoseconds * 1e-9
    res = client.result(client.send(trajectory_msg(b.samples)))
    t_done = client.node.get_clock().now().nanoseconds * 1e-9
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
    # no stamp: it started when the driver took it (ROS time), between sending and the result
    started = res.actual_start.sec + res.actual_start.nanosec * 1e-9
    assert t_send < started < t_done - b.duration + 0.01
    # 50 Hz feedback during a 0.12 s move; the feedback topic is not ordered with the result
    # (under load the result came first, one feedback in)
    wait_until(lambda: len(client.feedback) >= 2, 5, "feedback of the move")
    fb = client.feedback[-1]
    assert list(fb.joint_names) == JOINTS
    assert 0.0 < fb.progress <= 1.0
    wait_until(lambda: len(client.poses) > 0, 5, "tcp_pose")
    # joint_states reach the test a little after the result: wait for the one at the end
    wait_until(
        lambda: np.abs(client.latest_q() - b.samples.q[-1]).max() < 2e-3,
        5,
        "joint_states at the goal",
    )
    max_err_deg = math.degrees(max(res.max_following_error))
    err = _path_error(client, dyn, [a, b], [t0])
    # SUCCESSFUL already means every sample stayed within the path tolerance (0.05 rad)
    assert max_err_deg <= math.degrees(0.05)
    if fidelity == "ideal":
        assert err <= 1e-4  # tcp_pose on the planned path within 0.1 mm
    else:
        # A late control period makes the drive hold its set-point (error ~ j dt³/6): on a
        # loaded machine that dominates. bench_driver.py measures the 0.2 deg target (thesis
        # prototype: 0.18 deg) with the machine otherwise idle.
        assert err <= 0.01


def test_every_invalid_goal_is_rejected_with_its_code(driver, dyn) -> None:
    client = driver(hardware={"fidelity": "ideal"})
    q0 = home_joints(dyn)

    def traj(points, names=JOINTS) -> JointTrajectory:
        msg = JointTrajectory()
        msg.joint_names = list(names)
        msg.points = points
        return msg

    good = [point_msg(q0, np.zeros(4), t=0.1), point_msg(q0 + 0.01, np.zeros(4), t=0.3)]
    nan = [point_msg(q0, t=0.1), point_msg(np.array([q0[0], np.nan, q0[2], q0[3]]), t=0.2)]
    back = [point_msg(q0, t=0.2), point_msg(q0 + 0.01, t=0.1)]
    far = [point_msg(q0 + np.array([0, 0, 3.0, 0]), t=0.5)]
    jump = [point_msg(q0 + 0.2, np.zeros(4), t=0.0), point_msg(q0 + 0.2, np.zeros(4), t=0.5)]
    cases = [
        (traj(good, ["joint_1", "joint_2", "joint_3", "elbow"]), ResultCode.INVALID_JOINTS, ()),
        (traj(good, ["joint_1", "joint_1", "joint_3", "joint_4"]), ResultCode.INVALID_JOINTS, ()),
        (traj([]), ResultCode.INVALID_GOAL, ()),
        (traj(nan), ResultCode.INVALID_GOAL, ()),
        (traj(back), ResultCode.NON_MONOTONIC_TIME, ()),
        (traj(far), ResultCode.LIMIT_VIOLATED, ()),
        (traj(jump), ResultCode.DISCONTINUOUS_START, ()),
        (traj(good), ResultCode.INVALID_GOAL, (output(0.1, "laser", True),)),
    ]
    for msg, code, outs in cases:
        res = client.result(client.send(msg, outs))
        assert res.error_code == code, (code.name, res.error_string)
        assert res.error_string
    old = traj(good)
    ns = client.node.get_clock().now().nanoseconds - 5 * 10**9
    old.header.stamp.sec, old.header.stamp.nanosec = ns // 10**9, ns % 10**9
    res = client.result(client.send(old))
    assert res.error_code == ResultCode.OLD_HEADER_TIMESTAMP, res.error_string
    # the driver kept running and still executes a valid goal
    res = client.result(client.send(traj(good)))
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string


def test_new_goal_splices_without_jump(driver, dyn) -> None:
    client = driver(
        hardware={"fidelity": "ideal"},
        driver_params={"joint_states_rate": 1000.0, "blend_time": 0.15},
    )
    a, _ = adept_from_home(dyn)
    res = client.result(client.send(trajectory_msg(a.samples)))
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
    # a slow first move (5 m/s², 0.65 s), so the second goal surely arrives while it runs: the
    # driver validates a goal before it reaches the loop (about 20 ms alone, but 60-280 ms were
    # measured here with joint_states at 1 kHz in the same process; at 20 m/s², 0.32 s, the
    # second goal sometimes came after the first had ended)
    b = plan_move(
        dyn.config, PICK, PLACE, MoveOptions(law=Law.TIME_OPTIMAL, a_max=5.0), dynamics=dyn
    )
    # a different goal from PICK to a new place, starting "now" (t = 0): it must splice (at
    # 50 m/s² and with a 150 ms blend: a plan at the drives' peak torque leaves no room for the
    # splice correction, and the driver refuses it, see test_a_splice_beyond_the_torque_limit)
    other = plan_move(
        dyn.config,
        PICK,
        np.array([0.0, 0.2, -0.6, 0.3]),
        MoveOptions(law=Law.TIME_OPTIMAL, a_max=50.0),
        dynamics=dyn,
    )
    other_msg = trajectory_msg(other.samples)
    # timed by the clock, not by feedback (which a loaded test process receives late)
    start = now_s(client) + 0.3
    first = client.send(trajectory_msg(b.samples, start_delay=0.3, node=client.node))
    wait_until(
        lambda: now_s(client) >= start + 0.15 * b.duration, 5, "first goal under way", poll=5e-4
    )
    n0 = len(client.joint_states)
    sent = now_s(client) - start
    second = client.send(other_msg)
    answered = now_s(client) - start
    res1 = client.result(first)
    res2 = client.result(second)
    assert res1.error_code == ResultCode.PREEMPTED, (
        f"the second goal, sent {sent:.3f} s and accepted {answered:.3f} s after the first's "
        f"start, found it over ({b.duration:.3f} s): {res2.error_string}"
    )
    assert res2.error_code == ResultCode.SUCCESSFUL, res2.error_string
    js = client.joint_states[max(n0 - 50, 0) :]
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in js])
    q = np.array([[m.position[m.name.index(n)] for n in JOINTS] for m in js])
    qd = np.array([[m.velocity[m.name.index(n)] for n in JOINTS] for m in js])
    dt = np.diff(t)
    ok = dt > 2e-4
    # position: no step larger than the speed allows; velocity: no step beyond the accel limit
    assert np.max(np.abs(np.diff(q, axis=0))[ok] / dt[ok, None]) <= 1.2 * np.abs(qd).max() + 0.5
    accel = np.abs(np.diff(qd, axis=0))[ok] / dt[ok, None]
    # a velocity jump of even 6 rad/s between two 1 ms samples would read 6000 rad/s²; the
    # spliced motion itself may add its correction to the trajectory's own acceleration
    assert accel.max() <= 2 * dyn.config.joint_limits.acceleration_max
    wait_until(
        lambda: np.abs(client.latest_q() - other.samples.q[-1]).max() < 2e-3,
        5,
        "joint_states at the spliced goal's end",
    )


def test_stop_from_full_speed_respects_jerk_and_torque(driver, dyn) -> None:
    client = driver(hardware={"fidelity": "servo"})
    a, _ = adept_from_home(dyn)
    client.result(client.send(trajectory_msg(a.samples)))
    # at 50 m/s² the move lasts ~0.2 s: a service call that a loaded test machine delivers tens
    # of ms late still finds it at speed (several rad/s)
    b = plan_move(dyn.config, PICK, PLACE, MoveOptions(a_max=50.0), dynamics=dyn)
    # a first call matches the service's reply path (DDS discovery): the timed call is fast
    assert client.call(client.stop).success  # at rest: nothing to stop, harmless
    k_peak = int(np.argmax(np.abs(b.samples.qd).max(axis=1)))

    def stamp(m) -> float:
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    def stop_at_speed() -> list | None:
        """Start b 0.5 s from now, stop it at its fastest instant; the joint states from the
        stop on, or None when this process stalled (its threads starved for up to 0.5 s on
        this machine, before this session too: no joint state received around the stop, or
        the stop call sent after the move ended): an observer gap, not a driver fault."""
        start = client.node.get_clock().now().nanoseconds * 1e-9 + 0.5
        handle = client.send(trajectory_msg(b.samples, start_delay=0.5, node=client.node))
        t_stop = start + b.samples.t[k_peak] - 0.004  # the service call takes a few ms
        now = client.node.get_clock().now().nanoseconds * 1e-9
        time.sleep(max(t_stop - now - 0.003, 0.0))  # then poll: no half second of polling
        wait_until(
            lambda: client.node.get_clock().now().nanoseconds * 1e-9 >= t_stop,
            5,
            "the fastest instant",
            poll=2e-4,
        )
        assert client.call(client.stop).success
        res = client.result(handle)
        if res.error_code == ResultCode.SUCCESSFUL:
            print("retry: the stop call left after the move had ended")
            return None  # this process stalled
        assert res.error_code == ResultCode.STOPPED, res.error_string
        assert "stop service" in res.error_string
        # the test process may lag behind 1 kHz joint_states: select by stamp, not arrival
        wait_until(lambda: stamp(client.joint_states[-1]) > t_stop + 0.4, 10, "states after")
        if not any(abs(stamp(m) - t_stop) <= 0.003 for m in client.joint_states):
            print("retry: no joint state received within 3 ms of the stop")
            return None
        return [m for m in client.joint_states if t_stop - 0.002 <= stamp(m) <= t_stop + 0.4]

    for _ in range(4):
        js = stop_at_speed()
        if js is not None:
            break
        # back to PICK for another try, from where the robot rests now: this process lags the
        # joint states (CI: its last one was 0.5 rad behind), so wait for one stamped after now
        t_ask = now_s(client)
        wait_until(
            lambda t_ask=t_ask: (
                stamp(client.joint_states[-1]) > t_ask + 0.02
                and max(abs(v) for v in client.joint_states[-1].velocity) < 0.01
            ),
            10,
            "a fresh joint state at rest",
        )
        q = client.latest_q()
        X = dyn.kin.pose_from_joints(q)
        here = np.r_[X[:3], float(dyn.kin.tool_yaw(X[3]))]
        home = plan_move(dyn.config, here, PICK, MoveOptions(), dynamics=dyn)
        client.result(client.send(trajectory_msg(home.samples)))
    assert js is not None, "this process stalled around the stop in 4 tries"
    qd = np.array([[m.velocity[m.name.index(n)] for n in JOINTS] for m in js])
    eff = np.array([[m.effort[m.name.index(n)] for n in JOINTS] for m in js])
    assert np.abs(qd[:5]).max() > 2.0  # it was moving fast when the stop came
    assert np.abs(qd[-1]).max() < 0.05  # and it stopped
    assert np.abs(eff).max() <= dyn.config.drives.torque_peak
    t = np.array([stamp(m) for m in js])
    acc = np.diff(qd, axis=0) / np.maximum(np.diff(t), 1e-4)[:, None]
    assert np.abs(acc).max() <= 1.3 * 1000.0  # stop_acceleration (servo adds a little)
    # and the driver takes new work
    assert client.call(client.home).success


def _set_hw_param(node, name: str, value) -> None:
    res = set_parameter(node, "par4_driver", f"hardware.{name}", value)
    assert res.successful, res.reason


@pytest.mark.parametrize(
    ("fault", "value", "code", "words"),
    [
        ("stall_axis", 3, ResultCode.PATH_TOLERANCE_VIOLATED, "joint_3 following error"),
        ("encoder_dropout", True, ResultCode.HARDWARE_ERROR, "encoder dropout"),
    ],
)
def test_faults_end_in_safe_stop_and_reset(driver, dyn, fault, value, code, words) -> None:
    client = driver(hardware={"fidelity": "servo"})
    # to the pick pose, gently (the faults are the subject here, not the tracking of a fast
    # move: the 94 ms time-optimal one was aborted now and then on a loaded machine, and the
    # next move's start was then refused as 0.23 rad away)
    home = np.array([*dyn.kin.home_pose[:3], 0.0])
    a = plan_move(
        dyn.config, home, PICK, MoveOptions(law=Law.TIME_OPTIMAL, a_max=20.0), dynamics=dyn
    )
    res_a = client.result(client.send(trajectory_msg(a.samples)))
    assert res_a.error_code == ResultCode.SUCCESSFUL, res_a.error_string
    # a slow move (4 m/s², 0.72 s) leaves time for the fault to hit it in motion: the
    # parameter change takes 0.1-0.25 s to reach the loop, and at 20 m/s² (0.32 s) it came
    # with 20 ms of the move left, too late to build a following error (the goal succeeded)
    b = plan_move(
        dyn.config, PICK, PLACE, MoveOptions(law=Law.TIME_OPTIMAL, a_max=4.0), dynamics=dyn
    )
    start = now_s(client) + 0.3
    handle = client.send(trajectory_msg(b.samples, start_delay=0.3, node=client.node))
    wait_until(lambda: now_s(client) >= start + 0.1 * b.duration, 5, "in motion", poll=5e-4)
    _set_hw_param(client.node, fault, value)
    res = client.result(handle)
    assert res.error_code == code, res.error_string
    assert words in res.error_string
    if fault == "encoder_dropout":  # without positions the driver is in fault: refuses work
        refused = client.result(client.send(trajectory_msg(a.samples)))
        assert refused.error_code == ResultCode.NOT_ACTIVE
        assert "fault" in refused.error_string
        assert "encoder dropout" in refused.error_string
    _set_hw_param(client.node, fault, 0 if fault == "stall_axis" else False)
    wait_until(lambda: client.call(client.enable).success, 5, "reset after the fault")
    t_enabled = client.node.get_clock().now().nanoseconds * 1e-9

    def last_stamp() -> float:
        m = client.joint_states[-1]
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    wait_until(lambda: last_stamp() > t_enabled + 0.05, 5, "joint states after the reset")
    q = client.latest_q()
    X = dyn.kin.pose_from_joints(q)
    # The robot moves again after the reset. At 20 m/s², as the move the fault hit: the
    # time-optimal move at the full 150 m/s² had a joint_4 following error of 0.043-0.054 rad
    # on the servo mock (model mismatch 5 %, late periods under load), at the 0.05 rad path
    # tolerance, which is what failed this test now and then, not the reset.
    back = plan_move(
        dyn.config,
        np.r_[X[:3], dyn.kin.tool_yaw(X[3])],
        PLACE,
        MoveOptions(law=Law.TIME_OPTIMAL, a_max=20.0),
        dynamics=dyn,
    )
    res = client.result(client.send(trajectory_msg(back.samples)))
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
    assert max(res.max_following_error) < 0.025, res.max_following_error


def test_gripper_outputs_fire_within_one_period(driver, dyn) -> None:
    client = driver(hardware={"fidelity": "ideal"})
    a, _ = adept_from_home(dyn)
    outs = [output(0.02, "vacuum", True), output(0.0555, "vacuum", False)]
    res = client.result(client.send(trajectory_msg(a.samples), outs))
    assert res.error_code == ResultCode.SUCCESSFUL, res.error_string
    wait_until(lambda: len(client.outputs) >= 2, 5, "digital_outputs")
    fired = [
        (o.time_from_start.sec + o.time_from_start.nanosec * 1e-9, o.value) for o in client.outputs
    ]
    assert [v for _, v in fired] == [True, False]
    for (t, _), want in zip(fired, (0.02, 0.0555), strict=True):
        assert want <= t <= want + 1e-3 + 2e-4  # within one control period (plus stamping)
    # each switch is stamped with its instant: the goal's actual start + its time from start
    start = res.actual_start.sec + res.actual_start.nanosec * 1e-9
    for o, (t, _) in zip(client.outputs, fired, strict=True):
        stamp = o.header.stamp.sec + o.header.stamp.nanosec * 1e-9
        assert abs(stamp - (start + t)) < 1e-3


def test_state_node_rejects_nan_and_publishes_dgm(ros_process, ros_node, tmp_path, dyn) -> None:
    from geometry_msgs.msg import PoseStamped

    pf = params_file(tmp_path)
    proc = ros_process("state", params_file=pf, ready="state node ready")
    node = ros_node("state_test")
    pub = node.create_publisher(JointState, "joint_states", 10)
    poses: list[PoseStamped] = []
    node.create_subscription(PoseStamped, "tcp_pose", poses.append, 10)
    X = np.array([0.1, -0.05, -0.65, 0.2])
    q = dyn.kin.joints_from_pose(X)
    with spinning(node):
        wait_until(lambda: pub.get_subscription_count() > 0, 10, "state node subscription")
        bad = JointState(name=JOINTS, position=[float(q[0]), math.nan, float(q[2]), float(q[3])])
        short = JointState(name=JOINTS[:3], position=[0.1, 0.1, 0.1])
        # best-effort subscriber: keep publishing until the rejections are seen
        wait_until(
            lambda: (pub.publish(bad), pub.publish(short), "non-finite position" in proc.output)[
                2
            ],
            10,
            "a rejection warning",
        )
        assert poses == []
        msg = JointState(name=JOINTS[::-1], position=[float(v) for v in q[::-1]])
        wait_until(lambda: (pub.publish(msg), len(poses) > 0)[1], 10, "tcp_pose")
    p = poses[-1].pose
    np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], X[:3], atol=1e-9)
    yaw = 2 * math.atan2(p.orientation.z, p.orientation.w)
    assert yaw == pytest.approx(float(dyn.kin.tool_yaw(X[3])))
    assert poses[-1].header.frame_id == "par4_base"
    assert "non-finite position" in proc.output


def test_missed_deadlines_stop_the_robot(driver, dyn) -> None:
    """The loop watchdog: periods longer than max_period stop the motion and say why.

    A slow fieldbus is injected (the mock's reads block 5 ms); once it is fast again, a reset
    and a new goal work.
    """
    client = driver(
        hardware={"fidelity": "ideal"}, driver_params={"max_period": 0.003}, with_state=False
    )
    slow = plan_move(
        dyn.config,
        np.r_[dyn.kin.home_pose[:3], 0.0],
        PICK,
        MoveOptions(law=Law.TIME_OPTIMAL, a_max=1.0),
        dynamics=dyn,
    )
    _set_hw_param(client.node, "bus_delay", 0.0)  # first call: discovery of its reply path
    handle = client.send(trajectory_msg(slow.samples))
    time.sleep(0.1)
    _set_hw_param(client.node, "bus_delay", 0.005)
    res = client.result(handle, timeout=30)
    assert slow.duration > 0.6  # the fault came in motion
    assert res.error_code == ResultCode.STOPPED
    assert "missed its deadline" in res.error_string
    _set_hw_param(client.node, "bus_delay", 0.0)
    assert client.call(client.enable).success
    assert client.call(client.home).success
