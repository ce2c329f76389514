# Supervisor state (published latched, transient-local, on every change and at 10 Hz).
uint8 STATE_IDLE = 0
uint8 STATE_INITIALIZING = 1
uint8 STATE_READY = 2
uint8 STATE_RUNNING = 3
uint8 STATE_ASSISTING = 4       # position control after a deviation >= epsilon (seed 002)
uint8 STATE_PAUSED = 5
uint8 STATE_ESTOP = 6           # latched until reset with the robot at rest
uint8 STATE_DONE = 7
uint8 STATE_FAULT = 8

uint8 MODE_PASSIVE = 0          # seed 002 mode 0: robot moves the passive limb
uint8 MODE_ACTIVE_ASSIST = 1    # seed 002 mode 1: patient leads, robot assists as needed
uint8 MODE_RESISTIVE = 2        # seed 002 mode 2: admittance / resistance

std_msgs/Header header
uint8 state
uint8 mode
uint8 previous_state
string reason                   # why the last transition happened
string session_id
string protocol
string subject_id               # pseudonymous, never a name
uint32 trial
uint32 assistance_count         # entries into ASSISTING this session
float64 assistance_time         # s spent in ASSISTING this session
float64 deviation               # rad | m, max |target - position| at the last check
float64 blend                   # 0..1 weight of the assistive position loop (smooth transitions)
