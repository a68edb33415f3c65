"""The soak and fault suite (``pytest -m chaos``): faults during a study trial, each case
ending with nothing lost (every row up to the fault in the trial's Parquet, no tick
missing, the trial's end in the database) and the arms stopped (the damped stop latched,
the slave at rest), and the next trial running after a reset or a restart.

Here: a 2 s link outage mid-trial; 50 stream clients for 30 s, then the e-stop. In
``test_chaos_kills.py``: random kills of the console and of the control process at random
phases of a study trial. Elsewhere in the suite, marked ``chaos`` too: a full disk
mid-trial, then freed (``tests/server/test_study_restart.py``); a replayed link stream
(``tests/control/test_link_session.py``, ``test_net_peer.py``); an arm process killed on
franky-sim (``tests/fci/test_fci_master_lost.py``).
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from haptwin.control.arm.stop_ramp import REST_SPEED
from haptwin.control.config import SafetyConfig
from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import FAULT_BITS, TrialState, field, unbits
from haptwin.runtime.process import ProcessConfig
from haptwin.runtime.supervisor import ControlSupervisor
from haptwin.server.app import create_app
from haptwin.server.routes.stream import FULL
from haptwin.study.trial_log import read_log

pytestmark = [pytest.mark.chaos, pytest.mark.slow, pytest.mark.alone]

TOKEN = "chaos-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
#: Wall-time bound [s] for anything to happen (a loaded machine is slow, not stuck).
BOUND_S = 300.0
DAMPING = np.asarray(SafetyConfig().stop_damping)
SEED = int(os.environ.get("HAPTWIN_CHAOS_SEED", "0"))


def poll(predicate, what: str, bound: float = BOUND_S, every: float = 0.05):
    deadline = time.monotonic() + bound
    while not (value := predicate()):
        assert time.monotonic() < deadline, f"{what} within {bound} s"
        time.sleep(every)
    return value


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data = tmp_path_factory.mktemp("chaos-data")
    supervisor = ControlSupervisor(ProcessConfig(overrun="report"))
    supervisor.start(timeout=300)
    app = create_app(supervisor, TOKEN, data_dir=data)
    with TestClient(app) as c:
        yield c
    app.state.console.close()
    supervisor.stop()


def _supervisor(client) -> ControlSupervisor:
    return client.app.state.console.supervisor


def _study_trial(client, trial_id: int) -> dict:
    r = client.get(f"/api/study-trials/{trial_id}", headers=AUTH)
    assert r.status_code == 200, r.text
    return r.json()


def _next_running_trial(client, name: str, rows: int = 500) -> dict:
    """A participant's next study trial (autopilot), once it runs and ``rows`` rows of it
    are recorded."""
    assert client.post("/api/reset", headers=AUTH).status_code == 200
    study = client.post("/api/studies", headers=AUTH, json={"name": name})
    assert study.status_code == 201, study.text
    person = client.post(
        f"/api/studies/{study.json()['id']}/participants", headers=AUTH, json={"code": "C1"}
    )
    assert person.status_code == 201, person.text
    r = client.post(
        f"/api/participants/{person.json()['id']}/next-trial",
        headers=AUTH,
        json={"autopilot": True},
    )
    assert r.status_code == 201, r.text
    trial = r.json()
    poll(lambda: _study_trial(client, trial["id"])["status"] == "running", "the trial runs")
    synced = client.get("/api/recorder", headers=AUTH).json()["synced_rows"]
    poll(
        lambda: client.get("/api/recorder", headers=AUTH).json()["synced_rows"] >= synced + rows,
        f"{rows} rows of the running trial recorded",
    )
    return trial


def _ended_with_every_row(client, trial_id: int, reason: str, may_complete=False) -> dict:
    """The study trial ended aborted with ``reason`` (or completed, if ``may_complete``)
    in the database, its files ready, its Parquet every tick from armed to its end;
    the database's record."""
    ended = poll(
        lambda: (t := _study_trial(client, trial_id))["files_status"] in ("ready", "failed") and t,
        "the trial's end and its files",
    )
    assert ended["files_status"] == "ready", ended
    if not (may_complete and ended["status"] == "completed"):
        assert ended["status"] == "aborted" and reason in ended["reason"], ended
    columns, _ = read_log(Path(ended["files"]["parquet"]))
    np.testing.assert_array_equal(np.diff(columns["tick"]), 1)  # no row lost
    states = columns["trial_state"]
    last = TrialState.COMPLETED if ended["status"] == "completed" else TrialState.ABORTED
    assert states[0] == TrialState.ARMED and states[-1] == last
    assert (states == TrialState.RUNNING).sum() > 300
    return ended


def _arms_stopped(client, fault: str) -> None:
    """Both arms hold the latched damped stop (−D·q̇, ``fault`` among what latched) and
    the slave, which no hand holds, has come to rest."""
    supervisor = _supervisor(client)
    assert fault in supervisor.latched(), supervisor.latched()

    def at_rest() -> bool:
        row = supervisor.reader().latest()
        return float(np.max(np.abs(field(row, "dq_s")))) < REST_SPEED

    poll(at_rest, "the slave at rest", bound=30)
    row = supervisor.reader().latest()
    for own in ("m", "s"):
        assert fault in unbits(field(row, f"faults_{own}"), FAULT_BITS)
        damped = -DAMPING * field(row, f"dq_{own}")
        assert np.max(np.abs(field(row, f"tau_cmd_{own}") - damped)) < 0.05, own


def test_chaos_a_2_s_link_outage_mid_trial_stops_the_arms_and_keeps_every_row(client):
    trial = _next_running_trial(client, "outage")
    _supervisor(client).send(cmd.LinkOutage(2.0))
    _ended_with_every_row(client, trial["id"], "stale_packet")
    time.sleep(2.5)  # the link delivers again: the stop stays latched
    _arms_stopped(client, "stale_packet")
    # a reset couples the arms again and the next trial runs
    _next_running_trial(client, "after the outage", rows=200)
    client.post("/api/trials/current/stop", headers=AUTH, json={"reason": "test over"})


def test_chaos_50_stream_clients_for_30_s_then_the_estop_stops_the_arms_and_keeps_every_row(
    client,
):
    trial = _next_running_trial(client, "stream load")
    refused = 0
    with contextlib.ExitStack() as stack:
        for _ in range(50):
            try:  # a refusal may come with the handshake or as the first message
                ws = stack.enter_context(client.websocket_connect(f"/api/stream?token={TOKEN}"))
                ws.receive_json()
            except WebSocketDisconnect as exc:
                assert exc.code == FULL, exc
                refused += 1
        assert refused == 50 - 16  # the cap (16 by default), each refused as full
        time.sleep(30.0)  # 16 clients served, none reading: the trial runs on
        r = client.post("/api/estop", headers=AUTH)
        assert r.status_code == 200, r.text
    # the 30 s may have seen the trial through: then it completed, with every row
    _ended_with_every_row(client, trial["id"], "e-stop", may_complete=True)
    _arms_stopped(client, "estop")
    assert client.post("/api/reset", headers=AUTH).status_code == 200
