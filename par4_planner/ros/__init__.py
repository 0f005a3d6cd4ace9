"""ROS adapters of the planner: the stack client (client) and the starting and stopping of the
installed executables as child processes (processes), shared by tools, benches and tests."""

__all__ = ["client", "processes"]
