"""Helpers for the driver/state tests (fixtures are in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from rosutil import REPO, wait_until
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from par4_driver.model.config import JOINT_NAMES
from par4_driver.model.dynamics import Dynamics
from par4_driver.ros.compat import ActionClient
from par4_driver.ros.conversions import seconds_to_duration
from par4_msgs.action import ExecuteTrajectory
from par4_msgs.msg import OutputSwitch, TimedOutput
from par4_planner.motion.cycle import Law, MoveOptions, plan_move
from par4_planner.ros.client import trajectory_msg as shared_trajectory_msg

NODES_YAML = REPO / "config" / "nodes.yaml"
JOINTS = list(JOINT_NAMES)
PICK = np.array([-0.1525, 0.0, -0.625, 0.0])
PLACE = np.array([0.1525, 0.0, -0.625, 0.0])


def params_file(tmp_path: Path, driver: dict | None = None, hardware: dict | None = None) -> Path:
    """nodes.yaml with overrides, written where the test can pass it with --params-file."""
    data = yaml.safe_load(NODES_YAML.read_text())
    p = data["par4_driver"]["ros__parameters"]
    p["auto_start"] = True
    # CI runs the whole suite, three Python processes and DDS on 2 shared cores: the loop
    # watchdog is tested on its own (test_missed_deadlines_stop_the_robot), not here.
    p["max_period"] = 0.2
    p["max_overruns_per_s"] = 1000
    p.update(driver or {})
    p["hardware"].update(hardware or {})
    out = tmp_path / "nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def home_joints(dyn: Dynamics) -> np.ndarray:
    return dyn.kin.joints_from_pose(dyn.kin.home_pose)


def trajectory_msg(
    samples,
    *,
    start_delay: float | None = None,
    node=None,
    every: int = 1,
    with_effort: bool = True,
) -> JointTrajectory:
    """A JointTrajectory of planned samples (time from 0), optionally stamped ``start_delay``
    [s] after ``node``'s clock (the shared client's ``trajectory_msg``)."""
    start = None
    if start_delay is not None:
        start = (node.get_clock().now().nanoseconds + round(start_delay * 1e9)) * 1e-9
    return shared_trajectory_msg(samples, start, every=every, with_effort=with_effort)


def adept_from_home(dyn: Dynamics, law: Law = Law.TIME_OPTIMAL):
    """Planned Adept moves that start at the driver's home pose: home -> pick -> place."""
    home = np.array([*dyn.kin.home_pose[:3], 0.0])
    a = plan_move(dyn.config, home, PICK, MoveOptions(law=law), dynamics=dyn)
    b = plan_move(dyn.config, PICK, PLACE, MoveOptions(law=law), dynamics=dyn)
    return a, b


class DriverClient:
    """Action client, services and topic subscriptions of a running driver, for tests."""

    def __init__(self, node) -> None:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        self.node = node
        self.action = ActionClient(node, ExecuteTrajectory, "execute_trajectory")
        self.enable = node.create_client(Trigger, "par4_driver/enable")
        self.stop = node.create_client(Trigger, "par4_driver/stop")
        self.home = node.create_client(Trigger, "par4_driver/home")
        self.joint_states: list = []
        self.poses: list = []
        self.outputs: list[OutputSwitch] = []
        self.feedback: list = []
        node.create_subscription(JointState, "joint_states", self.joint_states.append, 100)
        node.create_subscription(PoseStamped, "tcp_pose", self.poses.append, 100)
        node.create_subscription(OutputSwitch, "digital_outputs", self.outputs.append, 10)

    def wait_ready(self, timeout: float = 30.0, poses: bool = False) -> None:
        """Until the action server is found and the topics flow here (discovery is over)."""
        assert self.action.wait_for_server(timeout_sec=timeout), "execute_trajectory not found"
        wait_until(lambda: len(self.joint_states) > 5, timeout, "joint_states from the driver")
        if poses:
            wait_until(lambda: len(self.poses) > 5, timeout, "tcp_pose from the state node")

    def call(self, client, timeout: float = 10.0) -> Trigger.Response:
        assert client.wait_for_service(timeout_sec=timeout)
        return client.call(Trigger.Request(), timeout_sec=timeout)

    def send(self, traj: JointTrajectory, outputs=(), **goal_fields):
        goal = ExecuteTrajectory.Goal()
        goal.trajectory = traj
        goal.outputs = list(outputs)
        for k, v in goal_fields.items():
            setattr(goal, k, v)
        self.feedback = []  # feedback of this goal only
        fut = self.action.send_goal_async(goal, feedback_callback=self._fb)
        wait_until(fut.done, 10, "goal response")
        handle = fut.result()
        assert handle.accepted
        return handle

    def _fb(self, msg) -> None:
        self.feedback.append(msg.feedback)

    @staticmethod
    def result(handle, timeout: float = 15.0):
        fut = handle.get_result_async()
        wait_until(fut.done, timeout, "action result")
        return fut.result().result

    def latest_q(self) -> np.ndarray:
        js = self.joint_states[-1]
        return np.array([js.position[js.name.index(n)] for n in JOINTS])


def output(t: float, name: str, value: bool) -> TimedOutput:
    return TimedOutput(time_from_start=seconds_to_duration(t), name=name, value=value)


def make_controller(dyn: Dynamics, fidelity: str = "ideal", **params):
    """A ROS-free Controller on an active mock, enabled at t = 0; returns (controller, mock)."""
    from par4_driver.control.controller import Controller, ControllerParams
    from par4_driver.hardware.mock import MockHardware

    hw = MockHardware()
    hw.configure(dyn.config, {"fidelity": fidelity})
    hw.activate()
    ctl = Controller(dyn.config, hw, ControllerParams(**params))
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    return ctl, hw
