# The simulated world's truth about one object as it was put on the belt (topic
# conveyor_sim/truth, one message per object): what a replayed run is judged on (conveyor_sim
# with source: replay). Published when the camera first sees the object (its id is the first
# id the camera reported for it); every value is the one at the moment it was put on the belt.
# Positions are in the frame of the header (par4_base).
std_msgs/Header header            # stamp = when the object was put on the belt (ROS clock); frame_id = par4_base
string object_id                  # the world's true id (WorldOutcome.object_id: the first camera id)
string class_name                 # object class (TrackedObject.class_name)
geometry_msgs/Point position      # true grasp point at header.stamp [m], header frame
float64 yaw                       # true yaw about +z at header.stamp [rad], in (-pi, pi]
float64 symmetry                  # rotational symmetry of the class [rad] (2 pi = none): a grasp yaw is right modulo this
float64 belt_position             # encoder position at header.stamp [m] (as ConveyorState.position: quantised, wrapped)
float64 belt_travel               # true belt travel since the world's start at header.stamp [m] (exact, never wrapped)
