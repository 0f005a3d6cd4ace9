"""Conveyor benchmark: the whole stack picking from the simulated belt, judged by the world.

Each row runs the installed ``driver`` (mock), ``planner`` and ``conveyor_sim`` as separate
processes (as a user starts them), starts the belt once they have discovered each other, runs
for ``--seconds`` of arrivals and collects ``pick_events`` (the planner's ledger) and
``conveyor_sim/outcomes`` (the world's verdict: the truth). Rows give, per arrival rate,
arrival process, strategy and mock fidelity: objects, % placed by the world's verdict,
picks/min placed, the planner's claims that the world contradicts, the true interception
error at the grasp (p50 / p99 / max), the planning time per cycle (p50 / p99) and the cycles
not run because they would have started late.

Beside them, from the same arrival schedules:
- the **clairvoyant bound**: the planner's own scheduler given every arrival in advance
  (exact positions, no camera, no ROS, every cycle succeeding at its planned end; lookahead 6),
  the most this robot can pick with these cycle times — a yardstick, not a proven optimum;
- the anchors: ABB IRB 360 FlexPicker 150 cycles/min (0.1 kg, 25/305/25 mm), the Par4
  prototype's 4 Adept cycles/s (240 /min, thesis §4.3), and the capacity estimate of
  MOTION.md (100 % up to 170 ppm evenly spaced; Poisson 99.5 % at 100 ppm, 94.4 % at 150).

Usage: ``python bench/bench_conveyor.py [--seconds 20] [--rates 100,120,150] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import RESULTS, report

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_msgs.msg import PickEvent, WorldOutcome
from par4_planner.conveyor.intercept import CycleConfig, InterceptionError
from par4_planner.conveyor.planner import PickPlanner, PlannerConfig, State, Strategy
from par4_planner.conveyor.tracking import Detection
from par4_planner.conveyor.world import Arrival, WorldConfig, arrival_schedule
from par4_planner.motion.cycle import Law, MoveOptions
from par4_planner.ros.processes import start_node, stop_node
from par4_planner.ros.qos import EVENTS_QOS

REPO = Path(__file__).resolve().parent.parent
FINAL = {"picked", "missed", "rejected", "aborted"}
DRIVER: dict[str, float] = {}  # driver parameters over config/nodes.yaml (--driver)


def params(tmp: Path, fidelity: str, planner: dict, sim: dict) -> Path:
    data = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    d = data["par4_driver"]["ros__parameters"]
    d["auto_start"] = True
    d["hardware"]["fidelity"] = fidelity
    d.update(DRIVER)
    data["par4_planner"]["ros__parameters"].update(planner)
    w = data["par4_conveyor_sim"]["ros__parameters"]
    w.update({**sim, "belt_speed": 0.0})  # started once the nodes are up (start_belt)
    out = tmp / f"nodes_{time.monotonic_ns()}.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


class Listener:
    """pick_events, conveyor_sim/outcomes and the planner's diagnostics, in a spinning node."""

    def __init__(self) -> None:
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node("par4_bench_conveyor")
        self.events: list[PickEvent] = []
        self.outcomes: list[WorldOutcome] = []
        self.diag: dict[str, str] = {}
        self.driver_diag: dict[str, str] = {}
        self.node.create_subscription(PickEvent, "pick_events", self.events.append, EVENTS_QOS)
        self.node.create_subscription(
            WorldOutcome, "conveyor_sim/outcomes", self.outcomes.append, EVENTS_QOS
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.ex = SingleThreadedExecutor()  # see StackClient: no multi-threaded spin
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self.ex.spin, daemon=True)
        self.thread.start()

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("par4_planner"):
                self.diag = {kv.key: kv.value for kv in st.values}
            elif st.name == "par4_driver: state":
                self.driver_diag = {kv.key: kv.value for kv in st.values}

    def start_belt(self, speed: float, timeout: float = 20.0) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end and not (
            self.node.count_publishers("vision/objects")
            and self.node.count_subscribers("vision/objects")
        ):
            time.sleep(0.05)
        time.sleep(2.0)  # and the planner has matched the camera (DDS discovery)
        cli = self.node.create_client(SetParameters, "par4_conveyor_sim/set_parameters")
        if not cli.wait_for_service(timeout_sec=10):
            raise RuntimeError("conveyor_sim parameters not reachable")
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=speed)
        fut = cli.call_async(
            SetParameters.Request(parameters=[Parameter(name="belt_speed", value=pv)])
        )
        while not fut.done():
            time.sleep(0.01)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=2.0)
        self.node.destroy_node()


