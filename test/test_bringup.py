"""``bringup`` runs the real stack as separate processes and never leaves one behind.

The installed ``bringup`` executable is started as a user starts it (its own session, like a
terminal's foreground job) with the real driver and state executables; the tests read its
output, subscribe to the topics, signal it or kill one of its children, and then look at
/proc for every process of every child's group. The process helpers it is built on
(``par4_planner.ros.processes``) are tested on small Python programs that misbehave on purpose.
"""

from __future__ import annotations

import ast
import contextlib
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from rosutil import INSTALL, REPO, RosProcess, wait_until
from sensor_msgs.msg import JointState

from par4_planner.ros.processes import (
    NodeProcess,
    Readiness,
    StopTimeouts,
    live_group_members,
)
from par4_planner.tools.bringup import NODES, BringupError, select_nodes

ALL_READY = r"\[bringup\] +all ready"
READY_LINE = re.compile(r"\[bringup\] +(\w+) ready \(pid (\d+)")


def params_file(tmp_path: Path, **hardware: object) -> Path:
    """nodes.yaml with the loop watchdog relaxed (the suite shares 2 cores) and ``hardware``."""
    data = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    p = data["par4_driver"]["ros__parameters"]
    p["max_period"] = 0.2
    p["max_overruns_per_s"] = 1000
    p["hardware"].update(hardware)
    out = tmp_path / "nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def child_pids(proc: RosProcess) -> dict[str, int]:
    """Node name -> pid, from bringup's readiness lines."""
    return {m[1]: int(m[2]) for m in READY_LINE.finditer(proc.output)}


def alive(pid: int) -> bool:
    """Whether ``pid`` is a live process (not a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def children_of(pid: int) -> list[int]:
    """Pids of the live processes whose parent is ``pid``, from /proc."""
    out = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError, IndexError):
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
                out.append(int(entry))
    return out


def left_behind(pids: dict[str, int]) -> dict[str, list[int]]:
    """Every live process of every child's process group (the driver's loop included)."""
    out = {name: live_group_members(pid) for name, pid in pids.items()}
    return {name: members for name, members in out.items() if members}


def wait_exit(proc: RosProcess, timeout: float) -> int:
    """Wait for bringup's end; fail with its output if it takes longer than ``timeout`` [s]."""
    try:
        return proc.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"bringup still running {timeout} s later; output:\n{proc.output}")


@pytest.fixture
def reaper():
    """Children whose groups are SIGKILLed after the test if anything of them is still alive
    (a failing test must not leave orphans: the assertions already say that it happened)."""
    groups: list[int] = []
    yield groups
    for pgid in groups:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pgid, signal.SIGKILL)


def start_bringup(ros_process, reaper, *args: str, ready: str | None = ALL_READY) -> RosProcess:
    proc = ros_process("bringup", args=list(args), ready=ready, timeout=60.0)
    reaper.extend(child_pids(proc).values())
    return proc


