"""A trial's files have a state of their own (pending → ready | failed), apart from the
trial's status; older study databases take it from the files they name."""

import json
import sqlite3

import pytest

from haptwin.study.db import MIGRATIONS, SCHEMA_VERSION, Database
from haptwin.study.lifecycle import files_status_after
from haptwin.study.service import StudyService


@pytest.fixture
def service(tmp_path):
    db = Database(tmp_path)
    yield StudyService(db)
    db.close()


@pytest.fixture
def trial(service):
    study = service.create_study("files", trials_per_condition=1)
    person = service.add_participant(study["id"], "P01")
    return service.next_trial(person["id"])


@pytest.mark.parametrize(
    "old, new, after",
    [
        ("", "pending", "pending"),
        ("pending", "ready", "ready"),
        ("pending", "failed", "failed"),
        ("failed", "ready", "ready"),  # finalised again once the disk had room
        ("ready", "pending", "ready"),  # a late report of the end takes nothing back
        ("failed", "pending", "failed"),
    ],
)
def test_the_files_state_moves_forward_only(old, new, after):
    assert files_status_after(old, new) == after


def test_an_unknown_files_state_is_refused():
    with pytest.raises(ValueError):
        files_status_after("pending", "done")


def test_running_is_recorded_only_from_armed_and_the_end_keeps_the_files_pending(service, trial):
    assert service.mark_running(trial["id"])["status"] == "pending"  # not armed: as it was
    service.transition(trial["id"], "armed", files={"folder": "/d"})
    assert service.mark_running(trial["id"])["status"] == "running"
    assert service.mark_running(trial["id"])["status"] == "running"  # a second report
    ended = service.finish(
        trial["id"],
        "completed",
        "completed",
        ran=True,
        files={"stream": "/d/log.arrows"},
        files_status="pending",
    )
    assert (ended["status"], ended["files_status"], ended["measures"]) == (
        "completed",
        "pending",
        None,
    )
    assert ended["files"] == {"folder": "/d", "stream": "/d/log.arrows"}
    ready = service.set_files(trial["id"], {"parquet": "/d/log.parquet"}, {"x": 1}, "ready")
    assert (ready["status"], ready["files_status"], ready["measures"]) == (
        "completed",
        "ready",
        {"x": 1},
    )
    assert ready["files"] == {"folder": "/d", "parquet": "/d/log.parquet"}
    late = service.set_files(trial["id"], {"folder": "/d"}, None, "pending")
    assert late["files_status"] == "ready" and late["measures"] == {"x": 1}
    assert [e["to_status"] for e in service.events(trial["id"])] == [
        "armed",
        "running",
        "completed",
    ]


def test_a_database_from_before_the_files_state_opens_and_takes_it_from_its_files(tmp_path):
    path = tmp_path / "old.sqlite"
    conn = sqlite3.connect(path)
    for script in MIGRATIONS[:2]:
        conn.executescript(script)
    conn.execute(
        "INSERT INTO studies (id, name, created_at, seed, trials_per_condition, conditions) "
        "VALUES (1, 'old', 0, 0, 1, '[\"none\"]')"
    )
    conn.execute(
        "INSERT INTO participants (id, study_id, code, design_row, condition_order, "
        "created_at) VALUES (1, 1, 'P01', 0, '[\"none\"]', 0)"
    )
    rows = [
        (1, "completed", {"folder": "/a", "parquet": "/a/log.parquet"}),
        (2, "aborted", {"folder": "/b", "stream": "/b/log.arrows"}),
        (3, "aborted", None),
        (4, "armed", {"folder": "/d"}),
    ]
    for trial_id, status, files in rows:
        conn.execute(
            "INSERT INTO trials (id, study_id, participant_id, position, condition, "
            "repetition, attempt, status, files) VALUES (?, 1, 1, 0, 'none', 1, ?, ?, ?)",
            (trial_id, trial_id, status, json.dumps(files) if files else None),
        )
    conn.execute("PRAGMA user_version = 2")
    conn.commit()
    conn.close()
    db = Database(path)
    assert db.version == SCHEMA_VERSION == 3
    service = StudyService(db)
    states = {t["id"]: t["files_status"] for t in service.trials(1)}
    assert states == {1: "ready", 2: "failed", 3: "", 4: ""}
    assert service.trial(1)["files"] == {"folder": "/a", "parquet": "/a/log.parquet"}
    db.close()