def run_stack(
    lis: Listener, fidelity: str, planner: dict, sim: dict, seconds: float, verbose: bool
) -> dict:
    """One row: the stack for ``seconds`` of arrivals; the world's and the planner's figures."""
    rate = float(sim["arrival_rate"])
    n = max(int(seconds * rate / 60.0), 1)
    tmp = Path(tempfile.mkdtemp(prefix="par4_bench_conveyor_"))
    pf = params(tmp, fidelity, planner, {**sim, "max_objects": n})
    lis.events.clear()
    lis.outcomes.clear()
    procs = []
    try:
        procs.append(start_node("driver", pf, "active: control loop running"))
        procs.append(start_node("planner", pf, "picking resumes", timeout=60))
        procs.append(start_node("conveyor_sim", pf, "conveyor_sim ready"))
        lis.start_belt(float(sim.get("belt_speed", 0.5)))
        t_end = time.monotonic() + seconds + 30.0
        while len({o.object_id for o in lis.outcomes}) < n and time.monotonic() < t_end:
            time.sleep(0.1)
        time.sleep(1.5)  # the planner's last events and a diagnostics message
        diag = dict(lis.diag)
        driver_diag = dict(lis.driver_diag)
    finally:
        for p in reversed(procs):
            stop_node(p)
    sim_log = "\n".join(getattr(procs[2], "lines", [])) if len(procs) > 2 else ""
    if verbose:
        print("  planner diagnostics:", diag)
    if verbose and len(procs) > 1:
        for line in getattr(procs[1], "lines", []):
            if "WARN" in line or "ERROR" in line or "Traceback" in line:
                print("  planner:", line[:200])
    world = {o.object_id: o for o in lis.outcomes}
    final = {e.object_id: e for e in lis.events if e.outcome_name in FINAL}
    placed = [o for o in world.values() if o.outcome_name == "placed"]
    contradicted = [
        oid
        for oid, e in final.items()
        if (e.outcome_name == "picked" and world.get(oid) is None)
        or (e.outcome_name == "picked" and world[oid].outcome_name != "placed")
    ]
    err = np.array([o.interception_error for o in placed]) * 1e3
    if verbose:
        for oid, o in sorted(world.items()):
            if o.outcome_name != "placed":
                why = [f"{e.outcome_name}: {e.reason}" for e in lis.events if e.object_id == oid]
                fin = final.get(oid)
                print(
                    f"  {oid}: world {o.outcome_name} ({o.reason}); planner "
                    f"{fin.outcome_name if fin else None}: {why}"
                )
        for line in sim_log.splitlines():
            if "not judged" in line or "failed_grasp" in line:
                print("  world:", line.split("]: ")[-1])
    span = n * 60.0 / rate
    if len(placed) < 0.95 * n:
        # a row far below the bound: keep what the nodes said (two such rows, 8 % and 48.5 %,
        # were not reproducible and left nothing to read)
        RESULTS.mkdir(exist_ok=True)
        out = RESULTS / f"collapse_{time.strftime('%Y%m%dT%H%M%S')}.log"
        out.write_text(
            f"{planner} {sim}: {len(placed)}/{n} placed\n"
            + "".join(f"----- {p.name}\n" + "".join(getattr(p, "lines", [])) for p in procs)
        )
        print(f"  only {len(placed)}/{n} placed: the nodes' output is in {out}")
    return {
        "objects": n,
        "judged": len(world),
        "placed_pct": 100.0 * len(placed) / n,
        "placed_per_min": len(placed) / span * 60.0,
        "contradicted": len(contradicted),
        "err_p50": float(np.percentile(err, 50)) if err.size else math.nan,
        "err_p99": float(np.percentile(err, 99)) if err.size else math.nan,
        "err_max": float(err.max()) if err.size else math.nan,
        "plan_p50": float(diag.get("planning_ms_p50", "nan")),
        "plan_p99": float(diag.get("planning_ms_p99", "nan")),
        "cpu_p50": float(diag.get("planning_cpu_ms_p50", "nan")),
        "cpu_p99": float(diag.get("planning_cpu_ms_p99", "nan")),
        "approach_plans": (
            f"{diag.get('approach_plans_mean', '?')}/{diag.get('approach_plans_max', '?')}"
        ),
        "late_starts": int(diag.get("late_starts", "0")),
        "ledger_balanced": diag.get("balanced", "?"),
        # the driver's goal intake (request -> hand-over to its loop) and the CPU time of its
        # check, p50/p90/max [ms] over its last 100 goals: what the planner's margin covers
        "intake": driver_diag.get("goal_intake_ms", "?"),
        "check_cpu": driver_diag.get("goal_check_cpu_ms", "?"),
        "margin": diag.get("send_margin_ms", "?"),
    }


