"""Devices, real or simulated, behind the small interfaces in drivers.interfaces: the RealSense
camera (realsense), Dynamixel servos (dynamixel/) and the simulated twins (sim/).

May import core; never app.
"""
