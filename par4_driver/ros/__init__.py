"""ROS adapters: message conversions, rclpy compatibility and the nodes (driver, state). The only
layer of par4_driver that imports rclpy or ROS message packages."""

__all__ = ["compat", "conversions", "nodes"]
