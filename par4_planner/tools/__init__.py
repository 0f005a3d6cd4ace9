"""Command-line tools that talk to the running stack (use rclpy): demo, client helpers."""
