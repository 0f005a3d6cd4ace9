"""Record the bundled conveyor bag: conveyor_sim alone, its belt, camera and truth, into mcap.

``tools/run python -m par4_planner.tools.make_bag [-o data/conveyor_150ppm] [--force]``

Starts ``conveyor_sim`` (the installed config/nodes.yaml world with regular arrivals at
``--ppm`` objects per minute, the belt at ``--speed``) with its belt stopped, starts ``record``
on ``vision/objects``, ``conveyor/state`` and ``conveyor_sim/truth``, starts the belt once the
recorder has them all (so the first object is recorded whole), lets the feeder run for
``--duration`` seconds and records until the last object has passed the world's end (every
object of the bag can be judged), then stops both (the bag is closed cleanly). No robot is
needed: the source topics do not depend on one. The bag is then trimmed to start 0.5 s before
the belt does. Run it from the repository root with a
``ROS_DOMAIN_ID`` of your own (a second publisher on these topics would end up in the bag).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import rclpy
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from par4_driver.model.config import default_config_path
from par4_planner.bags.reader import read_bag
from par4_planner.bags.recorder import copy_bag
from par4_planner.ros.processes import NodeProcess, installed_executable, start_node

TOPICS = ("vision/objects", "conveyor/state", "conveyor_sim/truth")
BELT = "par4_msgs/msg/ConveyorState"


def world_params(directory: Path, ppm: float, duration: float) -> Path:
    """A params file: the installed nodes.yaml with the bag's world (belt stopped at start)."""
    data = yaml.safe_load(default_config_path("nodes.yaml").read_text())
    w = data["par4_conveyor_sim"]["ros__parameters"]
    w.update({"arrival": "regular", "arrival_rate": ppm, "duration": duration, "belt_speed": 0.0})
    w["source"] = "generate"
    out = directory / "make_bag_nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def set_belt_speed(speed: float, timeout: float = 10.0) -> None:
    """``ros2 param set /par4_conveyor_sim belt_speed <speed>``."""
    rclpy.init()
    node = rclpy.create_node("make_bag")
    try:
        cli = node.create_client(SetParameters, "/par4_conveyor_sim/set_parameters")
        if not cli.wait_for_service(timeout_sec=timeout):
            raise RuntimeError("par4_conveyor_sim/set_parameters is not available")
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=speed)
        req = SetParameters.Request(parameters=[Parameter(name="belt_speed", value=value)])
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
        res = fut.result()
        if res is None or not res.results[0].successful:
            raise RuntimeError(f"belt_speed not set: {res}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=Path("data/conveyor_150ppm"))
    ap.add_argument("--ppm", type=float, default=150.0, help="objects per minute (150)")
    ap.add_argument("--speed", type=float, default=0.5, help="belt speed [m/s] (0.5)")
    ap.add_argument("--duration", type=float, default=60.0, help="feeder time [s] (60)")
    ap.add_argument("--force", action="store_true", help="replace an existing output")
    args = ap.parse_args(argv)
    if args.output.exists():
        if not args.force:
            ap.error(f"{args.output} exists: --force replaces it")
        shutil.rmtree(args.output)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw"
        params = world_params(Path(tmp), args.ppm, args.duration)
        sim = start_node("conveyor_sim", params, r"conveyor_sim ready")
        rec = None
        try:
            argv_rec = [str(installed_executable("record")), "-o", str(raw)]
            rec = NodeProcess("record", [*argv_rec, "--topics", *TOPICS], ready=r"record ready")
            deadline = time.monotonic() + 30.0
            while sum("record: subscribed" in line for line in list(rec.lines)) < len(TOPICS):
                if time.monotonic() > deadline or rec.returncode is not None:
                    raise RuntimeError("record did not subscribe:\n" + "\n".join(rec.tail(20)))
                time.sleep(0.1)
            time.sleep(2.0)  # DDS matching of the recorder's subscriptions
            set_belt_speed(args.speed)
            c = yaml.safe_load(params.read_text())["par4_conveyor_sim"]["ros__parameters"]
            tail = (c["world_end"] - c["appear_at"]) / args.speed + 1.0
            total = args.duration + tail
            print(f"make_bag: belt at {args.speed} m/s, recording {total:.0f} s", flush=True)
            t_end = time.monotonic() + total
            while time.monotonic() < t_end:
                time.sleep(min(5.0, max(t_end - time.monotonic(), 0.0)))
                print(rec.tail(1)[0] if rec.tail(1) else "", flush=True)
        finally:
            if rec is not None:
                code = rec.stop()
                print("\n".join(rec.tail(2)))
                if code != 0:
                    raise RuntimeError(f"record ended with status {code}")
            sim.stop()
        # the bag starts 0.5 s before the belt (its stopped lead is of no use to a replay)
        belt = read_bag(raw, ["/conveyor/state"])
        assert belt.typestore is not None
        start = next(
            m.log_time - 500_000_000
            for m in belt.messages
            if belt.typestore.deserialize_cdr(m.data, BELT).velocity > 0  # type: ignore[attr-defined]
        )
        copy_bag(raw, args.output, start_ns=start)
    bag = read_bag(args.output)
    size = sum(p.stat().st_size for p in args.output.iterdir())
    counts = ", ".join(f"{t.name} {t.count}" for t in bag.topics.values())
    print(f"make_bag: {args.output}: {size / 1e6:.2f} MB, {counts}", flush=True)
    return 0 if not bag.problems else 1


if __name__ == "__main__":
    raise SystemExit(main())
