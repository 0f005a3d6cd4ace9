# A digital output (gripper, vacuum) switched at a given time of a trajectory.
builtin_interfaces/Duration time_from_start   # when to switch, relative to the trajectory start [s, ns]
string name                       # output name, e.g. "vacuum" or "gripper" (driver parameter `outputs`)
bool value                        # true = on, false = off
