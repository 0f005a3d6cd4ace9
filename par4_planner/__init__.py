"""Par4 motion library (paths, time laws, trajectories) and planner tools; no ROS imports."""
