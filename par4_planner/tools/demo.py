"""``make demo``: the whole stack picking from the built-in conveyor, then a report.

Starts, as separate processes the way a user does (``bringup``'s order and readiness lines):
the driver on the servo mock, the state node, the planner (it moves the robot to the place
station), a recorder (``record``: the run's rosbag2), and the simulated world
``conveyor_sim``. The objects come from the bundled bag, replayed into the stack with its
recorded timing (``replay``; the world judges every grasp against the bag's ground truth), or
with ``--live`` from the world itself (150 ppm evenly spaced at 0.5 m/s unless told otherwise).
A progress line shows placed and missed objects (the world's verdict), picks per minute, the
mean cycle time and the planner's queue. When the objects have all been judged, everything is
stopped and ``report/`` is written from the recorded bag: ``index.html`` (one self-contained
page), ``summary.md`` and the PNG plots; the summary is printed.

Exit status: 0 when the run completed and the report was written; 1 when a node failed or
nothing was judged; 2 for a bad option.

Usage: ``demo [--live] [--bag DIR] [--duration S] [--fidelity servo|ideal] [--report DIR]
[--foxglove]``
"""

from __future__ import annotations

import argparse
import math
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import yaml

from par4_driver.errors import Par4Error
from par4_driver.model.config import default_config_path
from par4_planner.ros.processes import (
    NodeProcess,
    Readiness,
    StopTimeouts,
    describe_exit,
    installed_executable,
    ros_command,
)
from par4_planner.tools.bringup import Bringup, select_nodes

__all__ = ["DemoOptions", "main", "params_file"]

REPO = Path(__file__).resolve().parents[2]
BUNDLED_BAG = REPO / "data" / "conveyor_150ppm"
#: an object is judged by the world within this long of its last detection: it is placed,
#: or it passes the world's end (0.85 + 0.60 m of belt at 0.5 m/s is 2.9 s from the feeder)
JUDGE_GRACE = 6.0


@dataclass(frozen=True, slots=True)
class DemoOptions:
    """What the demo runs. Times in seconds."""

    live: bool = False  # conveyor_sim generates the objects (else: the bag is replayed)
    bag: Path = BUNDLED_BAG  # the bag replayed (tracker + conveyor + truth topics)
    duration: float = 0.0  # seconds of arrivals (0: the whole bag; live: 60)
    fidelity: str = "servo"  # mock hardware fidelity
    rate: float = 150.0  # live: arrival rate [objects/min]
    arrival: str = "regular"  # live: regular | poisson
    report: Path = REPO / "report"
    foxglove: bool = False
    timeout: float = 60.0  # each node's start-up


def params_file(directory: Path, opts: DemoOptions) -> Path:
    """The installed nodes.yaml with the demo's settings: driver auto-started on the chosen
    mock, the world generating (live) or judging the replayed bag's objects."""
    data = yaml.safe_load(default_config_path("nodes.yaml").read_text())
    d = data["par4_driver"]["ros__parameters"]
    d["auto_start"] = True
    d["hardware"]["fidelity"] = opts.fidelity
    # This VM's host stalls the loop for 20-330 ms now and then: the mock drive follows its
    # buffered trajectory through them (hardware.buffer_time, 0.25 s), so the watchdog may wait
    # 0.2 s (its 20 ms default stopped a demo run mid-cycle); real hardware keeps the default
    d["max_period"] = 0.2
    d["max_overruns_per_s"] = 1000
    w = data["par4_conveyor_sim"]["ros__parameters"]
    if opts.live:
        w["source"] = "generate"
        w["arrival_rate"] = opts.rate
        w["arrival"] = opts.arrival
        w["duration"] = opts.duration or 60.0
        # the belt starts once the world and the planner have discovered each other and the
        # driver (``Demo.start_belt``): objects fed before were judged passed, the world not
        # yet seeing the vacuum; no arrivals while it stands
        w["belt_speed"] = 0.0
    else:
        w["source"] = "replay"
    out = directory / "demo_nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


