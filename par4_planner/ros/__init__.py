"""ROS adapters of the planner: the stack client (client), the starting and stopping of the
installed executables as child processes (processes), shared by tools, benches and tests, and the
live view for the Foxglove app (foxglove_bridge, with the ros2msg definitions of msgdef)."""

__all__ = ["client", "foxglove_bridge", "msgdef", "processes"]
