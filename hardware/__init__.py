"""Dynamixel Protocol 2.0: the driver on dynamixel-sdk and the emulated bus on a pty.

Nothing here knows about dance: it moves joint targets (in ticks or calibrated radians)
to servos and reads back what they did.
"""
