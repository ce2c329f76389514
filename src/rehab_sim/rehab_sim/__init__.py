"""MuJoCo models of the seed robots, the virtual patient and the simulator node
(the reference driver).
"""
