"""A Franka Research 3 under joint torque control, through pylibfranka (libfranka ≥ 0.16).

``read()`` blocks in libfranka's ``readOnce`` until the robot's next state, so the robot's
1 kHz clock paces the arm's process; pylibfranka holds the GIL meanwhile, which is why
each real arm has a process of its own. ``write()`` sends one ``Torques`` command
(gravity excluded, as the robot adds it; the robot model's Coriolis torque added,
``drivers.coriolis``). Torque control begins at the first ``read()``
after ``start()``, so the arm process's set-up in between costs the robot no missed
commands (it stops after 20). A reflex ends libfranka's torque control with an
exception: the driver then reads with ``read_once`` and reports the robot's mode and
errors, ignores commands, and restarts torque control only in ``recover()`` (an
explicit operator command).

No control object is ever dropped unfinished. libfranka's ``~ActiveControl`` runs
``cancelMotion`` for an unfinished control, and for a motion a reflex aborted that
throws inside the destructor, which terminates the process (C++ ``std::terminate``:
no ramp, no reason, no reset). ``readOnce`` raising after a reflex leaves the control
unfinished, so every path that ends a control (a reflex, a library error, ``stop()``)
goes through ``_retire``: a ``writeOnce`` with ``motion_finished`` and the last torque
sent, which marks the control finished before libfranka asks the robot to finish the
motion (``active_control.cpp``); that request may raise (an aborted motion), which is
caught and kept with libfranka's words; only then is the object let go, which also
frees the robot's control lock for the recovery. Every pylibfranka exception
(``ControlException``, ``NetworkException``, ``InvalidOperationException``, …) is
caught here and kept in ``control_error``; none leaves ``read``, ``write``, ``stop``.
libfranka enforces real-time scheduling unless the lab allows running without it
(``drivers.realtime_mode``).
"""

from __future__ import annotations

from dataclasses import replace as _replace
from typing import Any

import numpy as np

from haptwin.control.arm.arm_state import ArmMode, ArmState
from haptwin.control.drivers.errors import DriverError
from haptwin.control.drivers.libfranka_arm import LibfrankaArm
from haptwin.control.drivers.libfranka_arm import words as _words
from haptwin.control.drivers.libfranka_state import CLOCK_STOPPED
from haptwin.control.model import ArmModel


class Fr3Driver(LibfrankaArm):
    """One FR3; implements ``control.drivers.ArmDriver`` plus the lab's start-up calls.
    Its arguments are ``LibfrankaArm``'s."""

    robot_type = "fr3"
    robot_label = "FR3"

    def __init__(self, name: str, address: str, model: ArmModel, allow_no_rt: bool = False) -> None:
        try:
            import pylibfranka
        except ImportError as exc:
            raise DriverError(
                f"{name}: the FR3 driver needs pylibfranka: pip install -e '.[fr3]'"
            ) from exc
        self._lib = pylibfranka
        self._control: Any = None
        self._last_tau = [0.0] * 7
        self._connect(name, address, model, allow_no_rt)

    def _open(self, address: str, realtime_config: Any) -> None:
        self._robot = self._lib.Robot(address, realtime_config)

    def _load_model(self) -> Any:
        return self._robot.load_model()

    def _library(self) -> str:
        return f"pylibfranka {getattr(self._lib, '__version__', '?')}"

    # -- start-up --------------------------------------------------------------------

    def start(self) -> None:
        """Arm torque control: libfranka's begins at the next ``read()``.

        Raises ``DriverError`` under enforced real time in a process not at
        ``SCHED_FIFO`` (``realtime_mode.require_fifo``)."""
        self._arm()

    def _begin(self) -> None:
        self._armed = False
        self._last_tau = [0.0] * 7
        self.coriolis.reset()
        try:
            self._control = self._robot.start_torque_control()
        except Exception as exc:
            self._control = None
            self._control_error = f"torque control did not start: {_words(exc)}"

    def stop(self) -> None:
        """End torque control with ``motion_finished`` and the last torque sent (the robot
        then holds with its idle controller); after a reflex, only marks the dead control
        finished (``_retire``). Never raises."""
        self._armed = False
        if self._control is None:
            return
        try:  # one more state before the finishing command, as libfranka's own loop ends
            self._control.readOnce()
        except Exception as exc:  # control ended meanwhile (a reflex)
            self._control_error = self._control_error or _words(exc)
        self._retire()

    def _retire(self, error: BaseException | None = None) -> None:
        """Let the active control go, finished first so that its destructor sends nothing
        (see the module's docstring); ``error``: what ended it, in libfranka's words."""
        if error is not None:
            self._control_error = self._control_error or _words(error)
        control, self._control = self._control, None
        if control is None:
            return
        last = self._lib.Torques(self._last_tau)
        last.motion_finished = True
        try:
            control.writeOnce(last)
        except Exception as exc:  # an aborted motion's finish: libfranka's words kept
            self._control_error = self._control_error or _words(exc)
        del control  # finished: its destructor now only frees the control lock

    # -- ArmDriver ---------------------------------------------------------------------

    def read(self) -> ArmState:
        """The robot's next state; blocks until it arrives (about 1 ms)."""
        if self._armed:
            self._begin()
        if self._control is not None:
            try:
                state, duration = self._control.readOnce()
                arm = self._convert(state)
                self.elapsed = duration.to_sec()
                return arm
            except Exception as exc:  # a reflex or a broken link ends libfranka's control
                self._retire(exc)
        try:
            return self._convert(self._robot.read_once())
        except Exception as exc:  # the link is gone: the last state, its clock stopped
            self._control_error = self._control_error or _words(exc)
            if self._last_state is None:
                raise DriverError(f"{self.name}: no state from the FR3: {exc}") from exc
            last = self._convert(self._last_state)
            return _with_error(last, CLOCK_STOPPED)

    def write(self, tau: np.ndarray) -> None:
        """Command joint torques [N·m], (7,), gravity excluded; ignored outside torque control."""
        if self._control is None:
            return
        values = (self.coriolis.command(tau) if self._has_coriolis else tau).tolist()
        try:
            self._control.writeOnce(self._lib.Torques(values))
            self._last_tau = values
        except Exception as exc:
            self._retire(exc)

    # -- helpers -----------------------------------------------------------------------

    def _convert(self, state: Any) -> ArmState:
        self._last_state = state
        robot_time = state.time.to_sec()
        self.elapsed = max(robot_time - self.robot_time, 0.0) if self.robot_time else 0.0
        self.robot_time = robot_time
        arm = self._arm_state(state)
        if self._control is None and self._control_error and arm.mode is ArmMode.MOVE:
            # libfranka ended our control although the robot still reports Move.
            return _with_error(arm, "other_error")
        return arm


def _with_error(state: ArmState, error: str) -> ArmState:
    return _replace(state, errors=(*state.errors, error))