def planning_study(dyn: Dynamics, n: int, v: float, seed: int = 1) -> None:
    """Planning time of one cycle (``CyclePlanner.plan``, interception included), no ROS.

    The same ``n`` random objects (±0.12 m across, random yaw, 0.1 kg payload) planned with each
    law and time-optimal grid step; wall time beside the process's CPU time for the same plans
    (the difference is time this VM's host took the CPU away), and the mean cycle duration the
    grid step costs (2, 4 and 8 mm). The 4 mm grid also runs with the law's former curve pre-cap
    (0.9), in the same process: this machine's speed drifts by 30 % between runs, so only rows
    of one run compare.
    """
    from par4_planner.conveyor.belt import BeltConfig, BeltEstimator
    from par4_planner.conveyor.intercept import CyclePlanner
    from par4_planner.conveyor.tracking import Tracker
    from par4_planner.motion import topp

    robot = dyn.config.with_payload(0.1)
    dyn = Dynamics(robot)
    belt = BeltEstimator(BeltConfig())
    for k in range(30):
        belt.update(100.0 + 0.01 * k, v * 0.01 * k, v, True)
    ref_before = reference_workload(dyn)
    rows = []
    cases = (
        (Law.TIME_OPTIMAL, 2e-3, topp.CURVE_PRECAP, 1e-3),
        (Law.TIME_OPTIMAL, 4e-3, topp.CURVE_PRECAP, 1e-3),
        # coarser still: beyond topp.SCREEN_MAX_STEP (4 mm) the limit check runs the dynamic
        # model at every sample instead of screening, and the cycles are longer
        (Law.TIME_OPTIMAL, 8e-3, topp.CURVE_PRECAP, 1e-3),
        # half the samples sent to the driver (it interpolates quintic Hermite): what the
        # sampling's cost owes to the number of samples
        (Law.TIME_OPTIMAL, 4e-3, topp.CURVE_PRECAP, 2e-3),
        (Law.TIME_OPTIMAL, 4e-3, 0.9, 1e-3),  # the curve pre-cap before: two rounds per move
        (Law.ADAPTIVE, 2e-3, topp.CURVE_PRECAP, 1e-3),
    )
    ours = topp.CURVE_PRECAP
    for law, step, precap, period in cases:
        topp.CURVE_PRECAP = precap  # restored after the row (a module constant)
        opts = MoveOptions(law=law, rise=0.02, corner=0.025, topp_step=step)
        cp = CyclePlanner(robot, CycleConfig(options=opts, period=period), dyn)
        cp.move_estimate(np.zeros(3))  # the duration table is built once, at start-up
        rng = np.random.default_rng(seed)
        wall, cpu, dur, refused = [], [], [], 0
        for i in range(n + 3):
            x, y = rng.uniform(-0.72, -0.55), rng.uniform(-0.12, 0.12)
            det = Detection(f"o{i}", "box", 100.25, (x, y, -0.70), rng.uniform(-3, 3), v * 0.25)
            track, _ = Tracker(belt).update(det)
            t_ready = 100.3 + rng.uniform(0.0, 0.3)
            w0, c0 = time.perf_counter(), time.process_time()
            try:
                plan = cp.plan(track, belt, v, t_ready)
            except InterceptionError:  # counted: an object this cycle cannot reach
                refused += 1
                continue
            if i >= 3:  # the first plans warm caches up
                wall.append(time.perf_counter() - w0)
                cpu.append(time.process_time() - c0)
                dur.append(plan.duration)
        topp.CURVE_PRECAP = ours
        w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
        rows.append(
            [
                law.value,
                f"{step * 1e3:.0f}",
                f"{precap:g}" if law is Law.TIME_OPTIMAL else "-",
                f"{period * 1e3:g}",
                len(w),
                f"{np.percentile(w, 50):.1f}/{np.percentile(w, 99):.1f}/{w.max():.1f}",
                f"{np.percentile(c, 50):.1f}/{np.percentile(c, 99):.1f}",
                f"{np.mean(dur) * 1e3:.1f}",
                refused,
            ]
        )
        print("  ", rows[-1], flush=True)
    report(
        "bench_conveyor_planning",
        [
            "law",
            "grid step [mm]",
            "curve pre-cap",
            "sample period [ms]",
            "cycles",
            "wall p50/p99/max [ms]",
            "CPU p50/p99 [ms]",
            "mean cycle [ms]",
            "refused",
        ],
        rows,
        note=(
            f"belt {v} m/s; one cycle = approach + dwell + depart + release, pick time solved; "
            "target planning p99 <= 10 ms; the node runs time_optimal at a 4 mm grid; "
            "curve pre-cap 0.9: the law before (topp.CURVE_PRECAP), beside ours in the same run; "
            f"this machine's speed: a reference workload took {ref_before:.2f} ms CPU before "
            f"the rows and {reference_workload(dyn):.2f} ms after (runs compare in proportion)"
        ),
    )


