"""The console's answers to a full disk (``routes.errors``): a 503 with the reason from
any route, whether SQLite or a plain file met it; other failures stay server errors."""

import errno

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from haptwin.server.routes.errors import install_error_handlers
from haptwin.study.db import StorageError


@pytest.fixture(scope="module")
def client():
    app = FastAPI()
    install_error_handlers(app)

    @app.post("/db")
    def db_write() -> dict:
        raise StorageError("writing the study database x failed: database or disk is full")

    @app.post("/file")
    def file_write() -> dict:
        raise OSError(errno.ENOSPC, "No space left on device")

    @app.post("/denied")
    def denied() -> dict:
        raise OSError(errno.EACCES, "Permission denied")

    return TestClient(app, raise_server_exceptions=False)


def test_a_database_write_on_a_full_disk_is_a_503_with_why(client):
    r = client.post("/db")
    assert r.status_code == 503 and "database or disk is full" in r.json()["detail"]


def test_a_file_on_a_full_disk_is_a_503_with_why(client):
    r = client.post("/file")
    assert r.status_code == 503
    assert "disk is full" in r.json()["detail"] and "No space left" in r.json()["detail"]


def test_another_os_error_stays_a_server_error(client):
    assert client.post("/denied").status_code == 500
