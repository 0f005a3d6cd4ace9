"""The driver core (ROS-free): goals and result codes, interpolation and splice (execution),
goal validation (validation), the controller stepped once per period (controller) and its
Ruckig moves (moves). Depends on the model and the hardware interface only."""

__all__ = ["controller", "execution", "moves", "validation"]
