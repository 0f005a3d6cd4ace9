"""Command-line tools on the running stack (use rclpy through ``par4_planner.ros``): the demo."""
