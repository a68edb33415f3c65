"""libfranka's robot-paced control callback, driven by the arm process's read/write tick.

libfranka 0.9.2 (the Panda's) has no ``readOnce``/``writeOnce``: torque control is
``Robot.control(callback)``, which calls ``callback(state, duration)`` once per robot
state and sends what it returns. ``CallbackLoop`` runs that call in a thread of its own
and turns each callback into one tick of the arm process: the callback hands the state
over (``next_state``) and waits for that tick's torque (``send``), so the robot's clock
paces the tick as ``readOnce`` does on the FR3, and nothing is sent that the tick did
not compute.

If the tick does not answer within ``timeout_s`` (the process stalled), the callback
raises: libfranka cancels the motion and the robot stops, instead of the last torque
being sent again and again. ``finish`` ends control with ``motion_finished = True`` and
the last torque sent, as libfranka asks (no command object dropped mid-motion).
Errors (a reflex, a broken link, the timeout) end ``control()`` with an exception,
whose words ``error`` keeps.

panda-python's ``Robot.control`` binding keeps the GIL while libfranka waits for the
robot, so only one Python thread runs at a time: the callback waits on a condition
(releasing the GIL) while the tick computes, and the tick waits while libfranka does.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

#: Longest wait [s] of the callback for the tick's torque: 10 robot ticks, half of the
#: 20 missed commands after which the robot stops on its own.
TIMEOUT_S = 0.010


class TickTimeout(RuntimeError):
    """The arm process did not answer a robot state in time (raised in the callback)."""


class CallbackLoop:
    """One run of ``control(callback)``, handing each state to the tick and back.

    Args:
        control: starts torque control with a callback and blocks until it ends
            (e.g. ``lambda cb: robot.control(cb, limit_rate=False, cutoff_frequency=1000)``).
        make_torques: builds the library's ``Torques`` from a list of 7 torques [N·m] and
            the ``motion_finished`` flag.
        timeout_s: longest wait [s] of the callback for the tick's torque.
    """

    def __init__(
        self,
        control: Callable[[Callable[[Any, Any], Any]], None],
        make_torques: Callable[[list[float], bool], Any],
        timeout_s: float = TIMEOUT_S,
    ) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        self._control = control
        self._make = make_torques
        self.timeout_s = timeout_s
        self._cond = threading.Condition()
        self._state: Any = None
        self._tau: list[float] | None = None
        self._last_tau = [0.0] * 7
        self._finish = False
        self._running = False
        #: Why control ended, empty while it runs or when it was finished by us.
        self.error = ""
        #: Robot states handed to the tick.
        self.states = 0
        #: Torques the callback took from ``send`` and returned to libfranka.
        self.answered = 0
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """True while libfranka's control runs."""
        return self._running

    def start(self) -> None:
        """Start ``control`` in its thread (the first callback follows within ~1 ms)."""
        self._running = True
        self._thread = threading.Thread(target=self._run, name="libfranka-control", daemon=True)
        self._thread.start()

    def next_state(self, wait_s: float) -> Any:
        """The robot's next state, or ``None`` once control has ended (``error`` says why)
        or no state came within ``wait_s`` [s]."""
        with self._cond:
            self._cond.wait_for(lambda: self._state is not None or not self._running, wait_s)
            state, self._state = self._state, None
            if state is None and self._running and not self.error:
                self.error = f"no state from the robot for {wait_s * 1000:.0f} ms"
            return state

    def send(self, tau: np.ndarray) -> None:
        """This tick's torque [N·m], (7,): the waiting callback returns it to libfranka.

        Returns once the callback has taken it (or control ended, or ``timeout_s``
        passed), waiting with the GIL released: the torque leaves for the robot before
        the tick's post-write work (telemetry, the record, the trial) takes the GIL,
        which would otherwise hold the callback thread back by up to the interpreter's
        switch interval (5 ms)."""
        with self._cond:
            answered = self.answered
            self._tau = [float(t) for t in tau]
            self._cond.notify_all()
            self._cond.wait_for(
                lambda: self.answered > answered or not self._running or self._finish,
                self.timeout_s,
            )

    def finish(self, wait_s: float = 1.0) -> None:
        """End control: the next callback returns the last torque with ``motion_finished``."""
        with self._cond:
            self._finish = True
            self._cond.notify_all()
        if (
            wait_s > 0
            and self._thread is not None
            and self._thread is not threading.current_thread()
        ):
            self._thread.join(wait_s)

    # -- the control thread --------------------------------------------------------------

    def _run(self) -> None:
        error = ""
        try:
            self._control(self._callback)
            if not self._finish:
                error = "torque control ended without haptwin finishing it"
        except Exception as exc:  # a reflex, a broken link, TickTimeout: all end control
            error = str(exc) or type(exc).__name__
        with self._cond:
            self._running = False
            if error and not self.error:
                self.error = error
            self._cond.notify_all()

    def _callback(self, state: Any, duration: Any) -> Any:
        with self._cond:
            if self._finish:
                return self._make(self._last_tau, True)
            self._state = state
            self._tau = None
            self.states += 1
            self._cond.notify_all()
            answered = self._cond.wait_for(
                lambda: self._tau is not None or self._finish, self.timeout_s
            )
            if self._tau is not None:
                self._last_tau = self._tau
                self._tau = None
                self.answered += 1
                torques = self._make(self._last_tau, self._finish)
                self._cond.notify_all()  # send() returns: the torque is on its way
                return torques
            if not answered:
                self._state = None
                raise TickTimeout(
                    f"haptwin sent no torque within {self.timeout_s * 1000:.0f} ms of a state"
                )
            return self._make(self._last_tau, self._finish)
