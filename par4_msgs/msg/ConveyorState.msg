# State of the conveyor belt, from an encoder or from the tracker.
std_msgs/Header header            # stamp = time the belt position was measured; frame_id = par4_base
float64 position                  # belt travel since an arbitrary origin [m], along `direction`
float64 velocity                  # belt speed [m/s] along `direction` (>= 0 when running forward)
geometry_msgs/Vector3 direction   # unit vector of belt motion, header frame (par4_base) [-]
bool running                      # false when the belt is stopped or its encoder is faulty
