"""MuJoCo stand-in for the hardware: worlds, the robot, simulated cameras, and controller
stand-ins that answer the drivers over the same transports and wire formats.

May import `drivers` (codecs, message types); nothing above it.
"""
