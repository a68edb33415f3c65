"""Real-time core: robot model, coupling laws, safety, drivers.

This package is on the 1 kHz path: it imports numpy, scipy.linalg, pinocchio, mujoco,
numba and the standard library only (filterpy, the Kalman filter's reference, on
demand), and never touches the web or the disk per tick.
"""
