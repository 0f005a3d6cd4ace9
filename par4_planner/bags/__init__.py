"""rosbag2 support with ``rosbags``: a typestore with the par4_msgs types (typestore)."""

__all__ = ["typestore"]
