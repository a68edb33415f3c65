"""Real-time core: robot model, coupling laws, safety, drivers.

This package is on the 1 kHz path: it imports numpy, pinocchio, filterpy, mujoco and
the standard library only, and never touches the web or the disk per tick.
"""
