"""The nodes end cleanly (status 0, no traceback) on SIGINT and SIGTERM, and only then.

CI once saw the state node exit 1 on a SIGINT that landed while rclpy converted a taken message
(``RuntimeError: Unable to convert call argument '0'``, ros/joint_state_publisher#117).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from driver_helpers import params_file
from rosutil import REPO, wait_until

# a real rclpy node whose timer callback is interrupted by a signal the way rclpy's message
# conversion is: the KeyboardInterrupt raised inside it comes out as a RuntimeError
SCRIPT = """
import os, signal, sys
from rclpy.node import Node
from par4_driver.ros.compat import run_node

class Probe(Node):
    def __init__(self):
        super().__init__("shutdown_probe")
        self.create_timer(0.05, self.tick)

    def tick(self):
        if sys.argv[1] == "signal":
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(10**6):
                    pass  # the handler runs between bytecodes: here
            except KeyboardInterrupt:
                raise RuntimeError("Unable to convert call argument '0' to Python object")
        raise RuntimeError("a real bug in a callback")

run_node(Probe, cleanup=lambda node: print("cleanup ran", flush=True))
"""


def _probe(mode: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, mode],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )


def test_an_error_after_a_shutdown_signal_ends_the_node_cleanly() -> None:
    res = _probe("signal")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "cleanup ran" in res.stdout
    assert "Traceback" not in res.stderr


def test_an_error_without_a_signal_still_fails_loudly() -> None:
    res = _probe("bug")
    assert res.returncode != 0
    assert "a real bug in a callback" in res.stderr
    assert "cleanup ran" in res.stdout  # the driver's loop is stopped even then


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_driver_and_state_stop_cleanly_on(ros_process, tmp_path, sig) -> None:
    pf = params_file(tmp_path)
    drv = ros_process("driver", params_file=pf, ready=r"active: control loop running")
    state = ros_process("state", params_file=pf, ready=r"state node ready")
    time.sleep(1.0)  # 1 kHz joint states flowing into the state node when the signal lands
    for proc in (state, drv):
        os.killpg(proc.proc.pid, sig)
        proc.proc.wait(15)
        assert proc.proc.returncode == 0, proc.output
        assert "Traceback" not in proc.output, proc.output
    # a joint state published as the context shut down was reported as a handler failure
    # ("event 'js' handler failed: RCLError(... context is invalid)"), now and then
    assert "handler failed" not in drv.output, drv.output
    # the driver stopped its control loop process (no orphan: its pid is gone)
    loop_pid = int(drv.output.split("control loop process ")[1].split()[0])
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):
        os.kill(loop_pid, 0)


def test_a_ctrl_c_with_a_goal_in_flight_ends_the_driver_without_errors(driver, dyn) -> None:
    """Ctrl-C while a goal runs: status 0, and no error (the goal's feedback was published
    from an executor thread after rclpy had shut the context down: an RCLError traceback and
    "Failed to publish feedback" at every such Ctrl-C)."""
    from driver_helpers import adept_from_home, trajectory_msg

    client = driver(hardware={"fidelity": "ideal"}, with_state=False)
    a, _ = adept_from_home(dyn)
    handle = client.send(trajectory_msg(a.samples))
    wait_until(lambda: len(client.feedback) >= 1, 5, "feedback of the goal")
    assert not handle.get_result_async().done()
    proc = client.process
    os.killpg(proc.proc.pid, signal.SIGINT)
    proc.proc.wait(15)
    assert proc.proc.returncode == 0, proc.output
    for bad in ("Traceback", "ERROR", "RCLError", "Failed to publish"):
        assert bad not in proc.output, proc.output
