# Additive disturbance effort applied by the simulator on top of the actuators
# (experiments of seed 002 sec. 4.2 and seed 004 sec. 4.4-4.5). Holds until replaced.
std_msgs/Header header
string[] name            # joint names
float64[] effort         # N*m | N
