# One note of the finger game (seed 003 ch. 2): reach `target` at `time`, hold, return.
uint8 LANE_INDEX = 0
uint8 LANE_MIDDLE = 1
uint8 LANE_BOTH = 2

uint32 id
float64 time             # s, session time at which the note crosses the hit line
uint8 lane               # LANE_*
float64 target           # m, finger flexion target
float64 hold             # s, how long the target is held
bool blocked             # robot holds the finger; peak force measures effort
