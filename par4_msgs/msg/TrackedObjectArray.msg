# All objects of one vision frame.
std_msgs/Header header            # stamp = image capture time; frame_id = frame of the positions (par4_base)
TrackedObject[] objects           # objects seen in this frame (their own stamps normally equal header.stamp)