class Progress:
    """The run as the user sees it: pick events, the world's verdicts, the planner's queue."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from par4_msgs.msg import PickEvent, WorldOutcome
        from par4_planner.ros.qos import EVENTS_QOS

        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node("par4_demo")
        self.lock = threading.Lock()
        self.world: dict[str, str] = {}  # object id -> world verdict
        self.first_judged = math.nan
        self.final: dict[str, str] = {}  # object id -> planner's final outcome
        self.seen: set[str] = set()
        self.cycles: list[float] = []
        self.queue = "?"
        self.t0 = time.monotonic()
        self.node.create_subscription(PickEvent, "pick_events", self._on_event, EVENTS_QOS)
        self.node.create_subscription(
            WorldOutcome, "conveyor_sim/outcomes", self._on_outcome, EVENTS_QOS
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 20)
        self.ex = SingleThreadedExecutor()  # see StackClient: no multi-threaded spin here
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self.ex.spin, name="demo_spin", daemon=True)
        self.thread.start()

    def _on_event(self, msg) -> None:
        with self.lock:
            self.seen.add(msg.object_id)
            if msg.outcome_name in ("picked", "missed", "rejected", "aborted"):
                self.final[msg.object_id] = msg.outcome_name
                if msg.outcome_name == "picked" and math.isfinite(msg.cycle_time):
                    self.cycles.append(msg.cycle_time)

    def _on_outcome(self, msg) -> None:
        with self.lock:
            if not self.world:
                self.first_judged = time.monotonic()
            self.world[msg.object_id] = msg.outcome_name

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name.startswith("par4_planner"):
                values = {kv.key: kv.value for kv in st.values}
                with self.lock:
                    self.queue = values.get("queue_length", self.queue)

    def line(self) -> str:
        with self.lock:
            counts = Counter(self.world.values())
            placed = counts.get("placed", 0)
            span = time.monotonic() - self.first_judged if self.world else 0.0
            ppm = 60.0 * placed / span if span > 5.0 else math.nan
            cycle = sum(self.cycles) / len(self.cycles) * 1e3 if self.cycles else math.nan
            missed = sum(v for k, v in counts.items() if k != "placed")
            return (
                f"t {time.monotonic() - self.t0:5.1f} s  seen {len(self.seen):4d}  placed "
                f"{placed:4d}  not placed {missed:3d}  {ppm:6.1f} picks/min  mean cycle "
                f"{cycle:5.1f} ms  queue {self.queue}"
            )

    def start_belt(self, speed: float, timeout: float = 20.0) -> None:
        """Once camera and planner, and world and driver, have matched (DDS discovery takes up
        to seconds here), set conveyor_sim's belt_speed; raises Par4Error if it cannot."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        n = self.node
        deadline = time.monotonic() + timeout
        while not (
            n.count_publishers("vision/objects")
            and n.count_subscribers("vision/objects")
            and n.count_publishers("digital_outputs")
            and n.count_subscribers("digital_outputs") >= 1
        ):
            if time.monotonic() > deadline:
                raise Par4Error(
                    "the world, the planner and the driver did not discover each other"
                )
            time.sleep(0.05)
        time.sleep(1.0)  # and their subscriptions have matched the publishers (both ways)
        cli = n.create_client(SetParameters, "par4_conveyor_sim/set_parameters")
        if not cli.wait_for_service(timeout_sec=timeout):
            raise Par4Error("conveyor_sim's parameters cannot be reached to start the belt")
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=speed)
        fut = cli.call_async(
            SetParameters.Request(parameters=[Parameter(name="belt_speed", value=value)])
        )
        while not fut.done():
            if time.monotonic() > deadline + timeout:
                raise Par4Error("conveyor_sim did not answer the belt_speed request")
            time.sleep(0.01)
        res = fut.result().results[0]
        if not res.successful:
            raise Par4Error(f"conveyor_sim refused belt_speed {speed}: {res.reason}")

    def judged(self) -> int:
        with self.lock:
            return len(self.world)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=2.0)
        self.node.destroy_node()


