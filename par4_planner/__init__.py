"""Par4 motion planning: ``motion`` (ROS-free: paths, laws, trajectories, plan_move), ``conveyor``
(belt tracking), ``bags`` (rosbag2 types), ``ros`` (the stack client), ``tools`` (demo).

Imports from par4_driver only its model, errors and the Ruckig primitives of ``control.moves``.
"""
