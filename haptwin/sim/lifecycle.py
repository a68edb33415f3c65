"""The simulated twin's arm lifecycle: the align phase before coupling engages.

A real pair starts connect → neutral → align → coupled (``control.arm_loop``). The
simulated arms are connected from the start, and the simulation places them at the
neutral pose itself (at start-up and at each trial's start: ``TwinWorld.reset``) instead
of moving them there. What it does run is the lab's align phase, with the lab's own walk
(``control.align.AlignWalk``), path check (``control.path_check``) and start-up gains
(``StartupConfig``): after every reset and every trial's start the master holds still
(joint PD on the pose it had when the phase began) and the operator's hands are off it;
the slave holds while the path of its walk is checked against the table, the blocks,
the obstacles and its joint limits (a refused path latches ``startup``, with the
check's reason), and then its reference walks toward the master's joint angles at no
more than ``align_speed``. The simulated operator needs no word that its hands are off,
so the walk starts without the console's confirmation. Coupling engages once
the two agree within ``align_tolerance``. An explicit reset does not move the arms: they
align from wherever they stand, as a real pair does after an e-stop. When the path
check refuses the walk from there (``walk_refusal``: after a trial the peg sits in the
finish hole, and any walk sideways meets its wall), the lab's experimenter would guide
the arms apart by hand; the simulation's reset places both arms at the neutral pose
instead, so the pair is never stuck. A walk refused later latches ``startup`` and the
next reset does the same.

Both arms' torques pass through their side's safety stage (limits, rate limits, the
damped stop of a latched fault), as the coupled torques do. The master's hold passes
the master's cap first (``MasterSide.cap``: 40 N at the handle, 20/5 N·m per joint), as
a real master's does in every phase: a hand on the handle meets no more than that.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from haptwin.control.align import AlignStatus, AlignWalk
from haptwin.control.arm_state import ArmState
from haptwin.control.ipc.lab_link import Phase
from haptwin.control.lab_config import StartupConfig
from haptwin.control.limits import JointLimits
from haptwin.control.path_check import CHECKS_PER_TICK, Keepout, PathCheck, align_walk
from haptwin.control.safety import JOINT_MARGIN, Fault
from haptwin.control.startup import hold_torque


@dataclass(frozen=True)
class PreparedAlign:
    """An align phase built for given poses (``SimLifecycle.prepare``), not yet entered."""

    q_master: np.ndarray
    q_slave: np.ndarray
    check: PathCheck
    walk: AlignWalk


class SimLifecycle:
    """Phase of the simulated pair (``Phase.ALIGN`` or ``Phase.COUPLED``) and the align walk.

    Args:
        slave_model: the slave's model (end effector at the peg tip), for the path check.
        layout: the task layout the walk keeps clear of.
        slave_kp, slave_kd: the slave's joint PD gains of the walk (§IV-A), (7,).
        startup: the lab's start-up settings (align speed, tolerance, timeout, hold gains,
            clearance).
    """

    def __init__(
        self,
        slave_model,
        layout,
        slave_kp: np.ndarray,
        slave_kd: np.ndarray,
        startup: StartupConfig | None = None,
    ) -> None:
        self.startup = startup or StartupConfig()
        self.slave_model = slave_model
        self.limits = JointLimits.of("panda")
        self.set_layout(layout)
        self.slave_kp = np.asarray(slave_kp, dtype=float)
        self.slave_kd = np.asarray(slave_kd, dtype=float)
        self._hold_kp = np.asarray(self.startup.hold_kp, dtype=float)
        self._hold_kd = np.asarray(self.startup.hold_kd, dtype=float)
        self.phase = Phase.ALIGN
        self.walk: AlignWalk | None = None
        self.check: PathCheck | None = None
        self._hold_q = np.zeros(7)
        #: Why the align phase failed, empty while all is well.
        self.reason = ""
        #: The factor the master cap scaled the master's hold by at the last step.
        self.cap_scale = 1.0

    def set_layout(self, layout) -> None:
        """What later walks keep clear of (a walk under way keeps its checked path)."""
        self.keepout = Keepout.of(layout, self.startup.clearance)

    def walk_check(self, q_master: np.ndarray, q_slave: np.ndarray) -> PathCheck:
        """The path check of the walk from ``q_slave`` to ``q_master``, not yet run: a
        reset advances it a few samples at a time (``SimSession.rebuild_steps``)."""
        path = align_walk(q_slave, q_master)
        what = "align walk to the master's pose"
        return PathCheck(self.slave_model, self.keepout, path, self.limits, JOINT_MARGIN, what)

    def walk_refusal(self, q_master: np.ndarray, q_slave: np.ndarray) -> str:
        """Why the path check refuses the walk from ``q_slave`` to ``q_master`` (the whole
        path at once); empty if it passes."""
        return self.walk_check(q_master, q_slave).run()

    @property
    def refused(self) -> bool:
        """True when the path check refused the current walk (``startup`` is latched)."""
        return self.check is not None and bool(self.check.reason)

    @property
    def coupled(self) -> bool:
        return self.phase is Phase.COUPLED

    def begin(self, master: ArmState, slave: ArmState) -> None:
        """Enter ALIGN from the arms' present states: the master holds where it stands."""
        self.begin_prepared(self.prepare(master.q, slave.q))

    def prepare(self, q_master: np.ndarray, q_slave: np.ndarray) -> PreparedAlign:
        """The align phase from ``q_slave`` to ``q_master``, built but not entered: a
        trial's start builds it for the neutral pose a tick before it places the arms
        there (``SimSession.rebuild_steps``), so that its last step stays short."""
        s = self.startup
        path = align_walk(q_slave, q_master)
        what = "align walk to the master's pose"
        check = PathCheck(self.slave_model, self.keepout, path, self.limits, JOINT_MARGIN, what)
        walk = AlignWalk(
            q_slave,
            q_master,
            s.align_speed,
            s.align_tolerance,
            self.slave_kp,
            self.slave_kd,
            s.phase_timeout_s,
        )
        return PreparedAlign(
            np.array(q_master, dtype=float), np.array(q_slave, dtype=float), check, walk
        )

    def begin_prepared(self, prepared: PreparedAlign) -> None:
        """Enter ALIGN as ``prepared`` (``prepare``) describes it."""
        self.phase = Phase.ALIGN
        self.reason = ""
        self._hold_q = prepared.q_master.copy()
        self._slave_hold_q = prepared.q_slave.copy()
        self.check = prepared.check
        self.walk = prepared.walk

    def engage(self) -> None:
        """Couple now, without the walk: for analyses that start both arms in a state
        of their choosing (``sim.margins``), never for an operator."""
        self.phase = Phase.COUPLED
        self.walk = self.check = None

    def step(
        self,
        master: ArmState,
        slave: ArmState,
        master_safety,
        slave_safety,
        dt: float,
        master_cap: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, float]] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One ALIGN tick: the commands [N·m], (7,) each, after each side's safety stage;
        ``master_cap(q, tau)`` (``MasterSide.cap``) bounds the master's hold.

        Moves to ``Phase.COUPLED`` once the walk has arrived (the next tick couples);
        a failed walk latches ``startup`` on the slave, and only a reset aligns again.
        """
        assert self.walk is not None, "begin() first"
        stopped = bool(master_safety.faults or slave_safety.faults)
        tau_m = hold_torque(
            master.q, master.dq, self._hold_q, np.zeros(7), self._hold_kp, self._hold_kd
        )
        if master_cap is not None:
            tau_m, self.cap_scale = master_cap(master.q, tau_m)
        check = self.check
        if check is not None and not check.passed:  # the slave holds while it is checked
            tau_s = hold_torque(
                slave.q, slave.dq, self._slave_hold_q, np.zeros(7), self._hold_kp, self._hold_kd
            )
            if not stopped and not check.reason:
                check.advance(CHECKS_PER_TICK)
                if check.reason:
                    self._fail(
                        slave_safety,
                        f"{check.reason}; reset again to place both arms at the neutral pose",
                    )
        else:
            tau_s = self.walk.step(slave.q, slave.dq, master.q, dt, stopped)
            if self.walk.status is AlignStatus.FAILED and not stopped:
                self._fail(slave_safety, self.walk.reason)
            elif self.walk.status is AlignStatus.ALIGNED:
                self.phase = Phase.COUPLED
        return (
            master_safety.apply(tau_m, master.dq, 0.0, master.tau_J_d),
            slave_safety.apply(tau_s, slave.dq, 0.0, slave.tau_J_d),
        )

    def _fail(self, slave_safety, reason: str) -> None:
        self.reason = reason
        slave_safety.latch(Fault.STARTUP)
