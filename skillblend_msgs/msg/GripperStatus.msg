# The gripper's MEASURED state (topic /driver/gripper_status), not what was commanded.
std_msgs/Header header
float64 position            # [-] measured opening, 0 closed ... 1 open
bool object_detected        # the fingers stopped on an object (Robotiq OBJ 1 or 2)
string fault                # '' when none
