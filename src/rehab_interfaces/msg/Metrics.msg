# A set of named metric values (seed metrics: P, ROM, S, W, RMS error, success rate, ...).
uint8 SCOPE_PERIODIC = 0
uint8 SCOPE_TRIAL = 1
uint8 SCOPE_CYCLE = 2
uint8 SCOPE_NOTE = 3
uint8 SCOPE_SESSION = 4

std_msgs/Header header
uint8 scope
uint32 index                    # trial / cycle / note index for that scope
string[] name                   # e.g. motor_function_index, rom_max, rms_error.elbow
float64[] value
string[] unit                   # '1', 'rad', 'N', 'J', 'deg', ...
