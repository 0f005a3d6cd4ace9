"""Conveyor tracking (ROS-free): belt model, object tracking, interception (issue 11)."""

__all__: list[str] = []
