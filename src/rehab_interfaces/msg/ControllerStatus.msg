# What the controller did on the last tick (published at a decimated rate).
std_msgs/Header header
uint64 tick
string controller
uint8 state                     # SessionState.STATE_* obeyed
uint8 mode                      # SessionState.MODE_* obeyed
string[] name                   # joint names
float64[] error                 # target - position per joint, rad | m
float64[] reference             # internal reference (impedance trajectory, admittance q_r...)
float64[] assistance_effort     # effort the robot adds to help, N*m | N
string[] parameter_name         # adapted parameters / gains, e.g. I_hat, B_hat, G_hat, kp
float64[] parameter_value
bool saturated                  # output clipped at the effort limit on this tick
bool fault                      # controller fault (NaN, invalid state); effort set to zero
string fault_reason
float64 compute_time            # s spent in the core step
