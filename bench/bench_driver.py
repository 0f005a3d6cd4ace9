"""Driver benchmark: timing against this machine's floor, motion under load, CPU per process.

Runs the installed ``driver`` (servo mock) and ``state`` executables as a user would, this
machine's floor beside them (``floor.py``: a bare ``SCHED_FIFO`` loop that only waits for 1 ms
deadlines, and a bare rclpy relay joint_states → PoseStamped), and in this process a client that
cycles the Adept cycle back to back (queued goals). Phases: holding (a third of ``--seconds``),
cycling, cycling with a competing busy process on each core (``floor.py busy``). Rows:

- loop overruns (periods > 1.5 ms) of the driver and of the bare loop over the same window, and
  their ratio (target while cycling: ≤ 1.2: the vCPUs are preempted by their host, so a count of
  zero is below the floor), from the driver's /diagnostics and the bare loop's own count;
- joint_states → tcp_pose latency: reception here minus the joint_states' publication by the
  driver, as the middleware timestamps them; the same for the relay's PoseStamped; p99 ratio
  state node / relay (target ≤ 1.5);
- servo following error in motion (the driver's own |desired − measured| at every period) and
  at the stop points (|planned − measured| at the joint states within 2 ms of the moves' ends,
  the plan taken at each state's stamp), without and with the load (thesis prototype: 0.18 deg
  and 0.03 deg; target ≤ 0.2 deg in motion), and the goals rejected or aborted (target 0);
- CPU per process, from /proc (utime + stime deltas over the phase's wall time, % of one core):
  the loop process (the driver's child), the driver node, the state node (targets holding: ≤ 20,
  ≤ 5, ≤ 10 %), the bare loop and the relay; and where the loop's period goes (spin before the
  deadline, work, lateness past it, µs per period) from its own accounting.

Usage: ``python bench/bench_driver.py [--seconds 60]``; ``--activation``: only the ROS-free
cost of the period in which a queued goal falls due at the robot at rest (``activation_study``);
``--validation``: only the ROS-free CPU time of the driver's check of a pick-cycle goal
(``validation_study``), the former all-samples joint-limit check beside it.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from benchlib import report
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped

from par4_driver.control.controller import execution_limits
from par4_driver.control.execution import ResultCode, plan_from_points
from par4_driver.model.config import JOINT_NAMES as JOINTS
from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.motion.cycle import MoveOptions, plan_move
from par4_planner.ros.client import StackClient
from par4_planner.ros.processes import start_node, stop_node
from par4_planner.tools.adept_demo import PICK, PLACE, concatenate, params_file

FLOOR = Path(__file__).resolve().parent / "floor.py"
CLK_TCK = os.sysconf("SC_CLK_TCK")


# ---- /proc --------------------------------------------------------------------------------


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (its threads included), from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # fields 14, 15 of proc(5)


def loop_child(driver_pid: int) -> int:
    """The control loop process: the driver's ``multiprocessing`` spawn child."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if ppid == driver_pid and b"spawn_main" in cmdline:
            return int(entry.name)
    raise RuntimeError(f"no control loop process among the children of {driver_pid}")


