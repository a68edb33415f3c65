"""``import pylibfranka`` inside arm processes a test spawned: the fake robot of
``tests.control.fake_pylibfranka``, scripted from the environment, paced at 1 ms per
state, and aborting its process where libfranka's C++ would terminate it (an exception
thrown in ``~ActiveControl``). Put on ``sys.path`` by the test only, never installed.

- ``HAPTWIN_FAKE_Q``: the joint angles [rad] every state reports, comma separated.
- ``HAPTWIN_FAKE_REFLEX``: ``address:reads``: the robot at that address aborts its
  first torque control with a reflex after that many ``readOnce`` calls.
- ``HAPTWIN_FAKE_DROP``: a file; while it exists the Franka Hand grasps nothing.
"""

import os

from tests.control import fake_pylibfranka as _fake
from tests.control.fake_pylibfranka import (  # noqa: F401  (the module's API)
    ControlException,
    Gripper,
    GripperState,
    InvalidOperationException,
    NetworkException,
    RealtimeConfig,
    RobotMode,
    RobotState,
    Scripted,
    Torques,
)

__version__ = "0.21.3-fake"

Scripted.reset()
Scripted.abort_on_terminate = True
Scripted.period_s = 0.001
if os.environ.get("HAPTWIN_FAKE_Q"):
    Scripted.q = [float(x) for x in os.environ["HAPTWIN_FAKE_Q"].split(",")]


def _hand() -> tuple[float, bool]:
    dropped = os.path.exists(os.environ.get("HAPTWIN_FAKE_DROP", "/nonexistent"))
    return (0.0, False) if dropped else (0.02, True)


Scripted.hand_state = _hand


class Robot(_fake.Robot):
    def __init__(self, address: str, realtime_config: RealtimeConfig) -> None:
        super().__init__(address, realtime_config)
        at, _, reads = os.environ.get("HAPTWIN_FAKE_REFLEX", "").partition(":")
        if at == address:
            Scripted.reflex_after = int(reads)
