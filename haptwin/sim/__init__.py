"""The simulated world: the twin-arm MuJoCo scene, the simulated Franka driver, the task.

Part of the real-time side: numpy, mujoco, pinocchio and the standard library only.
"""
