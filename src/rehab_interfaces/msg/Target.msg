# Desired motion for one control tick, published by the trajectory node.
# Arrays are indexed like `name`. Joint space: rad, rad/s, rad/s^2 (or m, m/s, m/s^2 for
# prismatic joints); task space: m, m/s, m/s^2.

uint8 SPACE_JOINT = 0
uint8 SPACE_TASK = 1

std_msgs/Header header
uint8 space              # SPACE_JOINT or SPACE_TASK
string[] name            # joint names (joint space) or task coordinates (task space)
float64[] position
float64[] velocity
float64[] acceleration
bool active              # false before start, while paused and after the end
float64 progress         # 0..1 through the exercise
uint32 segment           # index of the current segment / repetition / reach / cycle
uint32 trial             # trial index within the session
string kind              # generator: sinusoid, min_jerk, waypoints, notes, hold
