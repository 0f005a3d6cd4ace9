# One state change of one object in the planner (topic pick_events). Every object seen gets a
# DETECTED event and ends in exactly one final outcome (PICKED, MISSED, REJECTED, ABORTED):
# objects are never silently dropped; seen = picked + missed + rejected + aborted + still queued.

uint8 PICKED = 0                  # grasped and placed
uint8 MISSED = 1                  # left the pick window (or became unreachable) before it could be picked
uint8 REJECTED = 2                # refused on arrival (unreachable, invalid, late, duplicate, queue full)
uint8 ABORTED = 3                 # a started pick was interrupted (stop, hardware fault, preemption)
uint8 DETECTED = 4                # first seen (not a final outcome)
uint8 QUEUED = 5                  # waiting to be planned (again, after a re-plan: the reason says why)
uint8 ACCEPTED = 6                # its cycle is planned and sent to the driver (planned_pick_time set)

std_msgs/Header header            # stamp = time of the event; frame_id = par4_base
string object_id                  # TrackedObject.id
uint8 outcome                     # one of the constants above
string outcome_name               # "picked" | "missed" | "rejected" | "aborted" | "detected" | "queued" | "accepted"
string reason                     # why (human readable; empty when picked)
builtin_interfaces/Time detection_time   # capture time of the detection that was planned on
builtin_interfaces/Time planned_pick_time  # when the tool was planned to meet the object
builtin_interfaces/Time actual_pick_time   # when the grasp happened (zero if not picked)
geometry_msgs/Point pick_position # planned interception point [m], par4_base
float64 interception_error        # |tool - object| at the grasp [m] (NaN if not picked)
float64 cycle_time                # duration of the pick-and-place cycle [s] (NaN if not run)
