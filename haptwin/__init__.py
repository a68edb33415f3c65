"""haptwin: haptic-guided teleoperation of a Franka arm with an identical twin master."""

__version__ = "0.1.0"
__all__ = ["__version__"]