# --- the stack through bringup ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("sig", "own_params"), [(signal.SIGINT, False), (signal.SIGTERM, True)], ids=["INT", "TERM"]
)
def test_all_ready_topics_flow_and_a_signal_stops_everything_cleanly(
    ros_process, ros_node, reaper, tmp_path, sig, own_params
) -> None:
    """driver then state become ready (prefixed output, one line each, one all-ready line);
    joint_states and tcp_pose flow; the signal stops state then driver, all exit 0, and no
    process of either group is left. SIGINT runs with the installed nodes.yaml (the default)."""
    args = ["--nodes", "driver,state", "--timeout", "40"]
    if own_params:
        args += ["--params", str(params_file(tmp_path))]
    proc = start_bringup(ros_process, reaper, *args)
    out = proc.output
    pids = child_pids(proc)
    assert list(pids) == ["driver", "state"], out
    assert all(alive(pid) for pid in pids.values()), out
    # each node's own readiness line, prefixed with its name, before bringup's line about it
    lines = out.splitlines()
    drv = next(i for i, s in enumerate(lines) if "active: control loop running" in s)
    st = next(i for i, s in enumerate(lines) if "state node ready" in s)
    assert lines[drv].startswith("[driver]"), lines[drv]
    assert lines[st].startswith("[state]"), lines[st]
    ready_at = {m[1]: i for i, s in enumerate(lines) if (m := READY_LINE.match(s))}
    assert drv < ready_at["driver"] < st < ready_at["state"], out
    assert re.search(r"all ready: driver, state", out), out
    if not own_params:
        assert "share/par4_driver/config/nodes.yaml" in out, out
    assert "planner is not installed" not in out  # --nodes was given: no default set

    node = ros_node("bringup_check")
    states: list[JointState] = []
    poses: list[PoseStamped] = []
    node.create_subscription(JointState, "joint_states", states.append, qos_profile_sensor_data)
    node.create_subscription(PoseStamped, "tcp_pose", poses.append, 10)
    # spun here, not in an executor thread: rosutil.spinning's shutdown can race the spin
    # thread in rclpy 7.1.6 (InvalidHandle on the guard condition, a warning in the suite)
    deadline = time.monotonic() + 15.0
    while not (len(states) >= 20 and len(poses) >= 5) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    assert len(states) >= 20, f"{len(states)} joint_states in 15 s"
    assert len(poses) >= 5, f"{len(poses)} tcp_pose in 15 s"
    assert sorted(states[-1].name) == ["joint_1", "joint_2", "joint_3", "joint_4"]
    assert poses[-1].header.frame_id == "par4_base"

    t0 = time.monotonic()
    os.killpg(proc.proc.pid, sig)  # what a terminal's Ctrl-C does (or a service manager's stop)
    code = wait_exit(proc, 15.0)
    took = time.monotonic() - t0
    out = proc.output
    assert code == 0, out
    assert took < 15.0
    assert f"[bringup] {sig.name}: stopping state, driver" in out, out
    stops = re.findall(r"\[bringup\] +(\w+) stopped: exit 0 after SIGINT", out)
    assert stops == ["state", "driver"], out
    assert "all stopped cleanly" in out
    assert left_behind(pids) == {}, out


def test_the_default_set_with_world_is_the_whole_stack_in_order(
    ros_process, reaper, tmp_path
) -> None:
    """No --nodes, --world: driver, state, planner, conveyor_sim, each ready before the next
    starts; Ctrl-C stops them in reverse order, all with status 0, nothing left."""
    proc = start_bringup(ros_process, reaper, "--world", "--params", str(params_file(tmp_path)))
    pids = child_pids(proc)
    order = ["driver", "state", "planner", "conveyor_sim"]
    assert list(pids) == order, proc.output
    lines = proc.output.splitlines()
    for name, ready in (("planner", "planner ready"), ("conveyor_sim", "conveyor_sim ready")):
        assert any(s.startswith(f"[{name}]") and ready in s for s in lines), proc.output
    # the world starts only once the planner has the robot at the place station
    at_place = next(i for i, s in enumerate(lines) if "picking resumes" in s)
    sim_start = next(i for i, s in enumerate(lines) if s.startswith("[conveyor_sim]"))
    assert at_place < sim_start, proc.output
    os.killpg(proc.proc.pid, signal.SIGINT)
    code = wait_exit(proc, 20.0)
    out = proc.output
    assert code == 0, out
    stops = re.findall(r"\[bringup\] +(\w+) stopped: exit 0 after SIGINT", out)
    assert stops == order[::-1], out
    assert left_behind(pids) == {}, out


def test_a_killed_child_stops_the_others_and_bringup_fails_naming_it(
    ros_process, reaper, tmp_path
) -> None:
    """SIGKILL to the driver (its control-loop process is left without its parent): bringup
    reports the driver and its status with its last output, stops state, exits 1; nothing of
    either process group survives."""
    proc = start_bringup(
        ros_process, reaper, "--nodes", "driver,state", "--params", str(params_file(tmp_path))
    )
    pids = child_pids(proc)
    assert len(live_group_members(pids["driver"])) >= 2, "the driver runs a loop process"
    os.kill(pids["driver"], signal.SIGKILL)
    code = wait_exit(proc, 15.0)
    out = proc.output
    assert code == 1, out
    assert re.search(
        rf"\[bringup\] +driver \(pid {pids['driver']}\) ended: exit -9 \(killed by SIGKILL\); "
        "stopping the others",
        out,
    ), out
    tail = out[out.index("last output of driver:") :]
    assert re.search(r"\[driver\] +\[INFO\].*control loop running", tail), out
    assert re.search(r"state stopped: exit 0 after SIGINT", out), out
    assert "driver stopped" not in out  # it had ended: nothing to stop
    assert "all stopped cleanly" not in out
    assert left_behind(pids) == {}, out


