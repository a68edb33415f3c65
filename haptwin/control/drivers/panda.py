"""A Franka Emika Robot (Panda, system 4.x) under joint torque control, through panda-python.

panda-python (≥ 1.0) bundles libfranka 0.9.2, the last release for system 4.x, which has
no ``readOnce``/``writeOnce``. The driver does not use panda-python's own controllers
(their C++ thread sends the last torque it was given for as long as Python is silent,
and reaches Python's errors only through ``raise_error``); it calls libfranka's
``Robot.control`` itself, with libfranka's rate limiter and low-pass filter off
(``limit_rate=False, cutoff_frequency=1000``: haptwin's ``SafetyStage`` limits the rate
against the robot's ``tau_J_d``, and a 100 Hz filter would lag the coupling). Each
callback of that loop is one tick of the arm process (``CallbackLoop``): ``read()``
returns the callback's state, ``write()`` is its answer, so the robot paces the tick
as on the FR3, and a tick that does not answer in time ends control (the robot stops).
Each answer carries the robot model's Coriolis torque as well (``drivers.coriolis``).

Torque control begins at the first ``read()`` after ``start()``, so whatever the arm
process sets up in between costs the robot no missed commands. A reflex or a broken
link ends libfranka's control with an exception: the driver then reads with
``read_once``, reports the robot's mode and errors and libfranka's words
(``control_error``), ignores commands, and starts control again only in ``recover()``.
A state whose robot time does not advance (a cached state, a silent robot) carries the
error ``state_clock_stopped``, which the arm's watch latches.

Torque first, and a state that stops arriving latches within 5 ms. ``write()`` returns
only once libfranka's callback has taken the torque (``CallbackLoop.send``, waiting with
the GIL released), so the tick's post-write work never delays it. ``read()`` waits
``state_wait_s`` (5 ms) for the next state, on a condition that releases the GIL, then
ends control and reports the last state with the error (libfranka's own UDP timeout
would take 1 s, and ``Robot.control`` offers none shorter). Where the library thread
holds the GIL while it waits for the robot (panda-python's ``control`` binding does,
between callbacks), no Python thread can time out until it lets go; the state that then
arrives carries the robot time it was late by, and one more than ``STATE_LATE_S`` of
robot time after the last carries ``state_late``: the fault latches at the first moment
haptwin runs again, named with the robot's own milliseconds.

Not tested against a robot or a simulator here: franky-sim speaks libfranka's newer
protocol, which libfranka 0.9.2 refuses (see README, "Real arms"); the tests drive a
fake with panda-python's API and behaviour.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from haptwin.control.arm.arm_state import ArmState
from haptwin.control.drivers.callback_loop import TIMEOUT_S, CallbackLoop
from haptwin.control.drivers.errors import DriverError
from haptwin.control.drivers.libfranka_arm import LibfrankaArm
from haptwin.control.drivers.libfranka_state import CLOCK_STOPPED
from haptwin.control.model import ArmModel

#: libfranka's low-pass cutoff [Hz] at which its filter is off (``kMaxCutoffFrequency``).
CUTOFF_OFF_HZ = 1000.0
#: Longest wait [s] of ``read()`` for the robot's next state under torque control, and
#: the longest robot time [s] between two states before a fault: 5 robot ticks.
STATE_WAIT_S = 0.005
#: Longest robot time [s] between two states under torque control: 5 robot ticks.
STATE_LATE_S = 0.005
#: The error a state carries that came more than ``STATE_LATE_S`` of robot time after the
#: one before: the robot's states stopped arriving meanwhile (the arm's watch latches it).
STATE_LATE = "state_late"


class PandaDriver(LibfrankaArm):
    """One Panda; implements ``control.drivers.ArmDriver`` plus the lab's start-up calls.

    Args:
        name: ``"master"`` or ``"slave"``.
        address: the robot's FCI address.
        model: our model of the arm.
        tick_timeout_s: longest wait [s] of libfranka's callback for the tick's torque.
        state_wait_s: longest wait [s] of ``read()`` for the robot's next state.
        allow_no_rt: connect with libfranka's ``kIgnore`` (``drivers.realtime_mode``).
    """

    robot_type = "panda"
    robot_label = "Panda"

    def __init__(
        self,
        name: str,
        address: str,
        model: ArmModel,
        tick_timeout_s: float = TIMEOUT_S,
        state_wait_s: float = STATE_WAIT_S,
        allow_no_rt: bool = False,
    ) -> None:
        try:
            import panda_py
            import panda_py.libfranka
        except ImportError as exc:
            raise DriverError(
                f"{name}: the Panda driver needs panda-python: pip install -e '.[panda]'"
            ) from exc
        self._py = panda_py
        self._lib = panda_py.libfranka
        self._panda: Any = None
        self.tick_timeout_s = tick_timeout_s
        self.state_wait_s = state_wait_s
        self._loop: CallbackLoop | None = None
        #: States read under the current torque control.
        self._control_reads = 0
        self._last_time: float | None = None
        self._connect(name, address, model, allow_no_rt)

    def _open(self, address: str, realtime_config: Any) -> None:
        self._panda = self._py.Panda(address, realtime_config=realtime_config)
        self._robot = self._panda.get_robot()

    def _load_model(self) -> Any:
        return self._panda.get_model()

    def _library(self) -> str:
        return f"panda-python {getattr(self._py, '__version__', '?')} (libfranka 0.9.2)"

    # -- start-up --------------------------------------------------------------------

    def start(self) -> None:
        """Arm torque control: it begins at the next ``read()``.

        Raises ``DriverError`` when panda-python holds an error of its own controller
        thread (``raise_error``), which must be cleared first, or under enforced real
        time in a process not at ``SCHED_FIFO`` (``realtime_mode.require_fifo``).
        """
        try:
            self._panda.raise_error()
        except Exception as exc:
            raise DriverError(f"{self.name}: torque control did not start: {exc}") from exc
        self._arm()

    def stop(self) -> None:
        """End torque control with ``motion_finished`` (the robot then holds still)."""
        self._armed = False
        loop, self._loop = self._loop, None
        if loop is not None:
            loop.finish()

    # -- ArmDriver ---------------------------------------------------------------------

    def read(self) -> ArmState:
        """The robot's next state; under torque control, the state of libfranka's callback,
        which waits for ``write()``."""
        if self._armed and self._loop is None:
            self._begin()
        if self._loop is not None:
            # libfranka's first callback follows the robot's acceptance of the motion
            wait = self.state_wait_s if self._loop.states else max(self.state_wait_s, 1.0)
            state = self._loop.next_state(wait)
            if state is not None:
                self._control_reads += 1
                return self._late(self._convert(state), self._control_reads == 1)
            self._end_control(self._loop.error)
        try:
            self._py_error()
            state = self._robot.read_once()
        except Exception as exc:  # the link is gone: the last state, its clock stopped
            self._control_error = self._control_error or str(exc)
            if self._last_state is None:
                raise DriverError(f"{self.name}: no state from the Panda: {exc}") from exc
            state = self._last_state
        return self._convert(state)

    def write(self, tau: np.ndarray) -> None:
        """This tick's torque [N·m], (7,), gravity excluded; ignored outside torque control."""
        if self._loop is not None and self._loop.running:
            self._loop.send(self.coriolis.command(tau) if self._has_coriolis else tau)

    # -- helpers -----------------------------------------------------------------------

    def _begin(self) -> None:
        self.coriolis.reset()
        self._control_reads = 0

        def control(callback: Any) -> None:
            self._robot.control(callback, limit_rate=False, cutoff_frequency=CUTOFF_OFF_HZ)

        self._loop = CallbackLoop(control, self._torques, self.tick_timeout_s)
        self._loop.start()

    def _late(self, arm: ArmState, first: bool) -> ArmState:
        """``arm`` with ``state_late`` when it came more than ``STATE_LATE_S`` of robot time
        after the state before it (not for control's first state)."""
        if first or self.elapsed <= STATE_LATE_S + 1e-9:
            return arm
        self._control_error = self._control_error or (
            f"the robot's state came {self.elapsed * 1000:.0f} ms of robot time after the "
            f"last (more than {STATE_LATE_S * 1000:.0f} ms): the robot or the link stalled"
        )
        return replace(arm, errors=(*arm.errors, STATE_LATE))

    def _end_control(self, error: str) -> None:
        self._armed = False
        loop, self._loop = self._loop, None
        if loop is not None:  # no join: its thread may be stuck in libfranka for a while
            loop.finish(wait_s=0.0)
        self._control_error = error or "torque control ended"

    def _py_error(self) -> None:
        """An error panda-python's own control thread left (``raise_error``)."""
        try:
            self._panda.raise_error()
        except Exception as exc:
            self._control_error = self._control_error or str(exc)

    def _torques(self, tau: list[float], finished: bool) -> Any:
        torques = self._lib.Torques(tau)
        torques.motion_finished = finished
        return torques

    def _convert(self, state: Any) -> ArmState:
        robot_time = state.time.to_sec()
        stalled = self._last_time is not None and robot_time <= self._last_time
        self.elapsed = 0.0 if self._last_time is None else max(robot_time - self._last_time, 0.0)
        self._last_time = robot_time
        self._last_state = state
        self.robot_time = robot_time
        arm = self._arm_state(state)
        errors = arm.errors
        if stalled:
            errors = (*errors, CLOCK_STOPPED)
        if self._loop is None and self._control_error and not errors:
            errors = ("other_error",)  # libfranka ended our control; the robot says nothing
        return replace(arm, errors=errors) if errors != arm.errors else arm
