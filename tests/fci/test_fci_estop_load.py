"""The console's e-stop on two FR3s (franky-sim) with the telemetry stream full: the lab
link's e-stop count latches both arms, and the press answers once both records show it
(``pytest -m fci``)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from haptwin.control.ipc.layout import FAULT_BITS, field, unbits
from haptwin.control.lab_config import StartupConfig
from haptwin.runtime.config_file import STREAM_CLIENTS
from haptwin.runtime.lab_supervisor import LabSupervisor
from haptwin.server.app import create_app
from tests.fci.lab_steps import couple, franky_lab
from tests.fci.test_fci import FRANKY_SIM_LOST_S, NEUTRAL_Q, franky_sim_process
from tests.server.stream_load import first_message_from, latched, rows_past, stream_clients

pytestmark = pytest.mark.fci

TOKEN = "fci-estop-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def lab(robot):
    config = franky_lab(
        "127.0.0.1",
        "127.0.0.2",
        startup=StartupConfig(neutral_q=NEUTRAL_Q, lost_command_s=FRANKY_SIM_LOST_S),
    )
    supervisor = LabSupervisor(franky_sim_process(), config)
    supervisor.start()
    yield supervisor
    supervisor.stop()


def test_estop_under_stream_load_latches_both_real_arms(lab):
    assert couple(lab, 60), lab.status()["arms"]
    with TestClient(create_app(lab, TOKEN)) as client:
        with stream_clients(client, TOKEN, STREAM_CLIENTS) as sockets:
            reader = lab.reader()
            assert not any(latched(reader.latest()))
            response = client.post("/api/estop", headers=AUTH)
            assert response.status_code == 200, response.text
            data = response.json()["data"]
            # both records showed the latch, and both processes run
            assert (data["not_shown"], data["gone"]) == ([], []), lab.status()["arms"]
            rows = rows_past(reader, data["tick"] + 10)
            ticks = field(rows, "tick").astype(int)
            master = [
                "estop" in unbits(f, FAULT_BITS)
                for f in field(rows, "faults_m")[ticks >= data["tick"]]
            ]
            assert master and all(master)  # the master's rows from the tick it names
            assert latched(rows[-1]) == [True]  # and both arms in the newest
            for ws in sockets:
                message = first_message_from(ws, data["tick"])
                assert "estop" in message["faults"]["master"]
            assert client.post("/api/reset", headers=AUTH).status_code == 200
    assert couple(lab, 60), lab.status()["arms"]
    assert latched(lab.reader().latest()) == [False]  # only the reset lifted it
