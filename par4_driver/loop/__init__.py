"""The real-time control loop process (process) and its scheduling helper (realtime): runs the
controller against the hardware plugin at the control rate, away from rclpy."""

__all__ = ["process", "realtime"]