def test_ctrl_c_while_the_first_node_starts_stops_it_and_starts_nothing_more(
    ros_process, reaper, tmp_path
) -> None:
    """SIGINT before the driver is ready: bringup stops it with SIGTERM (it may still be
    importing, before its own handlers are installed, where SIGINT would end it with status 1 and
    a traceback), starts nothing else and exits 0: an interrupted start is a clean stop."""
    proc = start_bringup(
        ros_process,
        reaper,
        "--nodes",
        "driver,state",
        "--params",
        str(params_file(tmp_path)),
        ready=r"starting driver, state",
    )
    wait_until(lambda: children_of(proc.proc.pid), 10.0, "bringup to start the driver")
    (driver,) = children_of(proc.proc.pid)
    reaper.append(driver)
    os.killpg(proc.proc.pid, signal.SIGINT)
    code = wait_exit(proc, 15.0)
    out = proc.output
    assert code == 0, out
    assert "[bringup] SIGINT: stopping driver\n" in out + "\n", out
    assert re.search(
        r"driver stopped while starting: exit (0|-15 \(killed by SIGTERM\)) after SIGTERM", out
    ), out
    assert "Traceback" not in out
    assert "driver ready" not in out
    assert "[state]" not in out
    assert "all stopped cleanly" in out
    assert left_behind({"driver": driver}) == {}, out


def test_bringup_killed_by_sigkill_takes_its_children_along(ros_process, reaper, tmp_path) -> None:
    """No handler runs on SIGKILL: the children's parent-death signal ends them (no orphans)."""
    proc = start_bringup(
        ros_process, reaper, "--nodes", "driver,state", "--params", str(params_file(tmp_path))
    )
    pids = child_pids(proc)
    os.kill(proc.proc.pid, signal.SIGKILL)
    assert wait_exit(proc, 5.0) == -signal.SIGKILL
    wait_until(lambda: not left_behind(pids), 15.0, f"children of bringup to end: {pids}")


def test_a_node_that_never_becomes_ready_times_out_and_nothing_else_starts(
    ros_process, reaper, tmp_path
) -> None:
    """A driver that cannot configure (unknown hardware plugin) keeps running unconfigured:
    after --timeout bringup names it, its readiness line and what it said, stops it, exits 1;
    state, next in line, is never started."""
    pf = params_file(tmp_path, plugin="no_such_plugin")
    proc = start_bringup(
        ros_process,
        reaper,
        "--nodes",
        "state,driver",  # the start order is bringup's, not the command line's
        "--params",
        str(pf),
        "--timeout",
        "4",
        ready=None,
    )
    t0 = time.monotonic()
    code = wait_exit(proc, 30.0)
    out = proc.output
    assert code == 1, out
    assert time.monotonic() - t0 > 3.0
    pid = int(re.search(r"driver \(pid (\d+)\) did not print", out)[1])
    reaper.append(pid)
    assert (
        "did not print /active: control loop running/ within 4 s: still running; "
        "stopping the others" in out
    ), out
    assert "hardware plugin 'no_such_plugin' is not installed" in out, out
    # running its node (handlers installed), the driver ends cleanly on SIGTERM as well
    assert "driver stopped while starting: exit 0 after SIGTERM" in out, out
    assert "starting driver, state" in out, out
    assert "[state]" not in out
    assert "state stopped" not in out
    assert left_behind({"driver": pid}) == {}, out


def test_an_unknown_node_name_fails_before_anything_starts(ros_process) -> None:
    proc = ros_process("bringup", args=["--nodes", "driver,no_such_node"])
    code = wait_exit(proc, 20.0)
    out = proc.output
    assert code == 2, out
    assert "unknown node 'no_such_node'" in out
    assert "known nodes are driver, state, planner, conveyor_sim" in out
    assert "ready" not in out
    assert "[driver]" not in out


def test_a_missing_params_file_fails_clearly(ros_process, tmp_path) -> None:
    proc = ros_process("bringup", args=["--params", str(tmp_path / "nope.yaml")])
    assert wait_exit(proc, 20.0) == 2, proc.output
    assert f"params file {tmp_path / 'nope.yaml'} does not exist" in proc.output


# --- which nodes ------------------------------------------------------------------------------


def installed_only(*names: str):
    return lambda name: name in names


def test_default_set_is_driver_state_planner_and_world_adds_conveyor_sim() -> None:
    everything = installed_only("driver", "state", "planner", "conveyor_sim")
    nodes, notes = select_nodes(None, installed=everything)
    assert [n.name for n in nodes] == ["driver", "state", "planner"]
    assert notes == []
    nodes, _ = select_nodes(None, world=True, installed=everything)
    assert [n.name for n in nodes] == ["driver", "state", "planner", "conveyor_sim"]
    nodes, _ = select_nodes(["conveyor_sim", "driver", "driver"], installed=everything)
    assert [n.name for n in nodes] == ["driver", "conveyor_sim"]  # start order, once each


