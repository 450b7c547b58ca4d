"""The puppet: its description, inverse kinematics, calibration, run loop and CLI."""
