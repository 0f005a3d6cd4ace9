"""Driver benchmark: control-loop timing, joint_states → tcp_pose latency, servo following error.

Runs the installed ``driver`` (servo mock) and ``state`` executables as a user would and, in this
process, a client that cycles the Adept cycle back to back (queued goals). Rows:
- loop period p50/p99/max, period error p99 and overruns over the run (target: p99 error ≤ 0.3 ms,
  no overrun in a 60 s run), from the driver's /diagnostics;
- latency from a joint_states message to its tcp_pose: the tcp_pose's reception here minus the
  joint_states' publication by the driver, as the middleware timestamps them (p50/p99, target
  p99 ≤ 2 ms);
- servo following error in motion (the driver's own |desired − measured| at every period) and
  at the stop points (|planned − measured| at the joint states within 2 ms of the moves' ends,
  the plan taken at each state's stamp) on the Adept cycle at 150 m/s² (thesis prototype:
  0.18 deg and 0.03 deg; target ≤ 0.2 and ≤ 0.03 deg).

Usage: ``python bench/bench_driver.py [--seconds 60]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from benchlib import report
from diagnostic_msgs.msg import DiagnosticArray

from par4_driver.control.controller import execution_limits
from par4_driver.control.execution import plan_from_points
from par4_driver.model.config import JOINT_NAMES as JOINTS
from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.motion.cycle import MoveOptions, plan_move
from par4_planner.ros.client import StackClient, start_node, stop_node
from par4_planner.tools.demo import PICK, PLACE, concatenate, params_file


def latest_loop_stats(diags: list[DiagnosticArray]) -> dict[str, float]:
    """The newest control-loop statistics the driver published on /diagnostics."""
    for d in reversed(diags):
        for st in d.status:
            if st.name == "par4_driver: control loop" and st.values:
                return {kv.key: float(kv.value) for kv in st.values}
    return {}


def period_error_row(label: str, stats: dict[str, float]) -> list:
    """Table row: p99 |period − 1 ms| against the 0.3 ms target (missing figures fail)."""
    value = stats.get("period_error_p99_ms")
    ok = value is not None and value <= 0.3
    return [label, value, "", "", "<= 0.3", "PASS" if ok else "FAIL"]


def overruns_row(label: str, stats: dict[str, float]) -> list:
    """Table row: overruns (periods > 1.5 × nominal) against zero (missing figures fail)."""
    value = stats.get("overruns")
    return [label, value, 0, "", "0", "PASS" if value == 0 else "FAIL"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    config = load_robot_config()
    dyn = Dynamics(config)
    home = np.r_[dyn.kin.home_pose[:3], 0.0]
    approach = plan_move(config, home, PICK, MoveOptions(), dynamics=dyn)
    go = plan_move(config, PICK, PLACE, MoveOptions(), dynamics=dyn)
    back = plan_move(config, PLACE, PICK, MoveOptions(), dynamics=dyn)
    cycle = concatenate(go.samples, back.samples)
    pf = params_file(Path(tempfile.mkdtemp(prefix="par4_bench_")), "servo")
    procs = [
        start_node("driver", pf, "active: control loop running"),
        start_node("state", pf, "state node ready"),
    ]
    client = StackClient("par4_bench")
    diags: list[DiagnosticArray] = []
    client.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    try:
        client.wait_ready()
        # phase 1: the robot holds (loop + state node only) for a third of the time
        time.sleep(args.seconds / 3)
        idle = latest_loop_stats(diags)
        client.result(client.send(client.trajectory(approach.samples)))
        starts, results = [], []
        start = client.now() + 0.3
        t_end = time.monotonic() + args.seconds
        handle = client.send(client.trajectory(cycle, start=start))
        starts.append(start)
        while True:
            more = time.monotonic() < t_end
            if more:
                nxt_start = start + cycle.t[-1]
                nxt = client.send(client.trajectory(cycle, start=nxt_start))
            results.append(client.result(handle, timeout=60))
            if not more:
                break
            handle, start = nxt, nxt_start
            starts.append(start)
        time.sleep(1.5)  # let the last diagnostics (1 Hz) and tcp_pose arrive
    finally:
        client.close()
        for p in reversed(procs):
            stop_node(p)

    for p in procs:  # what the driver and the state node had to say about bad goals or input
        for line in p.lines:  # type: ignore[attr-defined]
            if "rejected" in line or "ERROR" in line:
                print("  node:", line.rstrip())
    codes = [r.error_code for r in results]
    in_motion = max(max(r.max_following_error) for r in results if r.max_following_error)
    # stop points: |planned − measured| at each move's end, where the path stops (pick, place);
    # back to back there is no dwell, so this is the error at the instant of zero speed
    js_t = np.array([s for _, s, _ in client.joint_states])
    js_q = np.array(
        [[m.position[m.name.index(n)] for n in JOINTS] for _, _, m in client.joint_states]
    )
    # The planned position at each joint state's stamp (the hardware read time), exactly: a
    # joint state 1 ms off the stop instant is ~0.03 deg away from the stop point at 1000
    # rad/s², as much as the target itself.
    plan = plan_from_points(
        list(JOINTS),
        cycle.t.tolist(),
        cycle.q.tolist(),
        cycle.qd.tolist(),
        cycle.qdd.tolist(),
        [],
        execution_limits(config),
    )
    stop_err = []
    for s0, r in zip(starts, results, strict=False):
        if r.error_code != 0:
            continue  # a rejected cycle did not move
        for t_rel in (go.duration, cycle.t[-1]):
            near = np.flatnonzero(np.abs(js_t - (s0 + t_rel)) <= 0.002)  # within 2 ms
            if near.size:
                q_plan = plan.sample(js_t[near] - s0)[0]
                stop_err.append(np.abs(js_q[near] - q_plan).max())
    stop_err = np.array(stop_err)
    # latency: reception of tcp_pose here minus publication of the joint_states with the same
    # stamp (the middleware's source and reception times: not when this busy client ran its
    # callbacks); it includes both DDS hops and the state node's work
    published = client.js_published
    lat = np.array([a - published[s] for a, s, _ in client.poses if s in published])
    loop = latest_loop_stats(diags)
    idle_rows = [
        ["holding: loop period p99 ms", idle.get("period_p99_ms"), 1.0, "1 kHz", "", ""],
        period_error_row("holding: loop period error p99 ms", idle),
        overruns_row("holding: loop overruns", idle),
    ]
    rows = [
        [
            "cycles (round trips) run",
            len(results),
            "",
            "",
            "",
            "PASS" if all(c == 0 for c in codes) else f"FAIL {sorted(set(codes))}",
        ],
        ["loop period p50 ms", loop.get("period_p50_ms"), 1.0, "1 kHz", "", ""],
        ["loop period p99 ms", loop.get("period_p99_ms"), 1.0, "1 kHz", "", ""],
        ["loop period max ms", loop.get("period_max_ms"), 1.0, "1 kHz", "", ""],
        period_error_row("loop period error p99 ms (last 2 s)", loop),
        overruns_row("cycling: loop overruns (> 1.5 periods), whole run", loop),
        [
            "joint_states -> tcp_pose latency p50 ms",
            float(np.percentile(lat, 50) * 1e3) if lat.size else float("nan"),
            "",
            "",
            "",
            "",
        ],
        [
            "joint_states -> tcp_pose latency p99 ms",
            float(np.percentile(lat, 99) * 1e3) if lat.size else float("nan"),
            "",
            "",
            "<= 2",
            "PASS" if lat.size and np.percentile(lat, 99) <= 2e-3 else "FAIL",
        ],
        [
            "servo following error in motion deg",
            math.degrees(in_motion),
            0.18,
            "Par4 prototype",
            "<= 0.2",
            "PASS" if math.degrees(in_motion) <= 0.2 else "FAIL",
        ],
        [
            "servo error at stop points deg",
            math.degrees(stop_err.max()) if stop_err.size else float("nan"),
            0.03,
            "Par4 prototype",
            "<= 0.03",
            "PASS" if stop_err.size and math.degrees(stop_err.max()) <= 0.03 else "FAIL",
        ],
    ]
    report(
        "driver",
        ["quantity", "par4", "baseline", "baseline is", "target", "verdict"],
        idle_rows + rows,
        seconds=args.seconds,
        loop=loop,
        samples_latency=int(lat.size),
        result_codes=codes,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
