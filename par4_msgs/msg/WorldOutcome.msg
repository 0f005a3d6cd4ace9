# The simulated world's own verdict on one object (conveyor_sim/outcomes): ground truth, computed
# from the object's true motion and the robot's measured joints, never from the planner's claims.
uint8 PLACED = 0                  # grasped within tolerance, carried and released at the place station
uint8 DROPPED = 1                 # grasped, then released away from the place station (or vacuum lost)
uint8 PASSED = 2                  # left the belt's end of the world without being grasped
uint8 FAILED_GRASP = 3            # the vacuum closed near it but outside the grasp tolerance
std_msgs/Header header            # stamp = time of the verdict; frame_id = par4_base
string object_id                  # the world's true id (the first id the camera reported for it)
uint8 outcome                     # one of the constants above
string outcome_name               # "placed" | "dropped" | "passed" | "failed_grasp"
string reason                     # why (human readable; empty when placed)
builtin_interfaces/Time grasp_time  # when the vacuum closed on it (zero if never)
geometry_msgs/Point grasp_position  # true object position at the grasp [m], par4_base
float64 interception_error        # |tool - object| at the grasp [m], true positions (NaN if never)
float64 velocity_error            # |tool velocity - object velocity| at the grasp [m/s] (NaN if never)
geometry_msgs/Point release_position  # where the tool released it [m] (NaN if never)
