# One consistent snapshot of the robot and the person in it, published once per control tick
# by the simulator or a hardware driver. Arrays are indexed like `name`.
# Units: revolute joints rad, rad/s, N*m; prismatic joints m, m/s, N.

# Status bits (bitwise OR in `status`).
uint16 STATUS_OK = 0
uint16 STATUS_WATCHDOG = 1          # no fresh command: safe damping torque applied
uint16 STATUS_LIMIT = 2             # a position/velocity/effort limit clipped or tripped
uint16 STATUS_ESTOP = 4             # the driver itself is in safe torque because of e-stop
uint16 STATUS_REJECTED_COMMAND = 8  # the last command was rejected (bad names, NaN, stale)
uint16 STATUS_FAULT = 16            # the driver faulted (e.g. non-finite physics); torque off
uint16 STATUS_LOCKSTEP_MISS = 32    # lock-step: the answer to the previous tick did not arrive

std_msgs/Header header   # stamp = sim/driver time of this sample
uint64 tick              # control tick index since the last reset
string robot             # robot model id: elbow, rehabroby, finger, planar_arm, parallel4, lowerlimb

string[] name            # joint names, fixed order for a robot
float64[] position       # rad | m
float64[] velocity       # rad/s | m/s
float64[] effort         # actuator effort actually applied after the driver's limits, N*m | N
float64[] interaction    # measured human-robot interaction effort mapped to the joints, N*m | N
                         # (positive = the person pushes in the joint's positive direction)
float64[] motor_current  # A; empty where the robot has no current sensing

string[] sensor_name     # raw force/torque sensor channels (e.g. elbow load cell f_e)
float64[] sensor_value   # N | N*m, indexed like sensor_name

string[] task_name       # task-space coordinates where the robot has them (x, y, z, yaw)
float64[] task_position  # m | rad
float64[] task_velocity  # m/s | rad/s

float64[] patient_effort # virtual patient's voluntary joint effort (sim ground truth, N*m | N);
                         # empty on real hardware
float64[] disturbance    # injected disturbance effort per joint (sim only), N*m | N

uint16 status            # STATUS_* bits
uint32 commands_rejected # running count since reset
uint32 watchdog_trips    # running count since reset
uint32 deadline_misses   # real-time overruns / lock-step misses since reset
