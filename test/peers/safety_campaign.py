"""Hostile-input campaign against a running par4 driver (issue 8, "Driver safety").

An independent black-box check: it starts the installed ``driver`` executable as a user would
(``--ros-args --params-file <copy of config/nodes.yaml> -p auto_start:=true``), talks to it only
over ROS (action ``execute_trajectory``, topic ``joint_trajectory``, services ``~/enable``,
``~/stop``, lifecycle ``~/change_state``, ``~/set_parameters``), watches ``joint_states`` and the
driver's own output, and prints one line per case::

    CASE <n> PASS|FAIL <short evidence>

then a summary. Exit code 1 if any case fails. Usage (from the repository root)::

    tools/run python test/peers/safety_campaign.py [--fidelity ideal|servo] [--only 1,4,7] [-v]

Every case ends with the same liveness check: the driver process is alive and a small valid goal
(one point 0.02 rad away from the current position, built with the IGM, at t = 1 s, zero
velocities) SUCCEEDS. See SAFETY_CAMPAIGN.md next to this file.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "test"))

# Own DDS domain, localhost only (before rclpy is imported anywhere; children inherit it).
os.environ["ROS_DOMAIN_ID"] = os.environ.get("PAR4_CAMPAIGN_DOMAIN_ID", "77")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ["PYTHONUNBUFFERED"] = "1"

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
import yaml  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from builtin_interfaces.msg import Duration, Time  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rosutil import RosProcess  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from par4_driver.model.config import load_robot_config  # noqa: E402
from par4_driver.model.kinematics import Kinematics  # noqa: E402
from par4_driver.ros.compat import ActionClient  # noqa: E402
from par4_msgs.action import ExecuteTrajectory  # noqa: E402

R = ExecuteTrajectory.Result
CODES = {
    getattr(R, k): k
    for k in dir(R)
    if k.isupper() and not k.startswith("_") and isinstance(getattr(R, k), int)
}
JOINTS = ["joint_1", "joint_2", "joint_3", "joint_4"]
DRIVER = ROOT / "install" / "par4_driver" / "lib" / "par4_driver" / "driver"
NODES_YAML = ROOT / "config" / "nodes.yaml"
CFG = load_robot_config()
KIN = Kinematics(CFG)
Q_MIN, Q_MAX = KIN.q_min, KIN.q_max
V_MAX = CFG.joint_limits.velocity_max
A_MAX = CFG.joint_limits.acceleration_max
TAU_MAX = CFG.drives.torque_peak
HOME = np.array(KIN.home_pose, dtype=float)
TRANSITION = {"configure": 1, "cleanup": 2, "activate": 3, "deactivate": 4}
VERBOSE = False


def log(*args: object) -> None:
    if VERBOSE:
        print("   ", *args, flush=True)


def code_name(code: int | None) -> str:
    return "none" if code is None else CODES.get(code, str(code))


def short(text: str, n: int = 90) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def dur(t: float) -> Duration:
    ns = round(t * 1e9)
    return Duration(sec=ns // 10**9, nanosec=ns % 10**9)


def wait_for(pred, timeout: float, poll: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll)
    return True


# ---- the driver process --------------------------------------------------------------------


class Driver:
    """The installed driver started with a params file, as a user would; stopped by group."""

    def __init__(self, fidelity: str, tmp: Path, tag: str = "main", **overrides: object) -> None:
        data = yaml.safe_load(NODES_YAML.read_text())
        p = data["par4_driver"]["ros__parameters"]
        p["hardware"]["fidelity"] = fidelity
        for k, v in overrides.items():
            p[k] = v
        self.params_file = tmp / f"nodes_{tag}.yaml"
        self.params_file.write_text(yaml.safe_dump(data))
        self.defaults = p
        argv = [
            str(ROOT / "tools" / "run"),
            str(DRIVER),
            "--ros-args",
            "--params-file",
            str(self.params_file),
            "-p",
            "auto_start:=true",
        ]
        self.proc = RosProcess(argv, name=f"driver[{tag}]")
        self.loop_pid: int | None = None
        _STARTED.append(self)

    def wait_ready(self, timeout: float = 30.0) -> None:
        self.proc.wait_for_output(r"active: control loop running", timeout)
        m = re.search(r"control loop process (\d+)", self.proc.output)
        self.loop_pid = int(m.group(1)) if m else None

    def alive(self) -> bool:
        return self.proc.proc.poll() is None

    def lines(self) -> list[str]:
        return self.proc.output.splitlines()

    def mark(self) -> int:
        return len(self.lines())

    def since(self, mark: int) -> list[str]:
        return self.lines()[mark:]

    def stop(self) -> int | None:
        code = self.proc.stop(timeout=5.0)
        if self.loop_pid is not None:  # the loop process is in the same group; make sure
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(self.loop_pid, signal.SIGKILL)
        with contextlib.suppress(ValueError):
            _STARTED.remove(self)
        return code


_STARTED: list[Driver] = []


def _cleanup() -> None:
    for d in list(_STARTED):
        with contextlib.suppress(Exception):
            d.stop()


atexit.register(_cleanup)
for _sig in (signal.SIGTERM, signal.SIGHUP):
    signal.signal(_sig, lambda *_: (_cleanup(), os._exit(3)))


# ---- the ROS client side -------------------------------------------------------------------


class GoalRun:
    """One goal sent over the action: response, feedback, result."""

    def __init__(self, rig: Rig, goal: ExecuteTrajectory.Goal) -> None:
        self.rig = rig
        self.feedback = 0
        self.t_send = time.monotonic()
        self.t_response: float | None = None
        self.t_result: float | None = None
        self.handle = None
        self.status: int | None = None
        self.code: int | None = None
        self.msg = ""
        self.result = None
        self._rfut = None
        self.fut = rig.action.send_goal_async(goal, feedback_callback=self._fb)
        self.fut.add_done_callback(self._on_response)

    def _fb(self, _msg) -> None:
        self.feedback += 1

    def _on_response(self, fut) -> None:
        self.t_response = time.monotonic()
        self.handle = fut.result()
        if self.handle is not None and self.handle.accepted:
            self._rfut = self.handle.get_result_async()
            self._rfut.add_done_callback(self._on_result)

    def _on_result(self, fut) -> None:
        res = fut.result()
        self.status = res.status
        self.result = res.result
        self.code = res.result.error_code
        self.msg = res.result.error_string
        self.t_result = time.monotonic()

    @property
    def responded(self) -> bool:
        return self.t_response is not None

    @property
    def accepted(self) -> bool:
        return self.handle is not None and bool(self.handle.accepted)

    @property
    def done(self) -> bool:
        return self.t_result is not None

    @property
    def response_time(self) -> float | None:
        return None if self.t_response is None else self.t_response - self.t_send

    def wait_response(self, timeout: float = 5.0) -> bool:
        return wait_for(lambda: self.responded, timeout)

    def wait(self, timeout: float = 10.0) -> bool:
        """Until the result (or a rejected response), at most ``timeout`` from now."""
        t0 = time.monotonic()
        if not self.wait_response(timeout):
            return False
        if not self.accepted:
            return True
        return wait_for(lambda: self.done, timeout - (time.monotonic() - t0))

    def cancel(self, timeout: float = 5.0):
        fut = self.handle.cancel_goal_async()
        if not wait_for(fut.done, timeout):
            return None
        return fut.result()

    def describe(self) -> str:
        if not self.responded:
            return "no goal response"
        if not self.accepted:
            return "goal REJECTED at the response (no result code)"
        if not self.done:
            return "accepted, no result yet"
        return f"{code_name(self.code)} '{short(self.msg, 70)}'"

    def rejected_with(self, codes: tuple[int, ...]) -> bool:
        return self.done and self.code in codes and bool(self.msg.strip())


class Rig:
    """Client node: action client, services, joint_states recorder, trajectory publisher."""

    def __init__(self) -> None:
        self.node = rclpy.create_node("par4_safety_campaign")
        n = self.node
        self.action = ActionClient(n, ExecuteTrajectory, "execute_trajectory")
        self.enable_c = n.create_client(Trigger, "/par4_driver/enable")
        self.stop_c = n.create_client(Trigger, "/par4_driver/stop")
        self.change_c = n.create_client(ChangeState, "/par4_driver/change_state")
        self.state_c = n.create_client(GetState, "/par4_driver/get_state")
        self.setp_c = n.create_client(SetParameters, "/par4_driver/set_parameters")
        self.getp_c = n.create_client(GetParameters, "/par4_driver/get_parameters")
        self.pub = n.create_publisher(JointTrajectory, "joint_trajectory", 10)
        self._lock = threading.Lock()
        # (receive time, stamp [s], names, positions, velocities, efforts); deep reader queue so
        # that a busy client (building 200000 points) does not lose samples and fake a gap
        self.js: list[tuple] = []
        # joint_states on a node of its own with a single-threaded executor: rclpy's
        # MultiThreadedExecutor keeps up with only ~90 of the 250 samples/s (a backlog, stale data)
        self.js_node = rclpy.create_node("par4_safety_campaign_js")
        self.js_node.create_subscription(
            JointState, "joint_states", self._on_js, QoSProfile(depth=20000)
        )
        self.executors = []
        self._threads = []
        for nd in (self.js_node, n):
            ex = SingleThreadedExecutor()
            ex.add_node(nd)
            th = threading.Thread(target=ex.spin, daemon=True)
            th.start()
            self.executors.append(ex)
            self._threads.append(th)

    def _on_js(self, m: JointState) -> None:
        rec = (
            time.monotonic(),
            m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
            tuple(m.name),
            np.array(m.position, dtype=float),
            np.array(m.velocity, dtype=float),
            np.array(m.effort, dtype=float),
        )
        with self._lock:
            self.js.append(rec)

    def close(self) -> None:
        for ex, th in zip(self.executors, self._threads, strict=True):
            ex.shutdown(timeout_sec=2.0)
            th.join(2.0)
        with contextlib.suppress(Exception):
            self.action.destroy()
        self.node.destroy_node()
        self.js_node.destroy_node()

    # -- readiness / state
    def wait_ready(self, names: list[str] | None = None, timeout: float = 30.0) -> None:
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise RuntimeError("execute_trajectory action server not found")
        i0 = self.mark()
        ok = wait_for(
            lambda: (
                any(names is None or list(r[2]) == names for r in self.js[i0:])
                and len(self.js) - i0 > 5
            ),
            timeout,
        )
        if not ok:
            raise RuntimeError("no joint_states from the driver")
        for c in (self.enable_c, self.stop_c, self.change_c, self.setp_c, self.getp_c):
            c.wait_for_service(timeout_sec=timeout)

    def mark(self) -> int:
        with self._lock:
            return len(self.js)

    def samples(self, i0: int = 0, i1: int | None = None) -> list[tuple]:
        with self._lock:
            return self.js[i0:i1]

    def latest(self) -> tuple:
        with self._lock:
            return self.js[-1]

    def current(self, names: list[str] = JOINTS) -> np.ndarray:
        rec = self.latest()
        return np.array([rec[3][rec[2].index(n)] for n in names])

    def wait_rest(self, names: list[str] = JOINTS, timeout: float = 3.0) -> np.ndarray:
        """Current position once the robot has been still for 0.1 s (or after ``timeout``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            recs = self.samples(-25)
            if len(recs) == 25 and time.monotonic() - recs[-1][0] < 0.1:
                P = np.array([r[3] for r in recs])
                if np.ptp(P, axis=0).max() < 2e-5:
                    break
            time.sleep(0.02)
        return self.current(names)

    def flowing(self, within: float = 0.3) -> bool:
        with self._lock:
            return bool(self.js) and time.monotonic() - self.js[-1][0] < within

    # -- services
    def _call(self, client, req, timeout: float = 5.0):
        if not client.wait_for_service(timeout_sec=min(timeout, 2.0)):
            return None
        fut = client.call_async(req)
        if not wait_for(fut.done, timeout):
            return None
        return fut.result()

    def trigger(self, which: str, timeout: float = 5.0) -> tuple[bool | None, str]:
        client = {"enable": self.enable_c, "stop": self.stop_c}[which]
        res = self._call(client, Trigger.Request(), timeout)
        return (None, "no answer") if res is None else (res.success, res.message)

    def lifecycle(self, transition: str, timeout: float = 10.0) -> bool | None:
        req = ChangeState.Request()
        req.transition.id = TRANSITION[transition]
        res = self._call(self.change_c, req, timeout)
        return None if res is None else res.success

    def lifecycle_state(self) -> str:
        res = self._call(self.state_c, GetState.Request(), 3.0)
        return "?" if res is None else res.current_state.label

    def set_param(self, name: str, value: object, ptype: int | None = None):
        """-> (successful, reason) or (None, 'no answer')."""
        pv = ParameterValue()
        if ptype is None:
            ptype = {
                bool: ParameterType.PARAMETER_BOOL,
                int: ParameterType.PARAMETER_INTEGER,
                float: ParameterType.PARAMETER_DOUBLE,
                str: ParameterType.PARAMETER_STRING,
            }[type(value)]
        pv.type = ptype
        if ptype == ParameterType.PARAMETER_BOOL:
            pv.bool_value = bool(value)
        elif ptype == ParameterType.PARAMETER_INTEGER:
            pv.integer_value = int(value)
        elif ptype == ParameterType.PARAMETER_DOUBLE:
            pv.double_value = float(value)
        elif ptype == ParameterType.PARAMETER_STRING:
            pv.string_value = str(value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        res = self._call(self.setp_c, req, 5.0)
        if res is None:
            return None, "no answer"
        r = res.results[0]
        return r.successful, r.reason

    def get_param(self, name: str):
        res = self._call(self.getp_c, GetParameters.Request(names=[name]), 3.0)
        if res is None or not res.values:
            return None
        v = res.values[0]
        return {
            ParameterType.PARAMETER_BOOL: v.bool_value,
            ParameterType.PARAMETER_INTEGER: v.integer_value,
            ParameterType.PARAMETER_DOUBLE: v.double_value,
            ParameterType.PARAMETER_STRING: v.string_value,
        }.get(v.type, f"<type {v.type}>")

    # -- goals
    def stamp_in(self, seconds: float) -> Time:
        ns = self.node.get_clock().now().nanoseconds + round(seconds * 1e9)
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def send(self, goal: ExecuteTrajectory.Goal) -> GoalRun:
        return GoalRun(self, goal)


def traj(points, names=JOINTS, stamp: Time | None = None) -> JointTrajectory:
    """points: (t [s] | Duration, positions, velocities | None[, effort])."""
    msg = JointTrajectory()
    msg.joint_names = list(names)
    if stamp is not None:
        msg.header.stamp = stamp
    for pt in points:
        t, q, v = pt[0], pt[1], pt[2]
        p = JointTrajectoryPoint()
        p.positions = [float(x) for x in q]
        if v is not None:
            p.velocities = [float(x) for x in v]
        if len(pt) > 3 and pt[3] is not None:
            p.effort = [float(x) for x in pt[3]]
        p.time_from_start = t if isinstance(t, Duration) else dur(t)
        msg.points.append(p)
    return msg


def goal_of(trajectory: JointTrajectory, **fields) -> ExecuteTrajectory.Goal:
    g = ExecuteTrajectory.Goal()
    g.trajectory = trajectory
    for k, v in fields.items():
        setattr(g, k, v)
    return g


ZERO = [0.0, 0.0, 0.0, 0.0]


def pose_of(q: np.ndarray) -> np.ndarray:
    return np.asarray(KIN.pose_from_joints(np.asarray(q, dtype=float), seed=HOME), dtype=float)


def nudge(q: np.ndarray, dx=0.0, dy=0.0, dz: float | None = None) -> np.ndarray:
    """Mechanism-consistent target near q: the pose of q moved by (dx, dy, dz), through the IGM.

    dz None: 8 mm towards the home height (about 0.02 rad on every joint).
    """
    X = pose_of(q)
    if dz is None:
        dz = 0.008 if X[2] < HOME[2] else -0.008
    return np.asarray(KIN.joints_from_pose(X + np.array([dx, dy, dz, 0.0])), dtype=float)


def small_goal(rig: Rig, q: np.ndarray | None = None, t: float = 1.0, **fields):
    q0 = rig.wait_rest() if q is None else q
    target = nudge(q0)
    return goal_of(traj([(t, target, ZERO)]), **fields), target


# ---- measurements ----------------------------------------------------------------------------


def motion_stats(recs: list[tuple], names: list[str] = JOINTS) -> dict:
    if len(recs) < 2:
        return {"n": len(recs)}
    P = np.array([[r[3][r[2].index(n)] for n in names] for r in recs])
    V = np.array([[r[4][r[2].index(n)] if len(r[4]) else 0.0 for n in names] for r in recs])
    E = np.array([[r[5][r[2].index(n)] if len(r[5]) else 0.0 for n in names] for r in recs])
    S = np.array([r[1] for r in recs])
    dS = np.diff(S)
    good = dS > 1e-6
    acc = np.abs(np.diff(V, axis=0)[good] / dS[good, None]) if good.any() else np.zeros((1, 4))
    return {
        "n": len(recs),
        "qmin": float(np.nanmin(P)),
        "qmax": float(np.nanmax(P)),
        "finite": bool(np.isfinite(P).all()),
        "vmax": float(np.nanmax(np.abs(V))),
        "amax": float(np.nanmax(acc)) if acc.size else 0.0,
        "emax": float(np.nanmax(np.abs(E))),
        "step": float(np.nanmax(np.abs(np.diff(P, axis=0)))),
        "gap": float(dS.max()) if dS.size else 0.0,
        "disp": float(np.nanmax(np.abs(P - P[0]))),
        "P": P,
        "S": S,
    }


def limits_ok(st: dict) -> tuple[bool, str]:
    """Measured motion within the joint and drive limits (small margins for estimation)."""
    if st.get("n", 0) < 2:
        return True, ""
    bad = []
    if not st["finite"]:
        bad.append("non-finite q")
    if st["qmin"] < Q_MIN - 1e-3 or st["qmax"] > Q_MAX + 1e-3:
        bad.append(f"q in [{st['qmin']:.3f}, {st['qmax']:.3f}] rad outside limits")
    if st["vmax"] > V_MAX * 1.02:
        bad.append(f"|v| {st['vmax']:.1f} > {V_MAX} rad/s")
    if st["amax"] > A_MAX * 1.1:
        bad.append(f"|a| {st['amax']:.0f} > {A_MAX:.0f} rad/s2")
    if st["emax"] > TAU_MAX * 1.02:
        bad.append(f"|tau| {st['emax']:.3g} > {TAU_MAX} Nm")
    return not bad, "; ".join(bad)


class Case:
    """Collects checks of one case: ``check(cond, evidence)``; the first failures are reported."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.fails: list[str] = []
        self.notes: list[str] = []

    def check(self, cond: bool, evidence: str) -> bool:
        if not cond:
            self.fails.append(evidence)
        log(("ok   " if cond else "FAIL ") + evidence)
        return cond

    def note(self, evidence: str) -> None:
        self.notes.append(evidence)
        log("note " + evidence)


# ---- the campaign ----------------------------------------------------------------------------


class Campaign:
    def __init__(self, fidelity: str) -> None:
        self.fidelity = fidelity
        self.tmp = Path(tempfile.mkdtemp(prefix="par4_safety_"))
        self.rig = Rig()
        self.driver: Driver | None = None
        self.global_limit_violations: list[str] = []

    # -- driver lifecycle
    def start_driver(self, tag: str = "main", names: list[str] | None = None, **over) -> Driver:
        d = Driver(self.fidelity, self.tmp, tag, **over)
        d.wait_ready()
        self.rig.wait_ready(names=names)
        self.rig.wait_rest(names or JOINTS)
        return d

    def ensure_driver(self) -> str:
        """Between cases: a dead driver is restarted, an inactive or faulted one recovered."""
        if self.driver is None or not self.driver.alive():
            if self.driver is not None:
                self.driver.stop()
            self.driver = self.start_driver()
            return "driver restarted"
        notes = []
        for name, value in (
            ("hardware.encoder_dropout", False),
            ("hardware.stall_axis", 0),
        ):
            self.rig.set_param(name, value)
        state = self.rig.lifecycle_state()
        if state == "inactive":
            self.rig.lifecycle("activate")
            notes.append("activated")
        ok, msg = self.rig.trigger("enable")
        if ok is False:
            notes.append(f"enable refused: {msg}")
        self.rig.wait_rest(timeout=2.0)
        return ", ".join(notes)

    def sanity(self, case: Case, allow_enable: bool = False) -> bool:
        """The closing check of every case: alive, and a small valid goal succeeds."""
        d = self.driver
        if d is None or not d.alive():
            return case.check(False, f"driver process DEAD (exit {d.proc.proc.returncode})")
        if not self.rig.flowing(1.0):
            return case.check(False, "driver alive but joint_states stopped")
        g, target = small_goal(self.rig)
        run = self.rig.send(g)
        run.wait(6.0)
        if allow_enable and run.done and run.code == R.NOT_ACTIVE:
            ok, msg = self.rig.trigger("enable")
            case.note(f"valid goal after it needed ~/enable ({ok}, '{short(msg, 40)}')")
            g, target = small_goal(self.rig)
            run = self.rig.send(g)
            run.wait(6.0)
        ok = run.done and run.code == R.SUCCESSFUL and run.status == GoalStatus.STATUS_SUCCEEDED
        if ok:
            err = np.abs(self.rig.wait_rest(timeout=1.0) - target).max()
            ok = err < 0.01
            return case.check(ok, f"valid goal after: SUCCESSFUL, final error {err:.4f} rad")
        return case.check(False, f"valid goal after: {run.describe()}")

    def run(self, numbers: list[int]) -> int:
        self.driver = self.start_driver()
        results: dict[int, tuple[bool, str]] = {}
        t_start = time.monotonic()
        for n in numbers:
            case = Case(n)
            i0 = self.rig.mark()
            t0 = time.monotonic()
            try:
                getattr(self, f"case{n}")(case)
            except Exception as err:  # a campaign bug or a hung interface: report, go on
                case.check(False, f"exception {type(err).__name__}: {short(err, 120)}")
                if VERBOSE:
                    traceback.print_exc()
            # the motion of the whole case (joint_states of this driver) must stay in the limits
            recs = [r for r in self.rig.samples(i0) if list(r[2]) == JOINTS]
            lim_ok, why = limits_ok(motion_stats(recs))
            case.check(lim_ok, f"measured motion: {why}")
            with contextlib.suppress(Exception):
                if n != 6:
                    self.sanity(case, allow_enable=(n == 4))
            passed = not case.fails
            evidence = short("; ".join(case.fails[:3] if case.fails else case.notes), 240)
            results[n] = (passed, evidence)
            print(
                f"CASE {n} {'PASS' if passed else 'FAIL'} {evidence}"
                f"  [{time.monotonic() - t0:.1f}s]",
                flush=True,
            )
            try:
                note = self.ensure_driver()
                if note:
                    log(f"recovery after case {n}: {note}")
            except Exception as err:
                print(f"   (could not recover the driver after case {n}: {err})", flush=True)
        failed = [n for n, (p, _) in results.items() if not p]
        print(
            f"SUMMARY fidelity={self.fidelity}: {len(results) - len(failed)}/{len(results)} PASS"
            + (f"; FAIL: {','.join(map(str, failed))}" if failed else "")
            + f"  [{time.monotonic() - t_start:.0f}s]",
            flush=True,
        )
        return 1 if failed else 0

    def close(self) -> None:
        if self.driver is not None:
            self.driver.stop()
        _cleanup()
        self.rig.close()
        shutil.rmtree(self.tmp, ignore_errors=True)

    # -- helpers for cases
    def expect_rejected(
        self, case: Case, label: str, goal, codes: tuple[int, ...], timeout: float = 8.0
    ) -> GoalRun:
        i0 = self.rig.mark()
        run = self.rig.send(goal)
        run.wait(timeout)
        st = motion_stats(self.rig.samples(i0))
        moved = st.get("disp", 0.0)
        want = "/".join(code_name(c) for c in codes)
        ok = run.rejected_with(codes) and moved < 0.005
        if case.check(
            ok,
            f"{label}: want {want}, got {run.describe()}"
            + (f", robot moved {moved:.3f} rad" if moved >= 0.005 else ""),
        ):
            case.note(f"{label}: {code_name(run.code)}")
        if run.accepted and not run.done:
            with contextlib.suppress(Exception):
                run.cancel()
                run.wait(5.0)
        return run

    def recover_quietly(self) -> None:
        with contextlib.suppress(Exception):
            self.ensure_driver()

    # ---- cases -------------------------------------------------------------------------------

    def case1(self, case: Case) -> None:
        """Steps that need absurd accelerations: rejected LIMIT_VIOLATED, never leaving limits."""
        q = self.rig.wait_rest()
        g = goal_of(traj([(0.005, q + np.array([1.0, 0, 0, 0]), None)]))
        self.expect_rejected(case, "+1 rad @5ms", g, (R.LIMIT_VIOLATED,))
        self.recover_quietly()
        q = self.rig.wait_rest()
        g = goal_of(traj([(0.010, q + np.array([0.5, 0, 0, 0]), ZERO)]))
        self.expect_rejected(case, "+0.5 rad @10ms", g, (R.LIMIT_VIOLATED,))
        self.recover_quietly()

    def case2(self, case: Case) -> None:
        """A 0.2 rad step in 10 ms inside an otherwise slow trajectory (~12000 rad/s^2)."""
        q = self.rig.wait_rest()
        pts = [
            (0.0, q, ZERO),
            (0.1, q + np.array([0.01, 0, 0, 0]), ZERO),
            (0.11, q + np.array([0.21, 0, 0, 0]), ZERO),
            (0.6, q + np.array([0.21, 0, 0, 0]), ZERO),
        ]
        self.expect_rejected(case, "12000 rad/s2", goal_of(traj(pts)), (R.LIMIT_VIOLATED,))
        self.recover_quietly()

    def case3(self, case: Case) -> None:
        """Huge times: quick answer, no exit."""
        big = Duration(sec=2**31 - 1, nanosec=0)
        for label, t, via in (
            ("sec=2^31-1 action", big, "action"),
            ("sec=2^31-1 topic", big, "topic"),
            ("end 1e5 s", 1e5, "action"),
            ("end 3600 s", 3600.0, "action"),
        ):
            q = self.rig.wait_rest(timeout=2.0)
            target = nudge(q)
            tr = traj([(t, target, ZERO)])
            m = self.driver.mark()
            if via == "topic":
                if not wait_for(lambda: self.pub.get_subscription_count() > 0, 3.0):
                    case.check(False, f"{label}: nobody subscribes joint_trajectory")
                    continue
                self.pub.publish(tr)
                time.sleep(2.0)
                alive = self.driver.alive() and self.rig.flowing(0.5)
                lines = [
                    re.sub(r"^\[\w+\] \[[\d.]+\] \[par4_driver\]: ", "", ln)
                    for ln in self.driver.since(m)
                    if "par4_driver" in ln
                ]
                case.check(alive, f"{label}: driver alive={self.driver.alive()}")
                case.note(f"{label}: log '{short(lines[-1], 60) if lines else '(nothing)'}'")
                continue
            run = self.rig.send(goal_of(tr))
            run.wait_response(5.0)
            wait_for(lambda r=run: r.done or r.feedback > 0, 2.0 - (time.monotonic() - run.t_send))
            rt = run.response_time
            answered = rt is not None and rt < 2.0 and (run.done or run.feedback > 0)
            if run.done:
                what = f"rejected {code_name(run.code)} '{short(run.msg, 50)}'"
                answered = answered and bool(run.msg.strip()) and run.code != R.SUCCESSFUL
            elif run.feedback > 0:
                what = "accepted, executing"
            else:
                what = run.describe()
            rts = f"{rt:.2f}s" if rt is not None else "none"
            if case.check(answered, f"{label}: response {rts}, {what}"):
                case.note(f"{label}: {rts} {what.split(' ')[0]} {code_name(run.code)}")
            case.check(self.driver.alive(), f"{label}: driver alive")
            if run.accepted and not run.done:
                c = run.cancel()
                run.wait(5.0)
                case.check(
                    run.done and run.code == R.CANCELED,
                    f"{label}: cancel of the running goal -> {run.describe()}"
                    + ("" if c is not None else " (no cancel response)"),
                )
            self.rig.wait_rest(timeout=2.0)

    @property
    def pub(self):
        return self.rig.pub

    def case4(self, case: Case) -> None:
        """Goal sent while inactive (after ~/enable), then activate: no jump."""
        r = self.rig
        q = r.wait_rest()
        ok = r.lifecycle("deactivate")
        case.check(bool(ok), f"deactivate -> {ok}")
        en_ok, en_msg = r.trigger("enable")
        case.note(f"enable while inactive: {en_ok} '{short(en_msg, 40)}'")
        # +0.2 rad on every joint, mechanism-consistent (the pose moved down, through the IGM)
        X = pose_of(q)
        lo, hi = -0.15, 0.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            dq = np.mean(KIN.joints_from_pose(X + np.array([0, 0, mid, 0])) - q)
            lo, hi = (lo, mid) if dq > 0.2 else (mid, hi)
        target = np.asarray(
            KIN.joints_from_pose(X + np.array([0, 0, 0.5 * (lo + hi), 0])), dtype=float
        )
        run = r.send(goal_of(traj([(1.0, target, ZERO)])))
        run.wait_response(5.0)
        wait_for(lambda: run.done, 1.0)
        before = run.describe()
        i0 = r.mark()
        act = r.lifecycle("activate")
        case.check(bool(act), f"activate -> {act}")
        run.wait(4.0)
        time.sleep(max(0.0, 1.8 - (time.monotonic() - run.t_send)))
        st = motion_stats(r.samples(i0 - 2))
        step = st.get("step", 0.0)
        case.check(step < 0.02, f"max joint_states step after activate {step:.4f} rad")
        refused = run.done and run.code == R.NOT_ACTIVE and bool(run.msg.strip())
        executed = run.done and run.code == R.SUCCESSFUL
        case.check(
            refused or executed,
            f"goal while inactive: {run.describe()}" + (f" (before activate: {before})"),
        )
        if refused:
            case.note(f"refused {code_name(run.code)}, max step {step:.4f} rad")
        elif executed:
            case.note(f"re-validated and executed, max step {step:.4f} rad")

    def case5(self, case: Case) -> None:
        """Cancel a queued (future-stamped) goal before its start."""
        r = self.rig
        q0 = r.wait_rest()
        qa = nudge(q0)
        dz_a = pose_of(qa)[2] - pose_of(q0)[2]
        qb = nudge(q0, dz=-dz_a)  # the other way
        i0 = r.mark()
        run_a = r.send(goal_of(traj([(2.0, qa, ZERO)])))
        run_a.wait_response(3.0)
        time.sleep(0.1)
        run_b = r.send(goal_of(traj([(1.0, qb, ZERO)], stamp=r.stamp_in(0.5))))
        t_b = time.monotonic()
        run_b.wait_response(3.0)
        cresp = run_b.cancel(3.0) if run_b.accepted else None
        t_cancel = time.monotonic() - t_b
        run_b.wait(5.0)
        run_a.wait(6.0)
        qend = r.wait_rest()
        st = motion_stats(r.samples(i0))
        P = st.get("P", np.zeros((1, 4)))
        sign = np.sign(qa - q0)
        toward_b = float(np.max(-(P - q0) * sign))  # movement opposite to A (towards B)
        ccode = None if cresp is None else cresp.return_code
        case.check(
            run_b.accepted and run_b.done and run_b.code == R.CANCELED,
            f"queued goal: {run_b.describe()} (cancel rc {ccode} after {t_cancel:.2f}s of 0.5)",
        )
        case.check(
            run_a.done and run_a.code == R.SUCCESSFUL,
            f"running goal: {run_a.describe()}",
        )
        err_a = float(np.abs(qend - qa).max())
        case.check(
            err_a < 0.006 and toward_b < 0.003,
            f"robot ends {err_a:.4f} rad from A, moved {toward_b:.4f} rad towards B",
        )
        case.note(
            f"queued {code_name(run_b.code)} (cancel after {t_cancel:.2f}s), running "
            f"{code_name(run_a.code)}, {toward_b:.4f} rad towards B"
        )

    def case6(self, case: Case) -> None:
        """joint_names parameter: reversed standard names, then a1..a4."""
        r = self.rig
        self.driver.stop()
        self.driver = None
        for names in (["joint_4", "joint_3", "joint_2", "joint_1"], ["a1", "a2", "a3", "a4"]):
            tag = "".join(n[-1] for n in names)
            d = None
            try:
                i_start = r.mark()
                d = Driver(self.fidelity, self.tmp, f"names{tag}", joint_names=names)
                d.wait_ready()
                r.wait_ready(names=None)
                wait_for(lambda i=i_start: len(r.samples(i)) > 10, 3.0)
                published = list(r.latest()[2])
                case.check(
                    sorted(published) == sorted(names),
                    f"names {names}: joint_states names {published}",
                )
                if sorted(published) != sorted(names):
                    continue
                q_int = r.wait_rest(names=names)  # internal order = parameter order
                t_int = nudge(q_int, dx=0.004, dy=0.002, dz=0.0)  # every joint a different delta
                target = dict(zip(names, t_int, strict=True))
                delta = {n: target[n] - q for n, q in zip(names, q_int, strict=True)}
                send_names = sorted(names)  # a different order than the parameter's
                g = goal_of(traj([(1.0, [target[n] for n in send_names], ZERO)], send_names))
                run = r.send(g)
                run.wait(6.0)
                ok = run.done and run.code == R.SUCCESSFUL
                case.check(ok, f"names {tag}: goal {run.describe()}")
                if not ok:
                    continue
                q_after = r.wait_rest(names=names, timeout=1.5)
                err = {n: q_after[i] - target[n] for i, n in enumerate(names)}
                worst = max(err, key=lambda n: abs(err[n]))
                moved = {n: q_after[i] - q_int[i] for i, n in enumerate(names)}
                key = names[-1] if tag == "4321" else "a1"
                case.note(f"{tag}: '{key}' moved {moved[key]:+.4f}/{delta[key]:+.4f} rad")
                case.check(
                    abs(err[worst]) < 0.004,
                    f"names {tag}: '{key}' commanded d={delta[key]:+.4f} moved "
                    f"{moved[key]:+.4f} rad (worst {worst} err {err[worst]:+.4f})",
                )
            except Exception as err:
                case.check(False, f"names {names}: {type(err).__name__}: {short(err, 80)}")
            finally:
                if d is not None:
                    alive = d.alive()
                    d.stop()
                    case.check(alive, f"names {tag}: driver alive at the end")
        self.driver = self.start_driver()
        self.sanity(case)

    def case7(self, case: Case) -> None:
        """joint_1 alone +0.5 rad: the closed chain cannot assemble."""
        q = self.rig.wait_rest()
        tgt = q + np.array([0.5, 0, 0, 0])
        try:
            KIN.pose_from_joints(tgt, seed=HOME)
            case.note("(model: DGM converged for the target!)")
        except Exception:
            pass
        run = self.expect_rejected(
            case, "joint_1 +0.5 rad", goal_of(traj([(2.0, tgt, ZERO)])), (R.LIMIT_VIOLATED,)
        )
        if run.done and run.code == R.LIMIT_VIOLATED:
            msg = run.msg
            has_time = re.search(r"\bt\s*=\s*-?[\d.]+|[\d.]+\s*s\b|time", msg, re.I)
            has_reason = re.search(
                r"assembl|workspace|clos|unreachable|DGM|mechanism|reach|chain", msg, re.I
            )
            case.check(
                bool(has_time and has_reason),
                f"message names time={bool(has_time)} reason={bool(has_reason)}: "
                f"'{short(msg, 80)}'",
            )
        self.recover_quietly()

    def case8(self, case: Case) -> None:
        """Invalid tolerances and efforts: rejected with a message."""
        nan = float("nan")
        variants = [
            ("path_tol -0.05", {"path_tolerance": [-0.05] * 4}, None),
            ("goal_tol -0.005", {"goal_tolerance": [-0.005] * 4}, None),
            ("goal_tol NaN", {"goal_tolerance": [nan] * 4}, None),
            ("path_tol NaN", {"path_tolerance": [nan] * 4}, None),
            ("goal_time_tol -1s", {"goal_time_tolerance": Duration(sec=-1, nanosec=0)}, None),
            ("effort 1e6", {}, [1e6] * 4),
        ]
        for label, fields, effort in variants:
            q = self.rig.wait_rest(timeout=2.0)
            target = nudge(q)
            g = goal_of(traj([(1.0, target, ZERO, effort)]), **fields)
            self.expect_rejected(case, label, g, (R.INVALID_GOAL, R.LIMIT_VIOLATED))
            self.recover_quietly()

    def case9(self, case: Case) -> None:
        """Run-time parameters: invalid values refused with a reason; valid ones accepted."""
        r = self.rig
        nan = float("nan")
        bad = [
            ("update_rate", -5.0),
            ("update_rate", 0.0),
            ("update_rate", 1e9),
            ("joint_states_rate", -1.0),
            ("following_error_limit", -1.0),
            ("max_period", -1.0),
            ("stop_velocity", 0.0),
            ("start_tolerance", nan),
            ("hardware.plugin", "nonexistent"),
            ("hardware.noise_std", -1.0),
            ("hardware.noise_std", nan),
        ]
        defaults = self.driver.defaults
        accepted = []
        for name, value in bad:
            ok, reason = r.set_param(name, value)
            now = r.get_param(name)
            tag = f"{name}={value}"
            case.check(
                ok is False and bool(reason.strip()),
                f"{tag}: successful={ok} reason='{short(reason, 40)}' (now {now})",
            )
            if ok is not False:
                accepted.append(tag)
                key = name.split(".")[-1]
                orig = (
                    defaults["hardware"][key] if name.startswith("hardware.") else defaults[name]
                )
                r.set_param(name, orig)  # restore, so later checks are not poisoned
            case.check(self.driver.alive(), f"{tag}: driver alive")
            if not self.driver.alive():
                return
        ok, reason = r.set_param("path_tolerance", 0.04)
        case.check(ok is True, f"path_tolerance=0.04: successful={ok} '{short(reason, 40)}'")
        r.set_param("path_tolerance", 0.05)
        i0 = r.mark()
        time.sleep(1.0)
        rate = r.mark() - i0
        case.check(180 < rate < 320, f"joint_states rate after: {rate}/s")
        case.note(f"{len(bad) - len(accepted)}/{len(bad)} invalid refused with a reason")
        if accepted:
            case.note(f"accepted: {', '.join(accepted)}")

    def case10(self, case: Case) -> None:
        """Burst: 50 valid goals within 20 ms; every one answered, every accepted one ends."""
        r = self.rig
        q = r.wait_rest()
        target = nudge(q)
        goals = [goal_of(traj([(1.0, target, ZERO)])) for _ in range(50)]
        t0 = time.monotonic()
        runs = [r.send(g) for g in goals]
        burst = time.monotonic() - t0
        wait_for(lambda: all(x.responded for x in runs), 10.0)
        wait_for(lambda: all(x.done for x in runs if x.accepted), 15.0)
        resp = sum(x.responded for x in runs)
        acc = [x for x in runs if x.accepted]
        ended = [x for x in acc if x.done]
        by: dict[str, int] = {}
        for x in ended:
            by[code_name(x.code)] = by.get(code_name(x.code), 0) + 1
        summary = ", ".join(f"{k} {v}" for k, v in sorted(by.items()))
        case.check(
            resp == 50 and len(ended) == len(acc),
            f"sent in {burst * 1e3:.0f} ms: {resp}/50 responses, {len(acc)} accepted, "
            f"{len(ended)} results ({summary})",
        )
        case.note(
            f"sent in {burst * 1e3:.0f} ms, {resp}/50 answered, {len(ended)}/{len(acc)} ended: "
            f"{summary}"
        )
        # not required by the issue, but worth knowing: which goal (in send order) won
        winners = [i + 1 for i, x in enumerate(runs) if x.done and x.code == R.SUCCESSFUL]
        case.note(f"SUCCESSFUL: goal #{winners} of 50 in send order")

    def case11(self, case: Case) -> None:
        """Encoder dropout: ~/enable must not report success while the fault persists."""
        r = self.rig
        g, _ = small_goal(r, t=1.5)
        run = r.send(g)
        run.wait_response(3.0)
        time.sleep(0.3)
        ok, reason = r.set_param("hardware.encoder_dropout", True)
        case.check(ok is True, f"inject dropout: {ok} '{short(reason, 30)}'")
        run.wait(5.0)
        case.note(f"goal during dropout: {run.describe()}")
        case.check(
            run.done and run.code not in (R.SUCCESSFUL, None) and bool(run.msg.strip()),
            f"goal during dropout: {run.describe()}",
        )
        time.sleep(0.3)
        en_ok, en_msg = r.trigger("enable")
        case.check(
            en_ok is False and bool(en_msg.strip()),
            f"enable with dropout on: success={en_ok} '{short(en_msg, 60)}'",
        )
        if en_ok is False:
            case.check(
                bool(re.search(r"encoder|dropout|hardware|feedback|sensor|read", en_msg, re.I)),
                f"enable refusal says what: '{short(en_msg, 60)}'",
            )
        r.set_param("hardware.encoder_dropout", False)
        time.sleep(0.3)
        en_ok, en_msg = r.trigger("enable")
        case.check(en_ok is True, f"enable after clearing: {en_ok} '{short(en_msg, 40)}'")

    def case12(self, case: Case) -> None:
        """A goal stopped by a fault is logged once, with its code and reason."""
        r = self.rig
        q = r.wait_rest()
        target = nudge(q, dz=0.05 if pose_of(q)[2] < HOME[2] else -0.05)  # ~0.13 rad
        m = self.driver.mark()
        run = r.send(goal_of(traj([(2.0, target, ZERO)])))
        run.wait_response(3.0)
        time.sleep(0.5)
        ok, reason = r.set_param("hardware.stall_axis", 2)
        case.check(ok is True, f"inject stall_axis=2: {ok} '{short(reason, 30)}'")
        run.wait(6.0)
        time.sleep(0.5)
        r.set_param("hardware.stall_axis", 0)
        if run.done and run.code == R.SUCCESSFUL:
            # the goal "succeeded" with axis 2 stalled: only fine if the axis really got there
            err2 = abs(r.wait_rest(timeout=1.0)[1] - target[1])
            if not case.check(err2 < 0.01, f"stalled goal SUCCESSFUL, joint_2 {err2:.3f} off"):
                return
            case.note(f"{self.fidelity} mock ignores stall_axis; fault by encoder_dropout")
            r.wait_rest()
            q = r.wait_rest()
            m = self.driver.mark()
            run = r.send(goal_of(traj([(2.0, nudge(q), ZERO)])))
            run.wait_response(3.0)
            time.sleep(0.5)
            r.set_param("hardware.encoder_dropout", True)
            run.wait(6.0)
            time.sleep(0.5)
            r.set_param("hardware.encoder_dropout", False)
        if not (run.done and run.code not in (R.SUCCESSFUL, None)):
            case.check(False, f"faulted goal not stopped by the fault: {run.describe()}")
            return
        name = code_name(run.code)
        lines = [ln for ln in self.driver.since(m) if "[par4_driver]" in ln or "par4" in ln]
        frag = run.msg.strip()[:25]
        pat_code = re.compile(rf"\b{name}\b|code\s*[=:]?\s*{run.code}\b")
        with_code = [ln for ln in lines if pat_code.search(ln)]
        with_both = [ln for ln in with_code if frag and frag in ln]
        log("driver lines:\n      " + "\n      ".join(lines[-8:]))
        case.check(
            len(with_both) == 1,
            f"result {name} '{short(run.msg, 50)}': logged with code+reason "
            f"{len(with_both)}x (lines with code {len(with_code)}, new lines {len(lines)})",
        )
        en_ok, en_msg = r.trigger("enable")
        once = re.sub(r"^\[\w+\] \[[\d.]+\] ", "", with_both[0]) if with_both else "-"
        case.note(f"logged once: '{short(once, 80)}'")
        log(f"enable after stall cleared: {en_ok} {en_msg}")

    def case13(self, case: Case) -> None:
        """Messages: t = 0 at current is no OLD_HEADER_TIMESTAMP; NOT_ACTIVE wording; length."""
        r = self.rig
        q = r.wait_rest()
        run = r.send(goal_of(traj([(0.0, q, ZERO)])))
        run.wait(5.0)
        case.check(
            run.done and run.code != R.OLD_HEADER_TIMESTAMP,
            f"t=0 at current: {run.describe()}",
        )
        case.note(f"t=0: {code_name(run.code)}")
        self.recover_quietly()
        # NOT_ACTIVE while lifecycle-inactive
        ok = r.lifecycle("deactivate")
        g, _ = small_goal(r)
        run = r.send(g)
        run.wait(5.0)
        says_enable = bool(re.search(r"call\s+\S*enable|~/enable|enable service", run.msg, re.I))
        case.check(
            run.done and run.code == R.NOT_ACTIVE and not says_enable,
            f"inactive (deactivate {ok}): {run.describe()}",
        )
        case.note(f"inactive: '{short(run.msg, 50)}'")
        r.lifecycle("activate")
        r.trigger("enable")
        r.wait_rest()
        # 200000 points, every one out of the position limits and with the same time stamp;
        # then as many as the driver's max_points allows (if it has one), so that the point
        # checks themselves (not only the count) run on every point
        sizes = [200000]
        limit = r.get_param("max_points")
        if isinstance(limit, int) and 0 < limit < 200000:
            sizes.append(limit)
        for n in sizes:
            q = r.wait_rest()
            msg = JointTrajectory()
            msg.joint_names = JOINTS
            bad_q = [3.0, float(q[1]), float(q[2]), float(q[3])]
            pts = []
            for _ in range(n):
                p = JointTrajectoryPoint()
                p.positions = bad_q
                p.velocities = ZERO
                p.time_from_start = Duration(sec=1, nanosec=0)
                pts.append(p)
            msg.points = pts
            run = r.send(goal_of(msg))
            run.wait(30.0)
            length = len(run.msg)
            case.check(
                run.done and run.code != R.SUCCESSFUL and 0 < length < 2000,
                f"{n} bad points: {code_name(run.code)}, error_string {length} chars",
            )
            case.note(f"{n} bad points: {code_name(run.code)} '{short(run.msg, 60)}'")

    def big_circle(self, q0: np.ndarray, n: int, radius: float = 0.005) -> JointTrajectory:
        """n points 1 ms apart: a circle of ``radius`` through the current pose, IGM joints."""
        X0 = pose_of(q0)
        T = n * 1e-3
        t = np.arange(1, n + 1) * 1e-3
        u = t / T
        phi = 2 * np.pi * (u - np.sin(2 * np.pi * u) / (2 * np.pi))  # zero speed at both ends
        phid = 2 * np.pi * (1 - np.cos(2 * np.pi * u)) / T
        X = np.tile(X0 - np.array([radius, 0, 0, 0]), (n, 1))
        X[:, 0] += radius * np.cos(phi)
        X[:, 1] += radius * np.sin(phi)
        Xd = np.zeros((n, 4))
        Xd[:, 0] = -radius * np.sin(phi) * phid
        Xd[:, 1] = radius * np.cos(phi) * phid
        Q = np.asarray(KIN.joints_from_pose(X), dtype=float)
        Qd = np.asarray(KIN.joint_velocity(X, Q, Xd), dtype=float)
        Ql, Qdl = Q.tolist(), Qd.tolist()
        msg = JointTrajectory()
        msg.joint_names = JOINTS
        pts = []
        for k in range(n):
            p = JointTrajectoryPoint()
            p.positions = Ql[k]
            p.velocities = Qdl[k]
            ns = (k + 1) * 1_000_000
            p.time_from_start = Duration(sec=ns // 10**9, nanosec=ns % 10**9)
            pts.append(p)
        msg.points = pts
        return msg

    def big_goal(self, case: Case, n: int) -> GoalRun:
        """Send an n-point circle; if accepted, let it run 3 s and cancel it; check the gaps."""
        r = self.rig
        msg = self.big_circle(r.wait_rest(), n)
        i0 = r.mark()
        s_send = time.monotonic()
        run = r.send(goal_of(msg))
        run.wait_response(30.0)
        wait_for(lambda: run.done or run.feedback > 0, 30.0)
        rt = run.response_time
        rts = "no response" if rt is None else f"response {rt:.1f}s"
        label = f"{n} points"
        if run.accepted and not run.done:
            time.sleep(3.0)
            t_c = time.monotonic()
            cresp = run.cancel(10.0)
            crc = "no cancel response" if cresp is None else f"cancel rc {cresp.return_code}"
            run.wait(20.0)
            t_end = f"{time.monotonic() - t_c:.1f}s" if run.done else ">20s"
            case.check(
                run.done and run.code == R.CANCELED,
                f"{label}: accepted ({rts}), ran 3 s, {crc}, result after {t_end}: "
                f"{run.describe()}",
            )
        elif run.done:
            clear = bool(re.search(r"\d", run.msg)) and run.code != R.SUCCESSFUL
            case.check(clear, f"{label}: rejected ({rts}): {run.describe()}")
            case.note(f"{label}: rejected {code_name(run.code)} '{short(run.msg, 60)}'")
        else:
            case.check(False, f"{label}: no answer within 30 s ({run.describe()})")
        time.sleep(0.3)
        recs = r.samples(max(0, i0 - 250))
        st = motion_stats(recs)
        gap = st.get("gap", 1.0)
        where = ""
        if st.get("n", 0) > 2:
            k = int(np.argmax(np.diff(st["S"])))
            where = f" at {recs[k][0] - s_send:+.1f}s after the send"
        case.check(
            gap < 0.05,
            f"{label}: joint_states stamp gap {gap * 1e3:.0f} ms{where} ({rts})",
        )
        return run

    def case14(self, case: Case) -> None:
        """A valid 200000-point goal (5 mm circle, 200 s) must not stall the control loop."""
        run = self.big_goal(case, 200000)
        limit = self.rig.get_param("max_points")
        if run.done and run.code != R.SUCCESSFUL and isinstance(limit, int) and limit < 200000:
            # rejected as too long: the longest goal the driver takes must not stall it either
            self.recover_quietly()
            self.big_goal(case, limit)


def main() -> int:
    global VERBOSE
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fidelity", choices=["ideal", "servo"], default="servo")
    ap.add_argument("--only", default="", help="comma-separated case numbers (default: all)")
    ap.add_argument("-v", "--verbose", action="store_true", help="print every check")
    args = ap.parse_args()
    VERBOSE = args.verbose
    numbers = [int(x) for x in args.only.split(",") if x.strip()] or list(range(1, 15))
    rclpy.init()
    camp = Campaign(args.fidelity)
    print(
        f"par4 safety campaign: fidelity={args.fidelity}, ROS_DOMAIN_ID="
        f"{os.environ['ROS_DOMAIN_ID']}, cases {numbers}",
        flush=True,
    )
    try:
        return camp.run(numbers)
    finally:
        camp.close()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
