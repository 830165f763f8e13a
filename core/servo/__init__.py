"""The servo step: the laws side by side (laws: paper, end_effector, broyden, integral) and
what every law goes through (limits: the damped least-squares inverse, the speed and length
limits, ServoStep).

Pure math on numpy arrays: may import core only.
"""
