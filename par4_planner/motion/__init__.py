"""Motion planning (ROS-free): paths, time laws, the time-optimal and torque-minimal laws,
trajectories resolved through the IGM, limit checks, Ruckig baselines and ``plan_move``."""

__all__ = ["cycle", "limits", "paths", "ruckig_moves", "timelaws", "topp", "trajectory"]