def test_a_planner_that_is_not_installed_is_left_out_of_the_default_set_saying_so() -> None:
    nodes, notes = select_nodes(None, installed=installed_only("driver", "state"))
    assert [n.name for n in nodes] == ["driver", "state"]
    assert notes == ["planner is not installed (no lib/par4_driver/planner): starting without it"]


def test_a_node_asked_for_must_be_installed() -> None:
    with pytest.raises(BringupError, match="not installed: planner"):
        select_nodes(["driver", "planner"], installed=installed_only("driver", "state"))
    with pytest.raises(BringupError, match="not installed: conveyor_sim"):
        select_nodes(None, world=True, installed=installed_only("driver", "state", "planner"))
    with pytest.raises(BringupError, match="no node to start"):
        select_nodes([], installed=installed_only("driver"))


def test_the_launch_file_starts_the_same_executables_and_is_installed() -> None:
    """The launch file is not run here (no launch in the pip install): it is only read."""
    source = REPO / "launch" / "par4.launch.py"
    tree = ast.parse(source.read_text())
    calls = [
        c.args[0].value
        for c in ast.walk(tree)
        if isinstance(c, ast.Call)
        and isinstance(c.func, ast.Name)
        and c.func.id == "node"
        and c.args
        and isinstance(c.args[0], ast.Constant)
    ]
    assert calls == [spec.name for spec in NODES]
    installed = INSTALL / "par4_driver" / "share" / "par4_driver" / "launch" / "par4.launch.py"
    assert installed.read_text() == source.read_text()


# --- the process helpers ----------------------------------------------------------------------


def python(code: str) -> list[str]:
    return [sys.executable, "-c", textwrap.dedent(code)]


STUBBORN = python(
    """
    import signal, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("up", flush=True)
    time.sleep(60)
    """
)


def test_stop_escalates_sigint_sigterm_sigkill() -> None:
    proc = NodeProcess("stubborn", STUBBORN, ready="up")
    try:
        assert proc.wait_ready(10.0) is Readiness.READY
        t0 = time.monotonic()
        code = proc.stop(StopTimeouts(0.3, 0.3, 3.0))
        assert code == -signal.SIGKILL
        assert proc.stop_signal is signal.SIGKILL
        assert 0.6 <= time.monotonic() - t0 < 3.0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_hurry_cuts_the_wait_short() -> None:
    proc = NodeProcess("stubborn", STUBBORN, ready="up")
    try:
        assert proc.wait_ready(10.0) is Readiness.READY
        t0 = time.monotonic()
        assert proc.stop(StopTimeouts(30.0, 30.0, 3.0), hurry=lambda: True) == -signal.SIGKILL
        assert time.monotonic() - t0 < 3.0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_what_outlives_the_leader_in_its_group_is_ended() -> None:
    """A child that left a grandchild behind (ignoring SIGTERM): stopping ends the group."""
    proc = NodeProcess(
        "parent",
        python(
            """
            import subprocess, sys
            g = subprocess.Popen([sys.executable, "-c", "import signal, time; "
                "signal.signal(signal.SIGTERM, signal.SIG_IGN); print('g', flush=True); "
                "time.sleep(60)"])
            print("grandchild", g.pid, flush=True)
            """
        ),
        ready=r"^g$",
    )
    try:
        assert proc.wait_ready(10.0) is Readiness.READY
        wait_until(lambda: proc.returncode is not None, 10.0, "the parent to end")
        assert proc.returncode == 0
        wait_until(lambda: "grandchild" in "".join(proc.lines), 5.0, "the parent's line")
        grandchild = int(re.search(r"grandchild (\d+)", "".join(proc.lines))[1])
        assert live_group_members(proc.pid) == [grandchild]
        t0 = time.monotonic()
        proc.end_group(grace=0.5)
        assert live_group_members(proc.pid) == []
        assert time.monotonic() - t0 < 3.0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_wait_ready_reports_an_early_end_with_its_output() -> None:
    proc = NodeProcess("quitter", python("print('bad config'); raise SystemExit(3)"), ready="ok")
    assert proc.wait_ready(10.0) is Readiness.EXITED
    assert proc.returncode == 3
    assert proc.tail() == ["bad config"]
    proc.end_group()