def reference_workload(dyn: Dynamics, repeats: int = 20) -> float:
    """Median CPU time [ms] of a fixed workload of the planner's kind that runs none of the
    project's code (numpy on 400 × 4 arrays, batched 4×4 solves, a pure-Python loop): its drift
    between runs is the machine's (this VM's speed varies by 30 % and more), never the code's.
    (Until 2026-12-22 it timed ``resolve_joints``, which that day's fused resolve sped up.)"""
    rng = np.random.default_rng(0)
    a = rng.uniform(-1.0, 1.0, (400, 4))
    eye = np.eye(4)[None]
    times = []
    for _ in range(repeats):
        c0 = time.process_time()
        for _ in range(30):
            b = np.minimum(np.maximum(np.sin(a) * np.cos(a) + a * a, -0.5), 0.5)
            np.linalg.solve(eye + 0.1 * a[:, :, None] * a[:, None, :], b[..., None])
        x = 0.0
        for k in range(3000):
            x += math.sqrt(k * 0.5)
        times.append(time.process_time() - c0)
    return float(np.median(times)) * 1e3


def clairvoyant(
    dyn: Dynamics,
    law: Law,
    rate: float,
    arrival: str,
    seconds: float,
    seed: int,
    v: float,
    schedule: list[tuple[float, float, float]] | None = None,
) -> float:
    """Percentage the planner's scheduler picks when it knows every arrival (no ROS).

    The arrivals are the world's own draws (``world.arrival_schedule``) with ``seed`` (the
    stack rows' world has seed 1: the same objects), or ``schedule`` (time [s], lateral [m],
    yaw [rad]).
    """
    if schedule is None:
        n = max(int(seconds * rate / 60.0), 1)
        cfg_w = WorldConfig(seed=seed, arrival=Arrival(arrival), arrival_rate=rate)
        schedule = arrival_schedule(cfg_w, n)
    n = len(schedule)
    t_arr = np.array([a[0] for a in schedule])
    appear = WorldConfig().appear_at  # where the world puts objects on the belt [m]
    cfg = PlannerConfig(
        cycle=CycleConfig(options=MoveOptions(law=law, rise=0.02, corner=0.025, topp_step=4e-3)),
        strategy=Strategy.LOOKAHEAD,
        lookahead=6,
        send_margin=0.0,
    )
    pp = PickPlanner(dyn.config, cfg, dyn)
    pp.planning_times = [0.0] * 50  # no planning delay: the bound
    t, dt = 0.0, 0.01
    sent = []
    seen: set[int] = set()
    while t < t_arr[-1] + 4.0:
        pp.on_belt(t, v * t, v, True)
        for k, ta in enumerate(t_arr):
            if k not in seen and ta <= t:
                seen.add(k)
                _, y, yaw = schedule[k]
                x = appear + v * (t - ta)
                pp.on_detection(t, Detection(f"o{k}", "box", t, (x, y, -0.70), yaw, v * t))
        for plan in [p for p in sent if p.t_end <= t]:
            sent.remove(plan)
            pp.finished(t, plan.track_id, True, "")
        plan = pp.plan_next(t, True)
        if plan is not None and pp.sent(t, plan):
            sent.append(plan)
        pp.planning_times = [0.0] * 50
        t += dt
    picked = sum(1 for e in pp.take_events() if e.state is State.PICKED)
    return 100.0 * picked / n


