"""Pure math of shape servoing: numpy arrays in, numpy arrays out. No I/O, no threads.

Imports neither app nor drivers. The servo laws and their limits are in core.servo.
"""
