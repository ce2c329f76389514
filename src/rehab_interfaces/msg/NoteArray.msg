# Notes inside the look-ahead window, as displayed to the patient.
std_msgs/Header header
float64 lookahead        # s, width of the window ahead of the hit line
Note[] notes
