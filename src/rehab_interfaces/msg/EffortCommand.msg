# Joint effort command answering one RobotState. The header stamp and `tick` are copied from
# the RobotState it answers, so the loop latency can be measured end to end.

std_msgs/Header header
uint64 tick              # tick of the RobotState answered
string[] name            # joint names, must match the robot's
float64[] effort         # N*m (revolute) | N (prismatic), before the driver's own limits
string controller        # algorithm that produced it
uint8 state              # SessionState.STATE_* the controller obeyed
uint8 mode               # SessionState.MODE_* the controller obeyed
