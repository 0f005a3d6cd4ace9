"""Par4 robot model, driver core, control loop, hardware plugins and ROS nodes.

Layers, each a subpackage; imports point one way only (test/test_architecture.py):

    ros (conversions, compat, nodes) → loop (process) → control (controller, execution,
    validation, moves) → hardware (interface, mock) → model (config, kinematics, dynamics, ...)

Only ``ros`` imports rclpy or ROS message packages. ``errors`` is shared by every layer.
"""
