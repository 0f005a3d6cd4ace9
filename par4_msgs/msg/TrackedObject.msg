# One object reported by the vision tracker.
# Positions are in the frame of the enclosing header (par4_base unless stated otherwise), as they were
# at `stamp` (the image capture time, not the time of publication): the planner adds the belt travel
# since then (latency compensation).

string id                         # tracker's object id, unique and stable across frames
string class_name                 # object class / recipe name ("" = unknown)
builtin_interfaces/Time stamp     # image capture time of this detection [s, ns], ROS clock
geometry_msgs/Point position      # grasp point at `stamp` [m], header frame (par4_base)
float64 yaw                       # object yaw about +z at `stamp` [rad], header frame, in (-pi, pi]
geometry_msgs/Vector3 velocity    # object velocity [m/s], header frame; all NaN = use the belt velocity
float64 belt_position             # conveyor position at `stamp` [m] (ConveyorState.position); NaN = unknown
float64 confidence                # detection confidence [0, 1]