def highest_rate(rows: list[tuple[float, float]], pct: float) -> float:
    """The highest rate [ppm] of ``rows`` (rate, % picked), increasing, up to which every
    rate picks at least ``pct`` (nan when the first one already does not)."""
    best = math.nan
    for rate, got in rows:
        if got < pct:
            break
        best = rate
    return best


def capacity_study(
    lis: Listener | None,
    dyn: Dynamics,
    bound_rates: list[float],
    stack_rates: list[float],
    seconds_bound: float,
    seconds_stack: float,
    v: float,
    strategy: str,
    fidelity: str,
) -> None:
    """Poisson arrivals: the highest rate picked at >= 99.5 % and >= 99 %, by the stack (the
    world's verdict) beside the clairvoyant bound for the same cycles (``clairvoyant``, on
    ``seconds_bound`` of arrivals per rate, three seeds pooled), and the ratio of the two
    (issue 11: >= 90 %). A rate counts when it and every lower rate of the grid reach the
    percentage; the grid's step is the resolution."""
    law = Law.TIME_OPTIMAL
    bound = []
    for rate in bound_rates:
        pcts = [clairvoyant(dyn, law, rate, "poisson", seconds_bound / 3, s, v) for s in (1, 2, 3)]
        bound.append((rate, float(np.mean(pcts))))
        print(f"   bound {rate:.0f} ppm: {bound[-1][1]:.2f} %", flush=True)
    stack = []
    details = {}
    # the world parameters the stack's rows run with (``params``: nodes.yaml + the row's)
    w = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    w = w["par4_conveyor_sim"]["ros__parameters"]
    for rate in stack_rates:
        if lis is None:
            break
        r = run_stack(
            lis,
            fidelity,
            {"strategy": strategy, "law": law.value},
            {"arrival_rate": rate, "arrival": "poisson", "belt_speed": v},
            seconds_stack,
            False,
        )
        stack.append((rate, r["placed_pct"]))
        # the bound on this run's own arrivals (the world's draws): what the stack missed that
        # a clairvoyant scheduler with the same cycles would have picked
        world_cfg = WorldConfig(
            seed=int(w["seed"]),
            arrival=Arrival.POISSON,
            arrival_rate=rate,
            lateral_spread=float(w["lateral_spread"]),
            min_gap=float(w["min_gap"]),
        )
        same = arrival_schedule(world_cfg, r["objects"])
        r["bound_same"] = clairvoyant(dyn, law, rate, "poisson", 0.0, 0, v, schedule=same)
        details[rate] = r
        print(
            f"   stack {rate:.0f} ppm: {r['placed_pct']:.2f} % of {r['objects']} "
            f"(bound on the same arrivals {r['bound_same']:.2f} %)",
            flush=True,
        )
    rows = []
    for rate in sorted(set(bound_rates) | set(stack_rates)):
        b = dict(bound).get(rate)
        r = details.get(rate)
        rows.append(
            [
                f"{rate:.0f}",
                f"{b:.2f}" if b is not None else "",
                f"{r['placed_pct']:.2f}" if r else "",
                f"{r['bound_same']:.2f}" if r else "",
                r["objects"] if r else "",
                f"{r['err_p99']:.2f}" if r else "",
                f"{r['plan_p50']:.0f}/{r['plan_p99']:.0f}" if r else "",
                f"{r['cpu_p50']:.1f}/{r['cpu_p99']:.1f}" if r else "",
            ]
        )
    summary = []
    for pct in (99.5, 99.0):
        hb, hs = highest_rate(bound, pct), highest_rate(stack, pct)
        ratio = 100.0 * hs / hb if hb > 0 else math.nan
        summary.append(f">= {pct} %: stack {hs:.0f} ppm, bound {hb:.0f} ppm ({ratio:.0f} % of it)")
        rows.append(
            [f"highest at >= {pct} %", f"{hb:.0f}", f"{hs:.0f}", "", "", "", "", f"{ratio:.0f} %"]
        )
    print("  " + "; ".join(summary))
    report(
        "bench_conveyor_capacity",
        [
            "Poisson rate [ppm]",
            "% clairvoyant",
            f"% placed (world, {strategy}, {fidelity})",
            "% clairvoyant, same arrivals",
            "objects",
            "error p99 [mm]",
            "planning p50/p99 [ms]",
            "its CPU p50/p99 [ms]",
        ],
        rows,
        note=(
            f"{v} m/s; the bound: {seconds_bound:.0f} s of arrivals per rate (3 seeds), the "
            f"stack: {seconds_stack:.0f} s; a rate counts when it and every lower one reach the "
            "percentage; target: the stack's highest rate >= 90 % of the bound's; "
            + "; ".join(summary)
        ),
    )


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0, help="arrivals per row [s]")
    ap.add_argument("--rates", default="100,120,150", help="arrival rates [ppm]")
    ap.add_argument("--strategies", default="fifo,edf,lookahead")
    ap.add_argument("--fidelities", default="servo,ideal")
    ap.add_argument("--arrivals", default="regular,poisson")
    ap.add_argument("--law", default="time_optimal")
    ap.add_argument("--belt-speed", type=float, default=0.5, help="[m/s]")
    ap.add_argument("--name", default="", help="result file bench/results/NAME.json")
    ap.add_argument("--verbose", action="store_true", help="why each unplaced object failed")
    ap.add_argument(
        "--driver", default="", metavar="K=V,...",
        help="driver parameters over config/nodes.yaml, e.g. catch_up=0 (the slip it replaced)",
    )  # fmt: skip
    ap.add_argument(
        "--planning", type=int, default=0, metavar="N",
        help="only the planning-time study (N cycles per law, no ROS)",
    )  # fmt: skip
    ap.add_argument(
        "--capacity", default="", metavar="RATES",
        help="only the Poisson capacity study: the stack at these rates [ppm], e.g. 80,90,100 "
        "(with --seconds per rate and the first of --strategies / --fidelities), beside the "
        "clairvoyant bound on --bound-rates",
    )  # fmt: skip
    ap.add_argument("--bound-rates", default="60,70,80,90,100,110,120,130,140,150")
    ap.add_argument("--bound-seconds", type=float, default=600.0, help="[s] of arrivals per rate")
    args = ap.parse_args()
    for item in filter(None, args.driver.split(",")):
        key, _, value = item.partition("=")
        DRIVER[key.strip()] = float(value)
    dyn = Dynamics(load_robot_config())
    if args.planning:
        planning_study(dyn, args.planning, args.belt_speed)
        return 0
    if args.capacity:
        stack_rates = [float(r) for r in args.capacity.split(",") if r != "none"]
        lis = Listener() if stack_rates else None
        try:
            capacity_study(
                lis,
                dyn,
                [float(r) for r in args.bound_rates.split(",")],
                stack_rates,
                args.bound_seconds,
                args.seconds,
                args.belt_speed,
                args.strategies.split(",")[0],
                args.fidelities.split(",")[0],
            )
        finally:
            if lis is not None:
                lis.close()
        return 0
    lis = Listener()
    rows = []
    try:
        for arrival in args.arrivals.split(","):
            for rate in [float(r) for r in args.rates.split(",")]:
                bound = clairvoyant(
                    dyn, Law(args.law), rate, arrival, args.seconds, 1, args.belt_speed
                )
                for fidelity in args.fidelities.split(","):
                    for strategy in args.strategies.split(","):
                        r = run_stack(
                            lis,
                            fidelity,
                            {"strategy": strategy, "law": args.law},
                            {
                                "arrival_rate": rate,
                                "arrival": arrival,
                                "belt_speed": args.belt_speed,
                            },
                            args.seconds,
                            args.verbose,
                        )
                        rows.append(
                            [
                                f"{rate:.0f} ppm {arrival}",
                                fidelity,
                                strategy,
                                r["objects"],
                                f"{r['placed_pct']:.1f}",
                                f"{bound:.1f}",
                                f"{r['placed_per_min']:.1f}",
                                r["contradicted"],
                                f"{r['err_p50']:.2f}/{r['err_p99']:.2f}/{r['err_max']:.2f}",
                                f"{r['plan_p50']:.0f}/{r['plan_p99']:.0f}",
                                f"{r['cpu_p50']:.1f}/{r['cpu_p99']:.1f}",
                                r["approach_plans"],
                                r["late_starts"],
                                r["intake"],
                                r["check_cpu"],
                                r["margin"],
                            ]
                        )
                        print("  ", rows[-1], flush=True)
    finally:
        lis.close()
    name = args.name or (
        "bench_conveyor" if args.belt_speed == 0.5 else f"bench_conveyor_{args.belt_speed:g}mps"
    )
    report(
        name,
        [
            "arrivals",
            "mock",
            "strategy",
            "objects",
            "% placed (world)",
            "% clairvoyant",
            "placed/min",
            "claims contradicted",
            "true error p50/p99/max [mm]",
            "planning p50/p99 [ms]",
            "its CPU p50/p99 [ms]",
            "approach plans mean/max",
            "late starts",
            "driver intake p50/p90/max [ms]",
            "its check CPU [ms]",
            "planner margin [ms]",
        ],
        rows,
        note=(
            f"{args.belt_speed} m/s, objects +-0.12 m across, random yaw, place 300 mm from the "
            f"belt centre line, law {args.law}; anchors: ABB IRB 360 150 cycles/min, Par4 "
            "prototype 240 Adept cycles/min; targets: >= 99.5 % at 150 ppm evenly spaced "
            "(servo), error p99 <= 0.5 mm ideal / 1 mm servo, planning p99 <= 10 ms, "
            "lookahead >= FIFO" + (f"; driver parameters {DRIVER}" if DRIVER else "")
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
