# A digital output as it switched, published by the driver on `digital_outputs`.
std_msgs/Header header            # stamp = when the loop switched it (ROS clock); frame_id = ""
string name                       # output name (driver parameter `outputs`), e.g. "vacuum"
bool value                        # true = on, false = off
builtin_interfaces/Duration time_from_start  # when, relative to the start of the goal that switched it
