"""ROS adapters of the planner: the shared stack client (client) used by tools, benches and
tests."""

__all__ = ["client"]
