"""rclpy nodes of par4_driver (thin adapters: parameters, topics, services, actions)."""
