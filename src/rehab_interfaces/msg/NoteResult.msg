# Outcome of one note, published by the metrics node; the success-rate controller adapts on it.
std_msgs/Header header
uint32 id
uint8 lane               # Note.LANE_*
bool hit                 # reached within tolerance at the note time (and returned to neutral)
bool blocked             # blocked notes never adapt the gains
float64 timing_error     # s, time of closest approach minus note time
float64 position_error   # m, closest approach minus target
float64[] peak_force     # N, peak interaction force per finger during the note [index, middle]
float64 effort           # blocked notes: peak force / isometric maximum (0..1+); else NaN
float64 individuation    # blocked single-finger notes: wrong / right normalised force; else NaN
float64 success_rate     # 0..1 over the last 25 non-blocked notes
uint32 count             # notes judged so far
