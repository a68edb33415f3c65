"""A console stand-in for the SIGKILL test: a control process, a recorder, a trial.

Prints ``<control pid> <stream path> <synced rows> <finalising worker pid>`` once the
recorder has synced a few chunks, then keeps recording until it is killed.
"""

import sys
import time
from pathlib import Path

from haptwin.control.ipc import commands as cmd
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.study.recording import finalize_worker
from haptwin.study.recording.recorder import TrialRecorder

if __name__ == "__main__":
    out = Path(sys.argv[1])
    supervisor = ControlSupervisor(ProcessConfig(live=False, realtime_priority=False))
    supervisor.start()
    recorder = TrialRecorder(supervisor, out).start()
    supervisor.send(cmd.StartTrial(participant_seed=0, autopilot=True))
    while recorder.status["synced_rows"] < 3000:
        time.sleep(0.01)
    status = recorder.status
    stream = Path(status["folder"]) / "log.arrows"
    while finalize_worker.worker_pid() is None:
        time.sleep(0.01)
    worker = finalize_worker.worker_pid()
    print(supervisor.process.pid, stream, status["synced_rows"], worker, flush=True)
    time.sleep(600)
