"""Example 03 — run the Adept cycle on the mock hardware through the driver's control loop.

No ROS: this starts the driver's control-loop process (``LoopClient``: the hardware plugin and
the controller at 1 kHz, in a process of its own), enables it, and sends planned moves the way
the driver node does: validated into ``JointTrajectoryPlan``s, checked by the ``MotionChecker``,
then queued back to back (each stamped at the end of the one before). It prints each goal's
result and following error, and the loop's timing.

Run: ``tools/run python examples/03_adept_cycle_on_the_mock.py [cycles] [ideal|servo]``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from par4_driver.control.controller import ControllerParams, execution_limits, motion_checker
from par4_driver.control.execution import JointTrajectoryPlan, plan_from_points
from par4_driver.loop import protocol as pr
from par4_driver.loop.process import LoopClient, LoopSpec
from par4_driver.model import JOINT_NAMES, Dynamics, load_robot_config
from par4_driver.model.config import default_config_path
from par4_planner.motion.cycle import MoveOptions, plan_move

PICK = np.array([-0.1525, 0.0, -0.65, 0.0])  # x, y, z [m], tool yaw [rad]
PLACE = np.array([0.1525, 0.0, -0.65, 0.0])


def plan_of(samples, params: ControllerParams, checker) -> JointTrajectoryPlan:
    """A move's samples as the driver node passes them to the loop (validated, checked)."""
    plan = plan_from_points(
        list(JOINT_NAMES),
        samples.t.tolist(),
        samples.q.tolist(),
        samples.qd.tolist(),
        samples.qdd.tolist(),
        samples.tau.tolist(),
        execution_limits(checker.config),
        known_outputs=params.outputs,
    )
    plan.path_tolerance = np.full(4, params.path_tolerance)
    plan.goal_tolerance = np.full(4, params.goal_tolerance)
    checker.check_plan(plan)  # the interpolated motion, in this process (tens of ms)
    return plan


def at(plan: JointTrajectoryPlan, start: float) -> JointTrajectoryPlan:
    """The plan starting at monotonic time ``start`` [s] (a copy: each goal has its own)."""
    return replace(plan, start=start)


def main(argv: list[str]) -> int:
    cycles = int(argv[0]) if argv else 3
    fidelity = argv[1] if len(argv) > 1 else "servo"
    config = load_robot_config()
    dyn = Dynamics(config)
    params = ControllerParams()
    checker = motion_checker(config, params, dyn)
    home = np.array([*dyn.kin.home_pose[:3], 0.0])
    lead = plan_move(config, home, PICK, MoveOptions(), dynamics=dyn).samples
    go = plan_move(config, PICK, PLACE, MoveOptions(), dynamics=dyn).samples
    back = plan_move(config, PLACE, PICK, MoveOptions(), dynamics=dyn).samples
    print(f"Adept cycle: {1e3 * go.t[-1]:.1f} + {1e3 * back.t[-1]:.1f} ms (time-optimal law)")

    spec = LoopSpec(
        str(default_config_path()),
        "mock",
        {"fidelity": fidelity},
        params,
        # normal scheduling, and a watchdog lenient with a busy machine (the driver's defaults
        # stop the robot after one 20 ms period: right for a robot, not for an example)
        realtime_priority=0,
        max_period=0.2,
        max_overruns_per_s=1000,
    )
    loop = LoopClient(spec, on_event=lambda event: None)  # joint states etc. not needed here
    try:
        enabled = loop.call(pr.Activate())
        print(f"loop process {loop.process.pid} active ({fidelity} mock): {enabled.outcome.value}")
        first = replace(plan_of(lead, params, checker), start_now=True)
        lead_goal = loop.submit(at(first, time.monotonic()), time.monotonic())
        lead_goal.done.wait(5.0)
        print(f"home -> pick: {lead_goal.code.name} {lead_goal.message}")
        moves = [("pick->place", plan_of(go, params, checker))]
        moves.append(("place->pick", plan_of(back, params, checker)))
        # queue the cycle back to back: each move stamped where the previous one ends
        start = time.monotonic() + 0.1
        goals = []
        for k in range(cycles):
            for name, plan in moves:
                goals.append((k + 1, name, loop.submit(at(plan, start), time.monotonic())))
                start += plan.duration
                if len(goals) > params.queue_depth:  # keep the queue within its depth
                    goals[-params.queue_depth - 1][2].done.wait(5.0)
        for k, name, goal in goals:
            goal.done.wait(5.0)
            err = np.degrees(max(goal.max_error))
            print(f"cycle {k} {name}: {goal.code.name:10s} max following error {err:.3f} deg")
        status = loop.call(pr.Status())
        timing = status["loop"]
        print(
            f"loop: {timing['cycles']:.0f} periods, p99 {timing['period_p99_ms']:.3f} ms, "
            f"{timing['overruns']:.0f} overruns; goal ends {status['goal_ends']}"
        )
        ok = all(goal.code.name == "SUCCESSFUL" for _, _, goal in goals)
    finally:
        loop.close()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
