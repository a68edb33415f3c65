"""Chaos (``pytest -m chaos``): the console, and separately the control process, SIGKILLed
at a random phase of a study trial (``HAPTWIN_CHAOS_SEED``, default 0, picks the phases;
the seed is printed). The trial ends aborted with every row recorded up to the kill, and
the participant's next trial runs after a restart.

In a module of their own: each case runs its own ``haptwin up``, and the other chaos
cases' in-process console (a module fixture there) would otherwise keep its control
loop and 3D scene running beside it, on a 2-core machine.
"""

from __future__ import annotations

import contextlib
import os
import signal

import numpy as np
import pytest

from tests.chaos.test_chaos import SEED, poll
from tests.server.console_proc import UpProcess
from tests.server.test_study_restart import check_after_restart, study_with_participant

pytestmark = [pytest.mark.chaos, pytest.mark.slow, pytest.mark.alone]


@pytest.mark.parametrize("victim", ["console", "control process"])
def test_chaos_a_kill_at_a_random_phase_of_a_study_trial_loses_nothing(tmp_path, victim):
    rng = np.random.default_rng([SEED, victim == "console"])
    rows = int(rng.choice([0, int(rng.integers(1200, 3000))]))  # 0: while armed
    print(f"chaos seed {SEED}: {victim} killed after {rows} recorded rows")
    up = UpProcess(tmp_path)
    try:
        participant = study_with_participant(up)
        trial = up.ok("POST", f"/api/participants/{participant}/next-trial", {"autopilot": True})
        if rows:
            up.wait(lambda: up.ok("GET", "/api/recorder")["synced_rows"] >= rows, "rows")
        control = up.ok("GET", "/api/health")["control"]["pid"]
        if victim == "console":
            up.stop(signal.SIGKILL)
        else:
            os.kill(control, signal.SIGKILL)
            up.wait(lambda: not up.ok("GET", "/api/health")["control"]["alive"], "control lost")
            ended = up.wait(
                lambda: (
                    (t := up.ok("GET", f"/api/study-trials/{trial['id']}"))["status"] == "aborted"
                    and t
                ),
                "the trial's end in the database",
            )
            assert "control process" in ended["reason"], ended
            up.stop(signal.SIGTERM)
    finally:
        up.close()

    def gone() -> bool:
        try:
            os.kill(control, 0)
        except ProcessLookupError:
            return True
        with contextlib.suppress(ChildProcessError, OSError):
            os.waitpid(control, os.WNOHANG)
        return False

    poll(gone, "the control process ends (through its ramp)", bound=60)
    again = UpProcess(tmp_path)
    try:
        reason = "console stopped" if victim == "console" else "control process"
        if rows:
            check_after_restart(again, trial["id"], participant, reason)
        else:  # killed while armed: aborted, and the participant's next trial runs
            record = again.ok("GET", f"/api/study-trials/{trial['id']}")
            assert record["status"] == "aborted" and reason in record["reason"], record
            nxt = again.ok("POST", f"/api/participants/{participant}/next-trial", {})
            assert nxt["status"] == "armed" and nxt["attempt"] == record["attempt"] + 1
            again.ok("POST", f"/api/study-trials/{nxt['id']}/abort", {"reason": "test over"})
    finally:
        again.close()
