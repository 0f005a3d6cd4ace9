"""The state node as a real process fed jumping joint states: only correct poses are published."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from driver_helpers import JOINTS, params_file
from geometry_msgs.msg import PoseStamped
from rosutil import spinning, wait_until
from sensor_msgs.msg import JointState


def random_workspace_poses(dyn, n: int, seed: int) -> np.ndarray:
    ws = dyn.config.workspace
    rng = np.random.default_rng(seed)
    r = 0.5 * ws.diameter * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    X = np.c_[
        r * np.cos(a),
        r * np.sin(a),
        rng.uniform(ws.z_min, ws.z_max, n),
        rng.uniform(ws.theta_min, ws.theta_max, n),
    ]
    return X[dyn.kin.igm_report(X).ok]


def test_state_node_fed_random_jumps_publishes_only_correct_poses(
    ros_process, ros_node, tmp_path, dyn
) -> None:
    """250 Hz joint states that jump between random reachable poses (restarts, glitches, a bag
    that loops: stamps that go back), with short smooth stretches between jumps and a few joint
    vectors no robot can take. Every tcp_pose must be the pose the IGM produced the joints from;
    the impossible ones give no pose and a warning, and the node keeps running."""
    pf = params_file(tmp_path)
    proc = ros_process("state", params_file=pf, ready="state node ready")
    node = ros_node("state_jumps")
    pub = node.create_publisher(JointState, "joint_states", 50)
    got: dict[int, PoseStamped] = {}
    lock = threading.Lock()

    def on_pose(m: PoseStamped) -> None:
        with lock:
            got[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m

    node.create_subscription(PoseStamped, "tcp_pose", on_pose, 100)
    X = random_workspace_poses(dyn, 80, seed=9)[:60]
    rng = np.random.default_rng(2)
    truth: dict[int, np.ndarray] = {}
    after_jump: set[int] = set()  # the first sample at each new pose
    impossible: list[int] = []
    msgs: list[tuple[int, list[float]]] = []
    ns = 10**9
    stamp = 1000 * ns
    for k, x in enumerate(X):
        # a jump to x, then 3 smooth samples around it (0.5 m/s, 4 ms apart)
        v = rng.normal(size=4) * np.r_[0.3, 0.3, 0.1, 0.5]
        for j in range(4):
            xj = x + v * 0.004 * j
            rep = dyn.kin.igm_report(xj)
            if not rep.ok[0]:
                continue
            stamp += 4 * ns // 1000
            truth[stamp] = xj
            if j == 0:
                after_jump.add(stamp)
            msgs.append((stamp, rep.q[0].tolist()))
        if k % 15 == 7:  # a loop of the bag: time goes back 10 s
            stamp -= 10 * ns
        if k % 20 == 13:  # joints no Par4 can take (arms folded opposite ways)
            stamp += 4 * ns // 1000
            impossible.append(stamp)
            msgs.append((stamp, [-1.5, 1.5, -1.5, 1.5]))
    with spinning(node):
        wait_until(lambda: pub.get_subscription_count() > 0, 10, "state node subscription")
        wait_until(lambda: node.count_publishers("tcp_pose") > 0, 10, "tcp_pose publisher")
        time.sleep(0.5)  # the state node's tcp_pose writer matches our reader
        t0 = time.monotonic()
        for k, (st, q) in enumerate(msgs):
            m = JointState(name=JOINTS, position=q)
            m.header.stamp = Time(sec=st // ns, nanosec=st % ns)
            pub.publish(m)
            delay = t0 + 0.004 * (k + 1) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        end = time.monotonic() + 3
        while len(got) < len(truth) and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.3)
    with lock:
        received = dict(got)
    assert not set(received) & set(impossible), "a pose was published for impossible joints"
    wrong = []
    for st, m in received.items():
        x = truth[st]
        p = m.pose.position
        yaw = 2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w)
        dyaw = (yaw - float(dyn.kin.tool_yaw(x[3])) + math.pi) % (2 * math.pi) - math.pi
        err = np.linalg.norm([p.x - x[0], p.y - x[1], p.z - x[2]])
        if err > 1e-7 or abs(dyaw) > 1e-7:
            wrong.append((st, err, dyaw))
    assert wrong == [], f"{len(wrong)} wrong poses of {len(received)}: {wrong[:5]}"
    # best effort: a busy machine drops some joint states, but most jumps must have been solved
    assert len(received) >= 0.2 * len(truth), (len(received), len(truth))
    assert len(after_jump & set(received)) >= 10, (len(received), len(truth))
    # best effort drops bursts of joint states: the impossible ones may all have been lost;
    # send one until its rejection shows (the node keeps running and says why)
    bad = JointState(name=JOINTS, position=[-1.5, 1.5, -1.5, 1.5])
    with spinning(node):
        wait_until(
            lambda: (pub.publish(bad), "no pose for joints [-1.5, 1.5, -1.5, 1.5]" in proc.output)[
                1
            ],
            10,
            "the rejection of impossible joints",
        )
    assert proc.proc.poll() is None  # still running