class CpuMeter:
    """CPU seconds of named processes at phase boundaries."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.marks: list[tuple[float, dict[str, float]]] = []

    def mark(self) -> None:
        self.marks.append((time.monotonic(), {n: cpu_seconds(p) for n, p in self.pids.items()}))

    def percent(self, i: int, j: int) -> dict[str, float]:
        """% of one core of each process between marks ``i`` and ``j``."""
        (t0, c0), (t1, c1) = self.marks[i], self.marks[j]
        return {n: 100.0 * (c1[n] - c0[n]) / (t1 - t0) for n in self.pids}


# ---- floor processes ------------------------------------------------------------------------


def start_floor(kind: str) -> subprocess.Popen:
    """Start ``floor.py <kind>`` and wait for its ready line."""
    proc = subprocess.Popen(
        [sys.executable, str(FLOOR), kind],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    line = proc.stdout.readline()  # type: ignore[union-attr]
    if "ready" not in line:
        proc.kill()
        raise RuntimeError(f"floor.py {kind} did not start: {line!r}")
    return proc


def stop_floor(proc: subprocess.Popen) -> str:
    """SIGINT a floor process; return what it printed last."""
    proc.send_signal(2)
    try:
        out, _ = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


# ---- the run --------------------------------------------------------------------------------


class Diagnostics:
    """The driver's control-loop statistics as they arrive (monotonic arrival time, stats)."""

    def __init__(self) -> None:
        self.items: list[tuple[float, dict[str, float]]] = []

    def on_msg(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "par4_driver: control loop" and st.values:
                stats = {kv.key: float(kv.value) for kv in st.values}
                self.items.append((time.monotonic(), stats))

    def latest(self) -> tuple[float, dict[str, float]]:
        return self.items[-1] if self.items else (time.monotonic(), {})


def cycle_for(
    client: StackClient, cycle, seconds: float, recover, ahead: int = 3
) -> tuple[list[float], list, int]:
    """Cycle back to back for ``seconds``, keeping ``ahead`` goals queued beyond the running one
    (the driver's ``queue_depth`` is 4): a client that falls behind by up to ``ahead`` cycles
    still keeps the chain. Returns the stamped starts, the results in order, and how many times
    the chain broke.

    Each stamp is decided just before its goal is sent: the next cycle's slot in the chain, or,
    when this client fell behind by more than the queue covers, now plus twice the longest
    acceptance seen (a goal the driver can only check after its trajectory ended would be
    refused as OLD_HEADER_TIMESTAMP: under load acceptance took up to 0.5 s). When a goal fails
    (a watchdog stop, a rejection), the goals queued behind it are drained and ``recover()``
    brings the robot back to the cycle's start from where it is, so one failure counts once.
    """
    starts, results, handles = [], [], collections.deque()
    slot = client.now() + 0.3
    accept = 0.05  # longest acceptance so far [s]
    breaks = 0
    t_end = time.monotonic() + seconds
    while True:
        while time.monotonic() < t_end and len(handles) <= ahead:
            t_send = client.now()
            start = max(slot, t_send + 2 * accept)
            handles.append(client.send(client.trajectory(cycle, start=start)))
            accept = max(accept, client.now() - t_send)
            starts.append(start)
            slot = start + cycle.t[-1]
        if not handles:
            return starts, results, breaks
        res = client.result(handles.popleft(), timeout=60)
        results.append(res)
        if res.error_code != 0:
            breaks += 1
            while handles:  # the chain behind it is void; keep its results for the counts
                results.append(client.result(handles.popleft(), timeout=60))
            recover()
            slot = client.now() + 0.3


def stop_point_errors(client, plan, starts, results, t_stops) -> np.ndarray:
    """|planned stop point − measured| [rad] at each move's end (the closest joint state)."""
    js_t = np.array([s for _, s, _ in client.joint_states])
    js_q = np.array(
        [[m.position[m.name.index(n)] for n in JOINTS] for _, _, m in client.joint_states]
    )
    err = []
    for _, r in zip(starts, results, strict=True):
        if r.error_code != 0:
            continue  # a rejected cycle did not move
        # when it really started (the driver slips a late goal's schedule: not its stamp)
        s0 = r.actual_start.sec + r.actual_start.nanosec * 1e-9
        for t_rel in t_stops:
            # the joint states within 2 ms of the stop instant, each against the plan at its
            # own stamp (a state 1 ms off the instant is ~0.03 deg away at 1000 rad/s²)
            near = np.flatnonzero(np.abs(js_t - (s0 + t_rel)) <= 0.002)
            if near.size:
                q_plan = plan.sample(js_t[near] - s0)[0]
                err.append(np.abs(js_q[near] - q_plan).max())
    return np.array(err)


def latency(poses, published, t0: float, t1: float) -> np.ndarray:
    """Reception of each pose stamped in [t0, t1] minus its joint state's publication [s]."""
    return np.array([a - published[s] for a, s, _ in poses if t0 <= s <= t1 and s in published])


def p99(x: np.ndarray) -> float:
    return float(np.percentile(x, 99) * 1e3) if x.size else float("nan")


def ratio(a: float, b: float) -> float:
    """a / b, with 0 / 0 = 0 (no overrun beside no overrun) and x / 0 = inf."""
    if b == 0:
        return 0.0 if a == 0 else math.inf
    return a / b


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def activation_study(dyn: Dynamics, repeats: int = 20) -> None:
    """The control period in which a queued goal falls due at the robot at rest (ROS-free).

    A controller on the ideal mock runs PICK → PLACE, then waits ~0.1 s at rest with the next
    move (PLACE → PICK, time-bound: 2 ms start tolerance) queued; its stamp falls at a phase of
    0, 0.5 or 0.9 of a period after the period before it. The wall time of ``Controller.step``
    in that period (median and max of ``repeats``) beside the median step of the periods around
    it, and the goal's start against its stamp: the baseline is the phase-0 activation.
    """
    from par4_driver.control.controller import Controller, ControllerParams
    from par4_driver.hardware.mock import MockHardware

    period = 1e-3
    home = np.r_[dyn.kin.home_pose[:3], 0.0]
    to_pick = plan_move(dyn.config, home, PICK, MoveOptions(), dynamics=dyn)
    go = plan_move(dyn.config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    back = plan_move(dyn.config, PLACE, PICK, MoveOptions(), dynamics=dyn)
    limits = execution_limits(dyn.config)

    def plan_of(samples, start: float, tolerance: float):
        p = plan_from_points(
            list(JOINTS),
            samples.t.tolist(),
            samples.q.tolist(),
            samples.qd.tolist(),
            samples.qdd.tolist(),
            samples.tau.tolist(),
            limits,
        )
        p.start, p.start_tolerance = start, tolerance
        return p

    rows = []
    for phase in (0.0, 0.5, 0.9):
        due, around, slips = [], [], []
        for _ in range(repeats):
            hw = MockHardware()
            hw.configure(dyn.config, {"fidelity": "ideal"})
            hw.activate()
            ctl = Controller(dyn.config, hw, ControllerParams())
            ctl.step(0.0)
            ctl.enable(0.0)
            ctl.submit(plan_of(to_pick.samples, 0.0, math.inf), 0.0)
            k = 0
            while k * period < to_pick.duration + 0.6:  # at PICK, the goal tolerance met
                k += 1
                ctl.step(k * period)
            t0 = k * period
            ctl.submit(plan_of(go.samples, t0 + 0.01, math.inf), t0)
            s1 = t0 + round((0.01 + go.duration + 0.1) / period) * period + phase * period
            ctl.submit(plan_of(back.samples, s1, 0.002), t0)
            goal = ctl.queue[-1]
            while k * period < s1 + 0.005:
                k += 1
                t = k * period
                w = time.perf_counter()
                ctl.step(t)
                dt = time.perf_counter() - w
                if t - period < s1 - 1e-12 <= t:
                    due.append(dt)
                elif s1 - 0.005 < t < s1 + 0.005:
                    around.append(dt)
            slips.append(goal.plan.start - s1)
        d, a = np.array(due) * 1e3, np.array(around) * 1e3
        rows.append(
            [
                f"{phase:g}",
                f"{np.median(d):.2f} / {d.max():.2f}",
                f"{np.median(a):.2f}",
                f"{max(slips) * 1e3:.3f}",
            ]
        )
    report(
        "bench_driver_activation",
        ["stamp phase [period]", "step at the start p50/max [ms]", "other steps p50 [ms]",
         "start - stamp max [ms]"],
        rows,
        note="a queued time-bound goal due at the robot at rest; baseline: phase 0 (on a period)",
    )  # fmt: skip


def validation_study(n: int = 30, repeats: int = 3) -> None:
    """CPU time of the driver's check of one conveyor pick cycle as the planner sends it (1 ms
    points): ``plan_from_msg`` + ``MotionChecker.check_plan``, the goal's whole validation in
    the node before it is answered. Baseline, in the same run on the same plans: the joint
    limits sampled at 32 points in every segment as before (``segment_bounds`` not used).
    Best of ``repeats`` per goal (this VM's host takes the CPU away at random)."""
    from par4_driver.control import validation as va
    from par4_driver.control.controller import ControllerParams, motion_checker
    from par4_driver.ros.conversions import plan_from_msg
    from par4_planner.conveyor.belt import BeltConfig, BeltEstimator
    from par4_planner.conveyor.intercept import CycleConfig, CyclePlanner, InterceptionError
    from par4_planner.conveyor.tracking import Detection, Tracker
    from par4_planner.motion.cycle import Law
    from par4_planner.ros.client import trajectory_msg

    config = load_robot_config()
    robot = config.with_payload(0.1)
    v = 0.5
    belt = BeltEstimator(BeltConfig())
    for k in range(30):
        belt.update(100.0 + 0.01 * k, v * 0.01 * k, v, True)
    opts = MoveOptions(law=Law.TIME_OPTIMAL, rise=0.02, corner=0.025, topp_step=4e-3)
    cp = CyclePlanner(robot, CycleConfig(options=opts), Dynamics(robot))
    rng = np.random.default_rng(1)
    msgs = []
    while len(msgs) < n:
        x, y = rng.uniform(-0.72, -0.55), rng.uniform(-0.12, 0.12)
        det = Detection(f"o{len(msgs)}", "box", 100.25, (x, y, -0.70), rng.uniform(-3, 3), 0.125)
        track, _ = Tracker(belt).update(det)
        try:
            msgs.append(trajectory_msg(cp.plan(track, belt, v, 100.3).samples, 1.0))
        except InterceptionError:
            continue
    limits = execution_limits(config)
    checker = motion_checker(config, ControllerParams())

    def sampled(plan) -> None:  # the check before segment_bounds
        checker._check_limits(*va.dense_samples(plan, checker.period, va.KINEMATIC_SAMPLES), "")
        checker.check_samples(*va.dense_samples(plan, checker.period, va.MODEL_SAMPLES), "")

    rows = []
    for name, check in (("all segments sampled (before)", sampled), ("ours", checker.check_plan)):
        best = []
        for m in msgs:
            times = []
            for _ in range(repeats):
                c0 = time.process_time()
                check(plan_from_msg(m, limits))
                times.append(time.process_time() - c0)
            best.append(min(times))
        b = np.array(best) * 1e3
        spread = f"{np.median(b):.1f} / {np.percentile(b, 90):.1f} / {b.max():.1f}"
        rows.append([name, len(b), spread])
    pts = np.mean([len(m.points) for m in msgs])
    report(
        "bench_driver_validation",
        ["joint-limit check", "goals", "CPU per goal p50/p90/max [ms]"],
        rows,
        note=f"pick cycles of {pts:.0f} points (1 ms), time-optimal law, 0.5 m/s belt",
    )


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0, help="each cycling phase [s]")
    ap.add_argument("--hold", type=float, default=None, help="holding phase [s] (seconds / 3)")
    ap.add_argument(
        "--activation", action="store_true",
        help="only the ROS-free study of the period in which a queued goal falls due at rest",
    )  # fmt: skip
    ap.add_argument(
        "--validation", action="store_true",
        help="only the ROS-free CPU time of the driver's check of a pick-cycle goal",
    )  # fmt: skip
    args = ap.parse_args()
    if args.validation:
        validation_study()
        return 0
    if args.activation:
        activation_study(Dynamics(load_robot_config()))
        return 0
    hold_s = args.hold if args.hold is not None else max(args.seconds / 3, 10.0)
    config = load_robot_config()
    dyn = Dynamics(config)
    home = np.r_[dyn.kin.home_pose[:3], 0.0]
    approach = plan_move(config, home, PICK, MoveOptions(), dynamics=dyn)
    go = plan_move(config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    back = plan_move(config, PLACE, PICK, MoveOptions(), dynamics=dyn)
    cycle = concatenate(go.samples, back.samples)
    plan = plan_from_points(
        list(JOINTS),
        cycle.t.tolist(),
        cycle.q.tolist(),
        cycle.qd.tolist(),
        cycle.qdd.tolist(),
        [],
        execution_limits(config),
    )
    pf = params_file(Path(tempfile.mkdtemp(prefix="par4_bench_")), "servo")
    procs = [
        start_node("driver", pf, "active: control loop running"),
        start_node("state", pf, "state node ready"),
    ]
    bare = start_floor("loop")
    relay = start_floor("relay")
    client = StackClient("par4_bench")
    diags = Diagnostics()
    client.node.create_subscription(DiagnosticArray, "/diagnostics", diags.on_msg, 10)
    relayed: list[tuple[float, float, PoseStamped]] = []
    client.node.create_subscription(
        PoseStamped,
        "floor/relay_pose",
        lambda m, info: relayed.append((info["received_timestamp"] * 1e-9, client._stamp(m), m)),
        200,
    )
    cpu = CpuMeter(
        {
            "loop": loop_child(procs[0].pid),
            "driver": procs[0].pid,
            "state": procs[1].pid,
            "bare loop": bare.pid,
            "relay": relay.pid,
        }
    )
    phases: dict[str, dict] = {}
    busy: list[subprocess.Popen] = []
    bare_out = ""
    try:
        client.wait_ready()
        t_wall0 = client.now()
        time.sleep(1.5)  # a first diagnostics message
        diag0 = diags.latest()
        cpu.mark()
        time.sleep(hold_s)
        cpu.mark()
        phases["holding"] = {"diag": (diag0, diags.latest()), "cpu": cpu.percent(0, 1)}
        phases["holding"]["ros"] = (t_wall0, client.now())
        client.result(client.send(client.trajectory(approach.samples)))

        def recover() -> None:
            """Clear a fault and move to the cycle's start from the measured joints."""
            client.enable()
            time.sleep(0.1)
            q = client.joint_states[-1][2]
            q = np.array([q.position[q.name.index(n)] for n in JOINTS])
            X = dyn.kin.pose_from_joints(q)
            here = np.r_[X[:3], float(dyn.kin.tool_yaw(X[3]))]
            back_to = plan_move(config, here, PICK, MoveOptions(), dynamics=dyn)
            client.result(client.send(client.trajectory(back_to.samples)))

        for name, load in (("cycling", False), ("cycling + load", True)):
            if load:
                busy = [start_floor("busy") for _ in range(os.cpu_count() or 2)]
            time.sleep(1.5)
            d0 = diags.latest()
            cpu.mark()
            r0 = client.now()
            starts, results, breaks = cycle_for(client, cycle, args.seconds, recover)
            cpu.mark()
            if load:
                for b in busy:
                    stop_floor(b)
                busy = []
            time.sleep(1.5)  # let the last diagnostics (1 Hz) and tcp_pose arrive
            n = len(cpu.marks)
            phases[name] = {
                "diag": (d0, diags.latest()),
                "cpu": cpu.percent(n - 2, n - 1),
                "starts": starts,
                "results": results,
                "breaks": breaks,
                "ros": (r0, client.now()),
            }
    finally:
        for b in busy:
            stop_floor(b)
        bare_out = stop_floor(bare)
        stop_floor(relay)
        client.close()
        for p in reversed(procs):
            stop_node(p)

    log = Path(__file__).resolve().parent / "results" / "driver_nodes.log"
    log.parent.mkdir(exist_ok=True)
    log.write_text("".join(line for p in procs for line in p.lines))  # type: ignore[attr-defined]
    for p in procs:  # what the driver and the state node had to say about bad goals or input
        for line in p.lines:  # type: ignore[attr-defined]
            if "rejected" in line or "ERROR" in line:
                print("  node:", line.rstrip())
    floor = json.loads(bare_out.strip().splitlines()[-1])
    bare = np.array(floor["overruns"]).reshape(-1, 2)
    bare_overruns, bare_lengths = bare[:, 0], bare[:, 1]
    published = client.js_published

    rows: list[list] = []
    meta: dict = {"seconds": args.seconds, "hold": hold_s, "bare_loop": {"periods": floor}}
    for name, ph in phases.items():
        (t0, s0), (t1, s1) = ph["diag"]
        drv = s1.get("overruns", math.nan) - s0.get("overruns", 0.0)
        flo = float(np.count_nonzero((bare_overruns > t0) & (bare_overruns <= t1)))
        r = ratio(drv, flo)
        target = "<= 1.2" if name.startswith("cycling") else ""
        rows.append([f"{name}: loop overruns (> 1.5 ms), driver", drv, flo, "bare loop", "", ""])
        in_phase = (bare_overruns > t0) & (bare_overruns <= t1)
        rows.append([f"{name}: longest period ms, driver (so far)", s1.get("period_longest_ms"),
                     float(bare_lengths[in_phase].max() * 1e3) if in_phase.any() else 1.0,
                     "bare loop (phase)", "", ""])  # fmt: skip
        rows.append(
            [
                f"{name}: overruns driver / bare loop",
                r,
                1.0,
                "same run",
                target,
                verdict(r <= 1.2) if target else "",
            ]
        )
        # where the loop's period goes (since activation: the difference of the two readings)
        dn = max(s1.get("cycles", 0.0) - s0.get("cycles", 0.0), 1.0)
        for key in ("spin", "work", "late"):
            k = f"{key}_us_per_period"
            v = s1.get(k, math.nan) * s1.get("cycles", 0.0) - s0.get(k, 0.0) * s0.get(
                "cycles", 0.0
            )
            rows.append([f"{name}: loop {key} us per period", v / dn, "", "", "", ""])
        # what the overruns came from, and the longest items (since activation)
        for key in ("overruns_work", "overruns_wake", "gc_runs"):
            v = s1.get(key, math.nan) - s0.get(key, 0.0)
            rows.append([f"{name}: loop {key.replace('_', ' ')}", v, "", "", "", ""])
        for key in ("command_us_per_period", "gc_us_per_period"):
            v = s1.get(key, math.nan) * s1.get("cycles", 0.0) - s0.get(key, 0.0) * s0.get(
                "cycles", 0.0
            )
            rows.append([f"{name}: loop {key.replace('_', ' ')}", v / dn, "", "", "", ""])
        for key in ("work_max_ms", "command_max_ms", "gc_max_ms"):
            rows.append([f"{name}: loop {key.replace('_', ' ')} (so far)", s1.get(key), "", "",
                         "", ""])  # fmt: skip
        c = ph["cpu"]
        for proc, limit in (("loop", 20.0), ("state", 10.0), ("driver", 5.0)):
            tgt = f"<= {limit:g}" if name == "holding" else ""
            rows.append(
                [
                    f"{name}: CPU {proc} process % of a core",
                    c[proc],
                    c["bare loop"] if proc == "loop" else (c["relay"] if proc == "state" else ""),
                    "bare loop" if proc == "loop" else ("relay" if proc == "state" else ""),
                    tgt,
                    verdict(c[proc] <= limit) if tgt else "",
                ]
            )
        r0, r1 = ph["ros"]
        lat = latency(client.poses, published, r0, r1)
        lat_relay = latency(relayed, published, r0, r1)
        lr = p99(lat) / p99(lat_relay)
        tgt = "<= 1.5" if name == "cycling" else ""
        rows.append(
            [
                f"{name}: joint_states -> pose latency p99 ms",
                p99(lat),
                p99(lat_relay),
                "relay",
                "",
                "",
            ]
        )
        rows.append(
            [
                f"{name}: latency p99 state node / relay",
                lr,
                1.0,
                "same run",
                tgt,
                verdict(lr <= 1.5) if tgt else "",
            ]
        )
        meta[name] = {"loop": s1, "cpu": c, "latency_samples": int(lat.size)}
        if "results" not in ph:
            continue
        results = ph["results"]
        codes = [ResultCode(r.error_code).name for r in results]
        bad = [c for c in codes if c != "SUCCESSFUL"]
        rows.append(
            [
                f"{name}: chain broken (each: one failed goal, re-approach)",
                ph["breaks"],
                0,
                "",
                "0",
                verdict(ph["breaks"] == 0),
            ]
        )
        rows.append(
            [
                f"{name}: goals rejected or aborted",
                len(bad),
                len(results),
                "goals sent",
                "0",
                verdict(not bad) + (f" {sorted(set(bad))}" if bad else ""),
            ]
        )
        moved = [r for r in results if r.error_code == 0 and r.max_following_error]
        in_motion = (
            math.degrees(max(max(r.max_following_error) for r in moved)) if moved else math.nan
        )
        rows.append(
            [
                f"{name}: servo following error in motion deg",
                in_motion,
                0.18,
                "Par4 prototype",
                "<= 0.2",
                verdict(in_motion <= 0.2),
            ]
        )
        stop = stop_point_errors(client, plan, ph["starts"], results, (go.duration, cycle.t[-1]))
        stop_deg = math.degrees(stop.max()) if stop.size else math.nan
        rows.append(
            [
                f"{name}: servo error at stop points deg",
                stop_deg,
                0.03,
                "Par4 prototype",
                "<= 0.03",
                verdict(stop_deg <= 0.03),
            ]
        )
        meta[name]["result_codes"] = codes
    report(
        "driver",
        ["quantity", "par4", "baseline", "baseline is", "target", "verdict"],
        rows,
        **meta,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
