"""Par4 robot model, hardware plugins and driver/state nodes.

The model layer (``config``, ``kinematics``, ``singularity``, ``workspace``, ``dynamics``,
``identification``) imports no ROS package; nodes live in ``par4_driver.nodes``.
"""
