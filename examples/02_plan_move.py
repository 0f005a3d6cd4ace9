"""Example 02 — plan a pick-and-place move and print its peaks.

Plans the Adept test move (305 mm across, 25 mm up and down) with the time-optimal law and with
the adaptive constant-jerk law, resolves each through the IGM at 1 ms, checks it against the
robot's joint limits (``JointLimitSet``, the type the driver validates goals with) and prints
duration, peak Cartesian acceleration, jerk and speed, joint speed and motor torques.

Run: ``tools/run python examples/02_plan_move.py``.
"""

from __future__ import annotations

import sys

import numpy as np

from par4_driver.model import Dynamics, JointLimitSet, load_robot_config
from par4_planner.motion.cycle import Law, MoveOptions, plan_move
from par4_planner.motion.limits import check_limits

PICK = np.array([-0.1525, 0.0, -0.65, 0.0])  # x, y, z [m], tool yaw [rad]
PLACE = np.array([0.1525, 0.0, -0.65, np.radians(90.0)])


def main() -> int:
    config = load_robot_config()
    dyn = Dynamics(config)
    limits = JointLimitSet.from_config(config)
    for law in (Law.TIME_OPTIMAL, Law.ADAPTIVE):
        move = plan_move(config, PICK, PLACE, MoveOptions(law=law, corner=0.025), dynamics=dyn)
        s = move.summary()
        torques = ", ".join(f"{s[f'peak_torque_{i}']:.1f}" for i in range(1, 5))
        print(f"{law.value}:")
        print(f"  duration          {1e3 * s['duration']:.1f} ms")
        print(f"  peak acceleration {s['peak_acceleration']:.1f} m/s^2")
        print(f"  peak jerk         {s['peak_jerk']:.0f} m/s^3")
        print(f"  peak speed        {s['peak_speed']:.2f} m/s")
        print(f"  peak joint speed  {s['peak_joint_speed']:.1f} rad/s (limit {limits.velocity})")
        print(f"  peak torques      {torques} N m (drive peak {limits.torque})")
        print(f"  planned in        {1e3 * s['planning_time']:.1f} ms")
        assert check_limits(move.samples, limits) == []
    return 0


if __name__ == "__main__":
    sys.exit(main())
