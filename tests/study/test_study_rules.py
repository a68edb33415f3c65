"""Issue 15's smaller study rules: the seed's range, TLX once per finished block, a newer
file left untouched, failed writes reported, a report without participants, trials.csv
that a spreadsheet cannot run, a stop reason that must contain text."""

import csv
import sqlite3

import pytest
from pydantic import ValidationError

from haptwin.control.ipc import commands as cmd
from haptwin.errors import ConfigError
from haptwin.server import schemas as s
from haptwin.server.study_desk import StudyDesk
from haptwin.study import tlx
from haptwin.study.analysis.report import spreadsheet_safe, write_report
from haptwin.study.db import SCHEMA_VERSION, Database, StorageError, StudyDatabaseError
from haptwin.study.recording.finalize import FinishedTrial
from haptwin.study.service import MAX_SEED, StudyService

SCORES = dict.fromkeys(tlx.KEYS, 50)


@pytest.fixture
def service(tmp_path):
    db = Database(tmp_path)
    yield StudyService(db)
    db.close()


def test_a_seed_beyond_64_bits_is_refused_with_a_message_not_a_500(service):
    assert service.create_study("largest", seed=MAX_SEED)["seed"] == 2**63 - 1
    with pytest.raises(ConfigError, match="2⁶³"):
        service.create_study("too large", seed=2**63)
    with pytest.raises(ValidationError):
        s.StudyIn(name="too large", seed=2**63)
    assert [x["name"] for x in service.studies()] == ["largest"]


def run_block(service, person, status="completed"):
    block = person["condition_order"][0]
    for _ in range(2):
        t = service.next_trial(person["id"])
        assert t["condition"] == block
        service.transition(t["id"], "armed")
        service.finish(t["id"], status, status if status == "completed" else "stopped", ran=True)
    return block


def test_tlx_is_refused_before_its_block_is_done_and_never_overwritten(service):
    study = service.create_study("tlx", trials_per_condition=2)
    p = service.add_participant(study["id"], "P01")
    block = p["condition_order"][0]
    with pytest.raises(ConfigError, match="not done yet"):
        service.submit_tlx(p["id"], block, SCORES)
    assert service.tlx_responses(study["id"]) == []
    run_block(service, p)
    first = service.submit_tlx(p["id"], block, {**SCORES, "effort": 80})
    with pytest.raises(ConfigError, match="stored already"):
        service.submit_tlx(p["id"], block, {**SCORES, "effort": 10})
    (kept,) = service.tlx_responses(study["id"])
    assert kept["effort"] == 80 == first["effort"]


def test_a_newer_database_is_refused_before_anything_in_it_changes(tmp_path):
    newer = tmp_path / "newer.sqlite"
    conn = sqlite3.connect(newer)
    conn.execute("CREATE TABLE t (x)")
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    before = newer.read_bytes()
    with pytest.raises(StudyDatabaseError, match="update haptwin"):
        Database(newer)
    assert newer.read_bytes() == before  # still the rollback journal: not switched to WAL
    assert not (tmp_path / "newer.sqlite-wal").exists()
    conn = sqlite3.connect(newer)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    conn.close()


class FullDisk:
    """A connection whose writes fail as SQLite's do on a full disk."""

    def __init__(self, conn):
        self.conn = conn

    def execute(self, sql, params=()):
        if not sql.lstrip().upper().startswith(("SELECT", "PRAGMA")):
            raise sqlite3.OperationalError("database or disk is full")
        return self.conn.execute(sql, params)

    def close(self):
        self.conn.close()


def finished_trial(study_trial_id, tmp_path, reason="stopped by the experimenter"):
    return FinishedTrial(
        trial_id=1,
        status="aborted",
        reason=reason,
        folder=tmp_path,
        rows=0,
        lost=0,
        started_at=0.0,
        ended_at=1.0,
        annotation={"study_trial_id": study_trial_id},
    )


def test_an_end_that_cannot_be_written_is_reported_kept_and_written_later(service, tmp_path):
    study = service.create_study("disk")
    p = service.add_participant(study["id"], "P01")
    t = service.next_trial(p["id"])
    service.transition(t["id"], "armed")
    desk = StudyDesk(service, tmp_path / "reports")
    real = service.db.conn
    service.db.conn = FullDisk(real)
    desk.on_finished(finished_trial(t["id"], tmp_path))  # nothing raised, nothing lost
    assert "database or disk is full" in desk.storage_error
    assert "database or disk is full" in service.db.error
    assert len(desk.unrecorded) == 1
    service.db.conn = real  # room again
    desk.flush()
    assert (desk.storage_error, service.db.error, desk.unrecorded) == ("", "", [])
    after = service.trial(t["id"])
    assert (after["status"], after["reason"]) == ("aborted", "stopped by the experimenter")


def test_a_database_write_that_fails_is_a_storage_error_not_swallowed(service):
    service.db.conn = FullDisk(service.db.conn)
    with pytest.raises(StorageError, match="disk is full"):
        service.create_study("never")


def test_a_stop_reason_must_contain_text(service, tmp_path):
    for model in (s.StopIn, s.AbortIn):
        with pytest.raises(ValidationError):
            model(reason="   ")
        assert model(reason=" ok ").reason == " ok "
    with pytest.raises(ConfigError, match="needs a reason"):
        cmd.StopTrial("  \t")
    # An end whose reason is blank anyway still reaches the database.
    study = service.create_study("blank")
    p = service.add_participant(study["id"], "P01")
    t = service.next_trial(p["id"])
    service.transition(t["id"], "armed")
    desk = StudyDesk(service, tmp_path / "reports")
    desk.on_finished(finished_trial(t["id"], tmp_path, reason="   "))
    assert desk.unrecorded == [] and desk.storage_error == ""
    assert (service.trial(t["id"])["status"], service.trial(t["id"])["reason"]) == (
        "aborted",
        "aborted",
    )


def test_the_report_of_a_study_without_participants_is_written(service, tmp_path):
    study = service.create_study("empty")
    result = write_report(service, study["id"], tmp_path / "report")
    assert result["participants"] == 0 and result["completed_trials"] == 0
    assert (tmp_path / "report" / "report.html").is_file()


def test_a_reason_that_looks_like_a_formula_is_text_in_trials_csv(service, tmp_path):
    study = service.create_study("csv", trials_per_condition=1)
    p = service.add_participant(study["id"], "P01")
    t = service.next_trial(p["id"])
    evil = '=HYPERLINK("http://example.invalid","x")'
    service.transition(t["id"], "aborted", evil)
    write_report(service, study["id"], tmp_path / "report")
    with open(tmp_path / "report" / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    reasons = [r["reason"] for r in rows if r["reason"]]
    assert reasons == ["'" + evil]
    for start in "=+-@":
        assert spreadsheet_safe_cell(start + "1") == "'" + start + "1"
    assert spreadsheet_safe_cell("stopped") == "stopped"


def spreadsheet_safe_cell(value):
    import pandas as pd

    return spreadsheet_safe(pd.DataFrame({"c": [value]}))["c"][0]
