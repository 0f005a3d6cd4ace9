"""Par4 motion library (paths, time laws, trajectories) and planner tools. Imports no ROS package."""