class Demo:
    """Start the stack, the recorder, the world and the object source; wait; stop; report."""

    def __init__(self, opts: DemoOptions, workdir: Path) -> None:
        self.opts = opts
        self.workdir = workdir
        self.params = params_file(workdir, opts)
        installed = yaml.safe_load(default_config_path("nodes.yaml").read_text())
        self.belt_speed = float(installed["par4_conveyor_sim"]["ros__parameters"]["belt_speed"])
        self.run_bag = workdir / "run_bag"
        nodes, _ = select_nodes(["driver", "state", "planner"])
        self.stack = Bringup(nodes, self.params, timeout=opts.timeout)
        self.extra: list[NodeProcess] = []  # record, conveyor_sim, replay, foxglove
        self.interrupted = False

    def on_signal(self, signum: int, frame: object = None) -> None:
        self.interrupted = True
        self.stack.on_signal(signum, frame)

    def _start(self, name: str, argv: list[str], ready: str | None) -> NodeProcess:
        proc = NodeProcess(
            name, argv, ready=ready, keep=20000, on_line=lambda line: self._echo(name, line)
        )
        self.extra.append(proc)
        if ready is not None:
            outcome = proc.wait_ready(self.opts.timeout, abort=lambda: self.interrupted)
            if outcome is not Readiness.READY:
                raise Par4Error(
                    f"{name} did not become ready ({outcome.name.lower()}, "
                    f"{describe_exit(proc.returncode)}): " + " | ".join(proc.tail(8))
                )
            self.stack.say(f"{name} ready (pid {proc.pid})")
        return proc

    def _echo(self, name: str, line: str) -> None:
        # the nodes' warnings and errors are worth seeing; their routine lines are not
        if "WARN" in line or "ERROR" in line or "Traceback" in line:
            self.stack.echo(name, line)

    def run(self) -> int:
        opts = self.opts
        failed = self.stack.start()
        if failed is not None or self.interrupted:
            return 1
        self._start(
            "record",
            [str(installed_executable("record")), "-o", str(self.run_bag)],
            r"record ready",
        )
        if opts.foxglove:
            self._start("foxglove", [str(installed_executable("foxglove"))], r"foxglove ready")
        self._start(
            "conveyor_sim", ros_command("conveyor_sim", self.params), r"conveyor_sim ready"
        )
        source: NodeProcess | None = None
        if not opts.live:
            # after the world and the planner have discovered the replay's topics (DDS takes
            # up to seconds: the first objects' truth or detections were lost)
            argv = [
                str(installed_executable("replay")),
                str(opts.bag),
                "--delay",
                "2",
                "--wait-for-subscribers",
            ]
            if opts.duration:
                argv += ["--duration", f"{opts.duration:g}"]
            source = self._start("replay", argv, None)
        progress = Progress()
        try:
            if opts.live:
                progress.start_belt(self.belt_speed)
                self.stack.say(f"belt started at {self.belt_speed} m/s")
            return self._wait(progress, source)
        finally:
            progress.close()

    def _wait(self, progress: Progress, source: NodeProcess | None) -> int:
        """Until the source is done and every object is judged (or a node fails)."""
        opts = self.opts
        tty = sys.stdout.isatty()
        t_arrivals = time.monotonic() + (opts.duration or 60.0)
        done_at: float | None = None
        last_print = 0.0
        last_judged, last_change = 0, time.monotonic()
        while not self.interrupted:
            now = time.monotonic()
            ended = self.stack.ended() or next(
                (p for p in self.extra if p is not source and p.returncode is not None), None
            )
            if ended is not None:
                self.stack.complain(f"{ended.name} ended: {describe_exit(ended.returncode)}")
                for line in ended.tail(15):
                    self.stack.echo(ended.name, line, error=True)
                return 1
            if done_at is None:
                if source is not None and source.returncode is not None:
                    if source.returncode != 0:
                        self.stack.complain(
                            f"replay failed ({describe_exit(source.returncode)}): "
                            + " | ".join(source.tail(8))
                        )
                        return 1
                    done_at = now
                elif source is None and now >= t_arrivals:
                    done_at = now
            judged = progress.judged()
            if judged != last_judged:
                last_judged, last_change = judged, now
            # done: the arrivals are over and no verdict came for JUDGE_GRACE seconds
            if done_at is not None and now - max(done_at, last_change) > JUDGE_GRACE:
                break
            if now - last_print >= (1.0 if tty else 5.0):
                last_print = now
                text = progress.line()
                sys.stdout.write(f"\r{text}   " if tty else f"[demo] {text}\n")
                sys.stdout.flush()
            time.sleep(0.1)
        print(("\n" if tty else "") + f"[demo] {progress.line()}", flush=True)
        if self.interrupted:
            return 1
        if not progress.judged():
            self.stack.complain("no object was judged by the world: nothing to report")
            return 1
        return 0

    def stop(self) -> bool:
        """Stop the extra processes (newest first), then the stack; True if all were clean."""
        clean = True
        for proc in reversed(self.extra):
            if proc.returncode is None:
                code = proc.stop(StopTimeouts(sigint=10.0))
                clean = clean and code == 0
                self.stack.say(f"{proc.name} stopped: {describe_exit(code)}")
        return self.stack.stop_all() and clean

    def report(self) -> int:
        from par4_planner.report import format_summary, load_run, write_report

        out = self.opts.report
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        kept = out / "run_bag"  # the run's bag is kept beside its report (and named by it)
        shutil.copytree(self.run_bag, kept)
        run = load_run(kept)
        summary = write_report(run, out)
        # what every process said (the world's verdict per object with its reason, the planner's
        # warnings): report/logs/<name>.log (the stack nodes' last lines only)
        logs = out / "logs"
        logs.mkdir()
        for proc in [*self.stack.procs, *self.extra]:
            (logs / f"{proc.name}.log").write_text("\n".join(proc.tail(20000)) + "\n")
        print("\n== summary")
        print(format_summary(summary))
        print(f"report            {out / 'index.html'} (and summary.md, *.png, run_bag/, logs/)")
        return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    ap.add_argument("--live", action="store_true", help="objects from conveyor_sim, not the bag")
    ap.add_argument(
        "--bag", type=Path, default=BUNDLED_BAG, help="bag to replay (default: %(default)s)"
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=0.0,
        metavar="S",
        help="seconds of arrivals (default: the whole bag; --live: 60)",
    )
    ap.add_argument("--fidelity", default="servo", choices=["servo", "ideal"])
    ap.add_argument("--rate", type=float, default=150.0, help="--live: arrivals per minute")
    ap.add_argument("--arrival", default="regular", choices=["regular", "poisson"])
    ap.add_argument("--report", type=Path, default=REPO / "report", help="report directory")
    ap.add_argument(
        "--foxglove", action="store_true", help="serve a live view on ws://localhost:8765"
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.duration < 0 or not math.isfinite(args.duration):
        ap.error(f"--duration {args.duration} must be >= 0")
    if args.live and not 1.0 <= args.rate <= 600.0:
        ap.error(f"--rate {args.rate} must be in [1, 600] objects per minute")
    if not args.live and not (args.bag / "metadata.yaml").is_file():
        ap.error(f"--bag {args.bag}: not a rosbag2 directory (no metadata.yaml)")
    opts = DemoOptions(
        live=args.live,
        bag=args.bag.resolve(),
        duration=args.duration,
        fidelity=args.fidelity,
        rate=args.rate,
        arrival=args.arrival,
        report=args.report.resolve(),
        foxglove=args.foxglove,
    )
    workdir = Path(tempfile.mkdtemp(prefix="par4_demo_"))
    try:
        demo = Demo(opts, workdir)
    except Par4Error as err:
        print(f"demo: error: {err}", file=sys.stderr)
        return 2
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, demo.on_signal)
    what = "live objects from conveyor_sim" if opts.live else f"bag {opts.bag}"
    demo.stack.say(f"conveyor demo: {what}, {opts.fidelity} mock; params {demo.params}")
    try:
        code = demo.run()
    except Par4Error as err:
        demo.stack.complain(str(err))
        code = 1
    finally:
        clean = demo.stop()
    if code == 0:
        if not clean:
            demo.stack.complain("not every process ended cleanly (see above); reporting anyway")
        code = demo.report()
    shutil.rmtree(workdir, ignore_errors=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
