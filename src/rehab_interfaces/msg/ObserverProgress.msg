# How far an observer of the per-tick stream (metrics, recorder, UI) has got, so that a
# lock-step driver never runs further ahead than the observer's queue holds: in lock-step
# the driver waits while its tick is more than a window ahead of the slowest observer
# (docs/realtime.md). Published a few tens of times a second.
std_msgs/Header header   # stamp = the newest robot_state stamp the observer has processed
string node              # the observer's fully qualified node name
uint64 processed         # robot_state messages processed since the observer started
