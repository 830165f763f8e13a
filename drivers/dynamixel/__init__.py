"""Dynamixel servos on a Protocol 2.0 bus (dynamixel-sdk): the bus, the tendon actuator, the
gripper, and the spool calibration (tendon length <-> ticks).

May import: drivers.interfaces, core. The SDK is imported only when a Dynamixel device is
configured.
"""
