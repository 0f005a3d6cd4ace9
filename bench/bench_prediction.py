"""Prediction benchmark: how close the planner's cycles aim at the true object, without ROS.

The bundled bag (``data/conveyor_150ppm``: camera, belt and the world's ground truth) is fed to
the planner core (``PickPlanner``) in recorded order, as the node does: belt states, detections,
a planning step every 10 ms, cycles "finished" at their planned end, and the re-targeting of
cycles not started yet. For each object's last plan: |planned grasp point − true grasp point at
the planned pick time| (the true point from ``conveyor_sim/truth`` and the recorded belt travel).
Every plan and re-target is also checked by the driver's own ``MotionChecker`` as the driver node
would (the number it would refuse must be 0).

Beside it, the baseline from the same bag: the camera's own error per detection (what a planner
that aimed at the newest detection would inherit). Target (issue 11): true interception error
p99 ≤ 0.5 mm with the ideal mock — the prediction is the part of it that does not depend on
execution.

Usage: ``python bench/bench_prediction.py [--retarget-min 2e-4] [--min-frames 10]``.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np
from benchlib import report

from par4_driver.control.controller import ControllerParams, execution_limits, motion_checker
from par4_driver.control.execution import GoalRejected, plan_from_points
from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.bags.reader import read_bag
from par4_planner.conveyor.intercept import CycleConfig, CyclePlan, InterceptionError
from par4_planner.conveyor.planner import PickPlanner, PlannerConfig, Strategy
from par4_planner.conveyor.tracking import Detection
from par4_planner.motion.cycle import Law, MoveOptions

REPO = Path(__file__).resolve().parent.parent
BAG = REPO / "data" / "conveyor_150ppm"


def sec(t) -> float:
    return t.sec + t.nanosec * 1e-9


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--retarget-min", type=float, default=2e-4, help="[m] (node default)")
    ap.add_argument("--min-frames", type=int, default=10, help="(node default)")
    args = ap.parse_args()
    cfg = load_robot_config()
    robot = cfg.with_payload(0.1)
    dyn = Dynamics(robot)
    checker = motion_checker(cfg, ControllerParams(), Dynamics(cfg))
    limits = execution_limits(cfg)
    names = list(ControllerParams().joint_names)
    opts = MoveOptions(
        law=Law.TIME_OPTIMAL, a_max=150.0, j_max=1e5, topp_step=4e-3, rise=0.02, corner=0.025
    )
    pp = PickPlanner(
        robot,
        PlannerConfig(
            cycle=CycleConfig(options=opts),
            strategy=Strategy.LOOKAHEAD,
            lookahead=4,
            pipeline=3,
            send_margin=0.12,
            min_frames=args.min_frames,
            retarget_min=args.retarget_min,
            retarget_max=5e-3,
        ),
        dyn,
    )
    refused: list[str] = []

    def driver_takes(plan: CyclePlan, what: str) -> bool:
        s = plan.samples
        try:
            p = plan_from_points(
                names, s.t.tolist(), s.q.tolist(), s.qd.tolist(), s.qdd.tolist(),
                s.tau.tolist(), limits,
            )  # fmt: skip
            checker.check_plan(p)
        except GoalRejected as err:
            refused.append(f"{what} {plan.track_id}: {err}")
            return False
        return True

    bag = read_bag(BAG)
    ts = bag.typestore
    msgs = sorted(bag.messages, key=lambda m: m.log_time)
    decoded = [(m.topic, ts.deserialize_cdr(m.data, bag.topics[m.topic].msgtype)) for m in msgs]
    truth = {o.object_id: o for topic, o in decoded if topic == "/conveyor_sim/truth"}
    belt = [
        (sec(o.header.stamp), o.position) for topic, o in decoded if topic == "/conveyor/state"
    ]
    bt, bp = np.array([b[0] for b in belt]), np.array([b[1] for b in belt])
    inputs = [
        (sec(o.header.stamp), topic, o) for topic, o in decoded if topic != "/conveyor_sim/truth"
    ]
    inputs.sort(key=lambda x: x[0])

    def true_at_travel(oid: str, travel: float) -> np.ndarray:
        """The object's true grasp point when the belt has travelled ``travel`` [m]."""
        tr = truth[oid]
        return np.array([tr.position.x + travel - tr.belt_travel, tr.position.y, tr.position.z])

    def true_point(oid: str, t: float) -> np.ndarray:
        return true_at_travel(oid, float(np.interp(t, bt, bp)))

    camera = [
        float(np.linalg.norm(
            np.array([d.position.x, d.position.y, d.position.z])
            - true_at_travel(d.id, d.belt_position)
        ))
        for _, topic, o in inputs if topic == "/vision/objects" for d in o.objects
    ]  # fmt: skip
    final: dict[str, CyclePlan] = {}
    sent: list[CyclePlan] = []
    k, now = 0, inputs[0][0]
    n_plans = n_retargets = 0
    while k < len(inputs) or sent:
        now += 0.01
        while k < len(inputs) and inputs[k][0] <= now:
            stamp, topic, o = inputs[k]
            k += 1
            if topic == "/conveyor/state":
                pp.on_belt(stamp, o.position, o.velocity, o.running)
                continue
            for d in o.objects:
                p = d.position
                pp.on_detection(
                    now,
                    Detection(d.id, d.class_name, sec(d.stamp), (p.x, p.y, p.z), d.yaw,
                              d.belt_position, d.confidence),
                )  # fmt: skip
        for plan in [p for p in sent if p.t_end <= now]:
            sent.remove(plan)
            pp.finished(now, plan.track_id, True, "")
        plan = pp.plan_next(now, True)
        if plan is not None:
            n_plans += 1
            if driver_takes(plan, "cycle") and pp.sent(now, plan):
                sent.append(plan)
                final[plan.track_id] = plan
        cand = pp.retarget_candidate(now)
        if cand is not None:
            old, track, belt_copy, blend_from = cand
            try:
                new = pp.cycles.retarget(old, track, belt_copy, blend_from)
            except InterceptionError:
                pp.retarget_counts[old.track_id] += 1
                continue
            n_retargets += 1
            if driver_takes(new, "re-target") and pp.retargeted(now, old, new):
                sent = [new if p is old else p for p in sent]
                final[old.track_id] = new
                pp.retarget_answer(old.track_id, True)
            else:
                pp.retarget_counts[old.track_id] += 1
    events = collections.Counter(e.state.name for e in pp.take_events())
    err = np.array(
        [np.linalg.norm(p.pick_position - true_point(t, p.t_pick)) for t, p in final.items()]
    )
    cam = np.array(camera)
    mm = 1e3
    rows = [
        ["camera, per detection (baseline)", cam.size,
         f"{np.percentile(cam, 50) * mm:.3f}", f"{np.percentile(cam, 99) * mm:.3f}",
         f"{cam.max() * mm:.3f}"],
        ["planner, last plan per object", err.size,
         f"{np.percentile(err, 50) * mm:.3f}", f"{np.percentile(err, 99) * mm:.3f}",
         f"{err.max() * mm:.3f}"],
    ]  # fmt: skip
    report(
        "bench_prediction",
        ["aim", "n", "p50 [mm]", "p99 [mm]", "max [mm]"],
        rows,
        note=(
            f"bundled bag {BAG.name}; {n_plans} cycles and {n_retargets} re-targets planned, "
            f"{len(refused)} refused by the driver's checker (must be 0); events {dict(events)}; "
            f"retarget_min {args.retarget_min} m, min_frames {args.min_frames}; "
            "target: true interception error p99 <= 0.5 mm (ideal mock), of which this is the "
            "prediction's part"
        ),
    )
    for line in refused:
        print("  refused:", line)
    return 1 if refused else 0


if __name__ == "__main__":
    sys.exit(main())
