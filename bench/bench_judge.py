"""The world's grasp judge against the joint-state spacing (ROS-free).

Planned conveyor cycles (the planner's own ``CyclePlanner``, time-optimal law) are sampled as
``joint_states`` every h (250 Hz, and the gaps of a loaded machine: one, two, four samples lost),
at every phase of the sampling against the cycle; the world's ``JointHistory`` holds them. At the
vacuum closing the tool's velocity is taken two ways and compared with the object's (the belt's,
which the planned tool has through the dwell):

- interpolated at the closing (cubic Hermite between the samples around it: what the world
  judged before; they straddle the end of the approach, where the tool still decelerates);
- at the first sample measured at or after the closing (what ``World`` judges now: the tool
  tracks the object through the dwell).

Printed beside the grasp velocity tolerance (0.05 m/s): an error above it is a false failed
grasp. Usage: ``python bench/bench_judge.py``.
"""

from __future__ import annotations

import numpy as np
from benchlib import report

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.kinematics import Kinematics
from par4_planner.conveyor.belt import BeltConfig, BeltEstimator
from par4_planner.conveyor.intercept import CycleConfig, CyclePlanner
from par4_planner.conveyor.tracking import Detection, Tracker
from par4_planner.conveyor.world import JointHistory, WorldConfig
from par4_planner.motion.cycle import Law, MoveOptions

V = 0.5  # belt speed [m/s]
OBJECTS = [(-0.60, 0.05), (-0.50, -0.10), (-0.65, 0.12)]  # (x, y) at detection [m]
SPACINGS = [0.004, 0.008, 0.010, 0.012, 0.020]  # [s]: 250 Hz; 1, 2, 4 lost; 100 Hz (stack tests)
PHASES = 40


def cycles(dyn: Dynamics) -> list:
    belt = BeltEstimator(BeltConfig())
    for k in range(30):
        t = 100.0 + 0.01 * k
        belt.update(t, V * (t - 100.0), V, True)
    cp = CyclePlanner(
        dyn.config, CycleConfig(options=MoveOptions(law=Law.TIME_OPTIMAL)), dynamics=dyn
    )
    out = []
    for x, y in OBJECTS:
        det = Detection("a", "box", 100.25, (x, y, -0.70), 0.3, 0.125)
        track, _ = Tracker(belt).update(det)
        out.append(cp.plan(track, belt, belt.check(100.29), 100.3))
    return out


def main() -> None:
    config = load_robot_config()
    dyn, kin = Dynamics(config), Kinematics(config)
    tolerance = WorldConfig().grasp_velocity_tolerance
    plans = cycles(dyn)
    rows = []
    for h in SPACINGS:
        worst_interp = worst_after = 0.0
        for plan in plans:
            traj = plan.trajectory
            t_vac = next(t for t, name, on in plan.outputs if name == "vacuum" and on)
            true = traj.sample_at(np.array([t_vac]))
            for phase in np.arange(PHASES) * h / PHASES:
                ts = np.arange(phase, traj.duration, h)
                s = traj.sample_at(ts)
                hist = JointHistory(1e9, 0.05)
                for k, t in enumerate(ts):
                    hist.add(float(t), s.q[k], s.qd[k])
                got = hist.sample(t_vac)
                assert got is not None
                q, qd = got
                X = kin.pose_from_joints(q)
                v = kin.pose_velocity(X, q, qd)[:3]
                worst_interp = max(worst_interp, float(np.linalg.norm(v - true.Xd[0, :3])))
                t_j = hist.next_time(t_vac)
                assert t_j is not None
                j = int(np.searchsorted(ts, t_j))
                X = kin.pose_from_joints(s.q[j])
                v = kin.pose_velocity(X, s.q[j], s.qd[j])[:3]
                # the tool against the object's velocity (the belt's): what is judged
                worst_after = max(worst_after, float(np.linalg.norm(v - [V, 0.0, 0.0])))
        rows.append([h * 1e3, worst_interp, worst_after, tolerance])
    report(
        "judge",
        [
            "joint_states spacing [ms]",
            "interpolated (before) [m/s]",
            "first sample after (now)",
            "grasp tolerance",
        ],
        rows,
        note=f"velocity error at the vacuum closing, worst of {len(plans)} planned cycles x "
        f"{PHASES} sampling phases; above the tolerance: a false failed grasp",
    )


if __name__ == "__main__":
    main()
