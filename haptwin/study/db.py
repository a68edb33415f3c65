"""The study database: one SQLite file, its schema and migrations.

``PRAGMA user_version`` holds the schema version. Opening a file applies the
migrations it has not seen, in order, inside one transaction; a file written by a
newer haptwin (a higher version) is refused rather than guessed at, before anything in
it is changed (not even its journal mode). JSON columns hold
lists and dicts (condition orders, measures, file paths).
"""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

from haptwin.errors import HaptwinError
from haptwin.study.disk_probe import has_room

#: Each entry takes the schema from version ``i`` to ``i + 1``.
MIGRATIONS: tuple[str, ...] = (
    """
    CREATE TABLE studies (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE,
        created_at REAL NOT NULL,
        seed INTEGER NOT NULL,
        trials_per_condition INTEGER NOT NULL,
        conditions TEXT NOT NULL,
        simulated INTEGER NOT NULL DEFAULT 0,
        notes TEXT NOT NULL DEFAULT ''
    );
    CREATE TABLE participants (
        id INTEGER PRIMARY KEY,
        study_id INTEGER NOT NULL REFERENCES studies(id),
        code TEXT NOT NULL,
        age INTEGER,
        gender TEXT,
        handedness TEXT,
        design_row INTEGER NOT NULL,
        condition_order TEXT NOT NULL,
        simulated_seed INTEGER,
        created_at REAL NOT NULL,
        UNIQUE (study_id, code)
    );
    CREATE TABLE trials (
        id INTEGER PRIMARY KEY,
        study_id INTEGER NOT NULL REFERENCES studies(id),
        participant_id INTEGER NOT NULL REFERENCES participants(id),
        position INTEGER NOT NULL,
        condition TEXT NOT NULL,
        repetition INTEGER NOT NULL,
        attempt INTEGER NOT NULL DEFAULT 1,
        status TEXT NOT NULL,
        reason TEXT NOT NULL DEFAULT '',
        control_trial_id INTEGER,
        started_at REAL,
        ended_at REAL,
        measures TEXT,
        files TEXT,
        UNIQUE (participant_id, condition, repetition, attempt)
    );
    CREATE TABLE trial_events (
        id INTEGER PRIMARY KEY,
        trial_id INTEGER NOT NULL REFERENCES trials(id),
        at REAL NOT NULL,
        from_status TEXT NOT NULL,
        to_status TEXT NOT NULL,
        reason TEXT NOT NULL DEFAULT ''
    );
    CREATE TABLE tlx (
        id INTEGER PRIMARY KEY,
        participant_id INTEGER NOT NULL REFERENCES participants(id),
        condition TEXT NOT NULL,
        mental REAL NOT NULL,
        physical REAL NOT NULL,
        temporal REAL NOT NULL,
        performance REAL NOT NULL,
        effort REAL NOT NULL,
        frustration REAL NOT NULL,
        raw REAL NOT NULL,
        simulated INTEGER NOT NULL DEFAULT 0,
        created_at REAL NOT NULL,
        UNIQUE (participant_id, condition)
    );
    CREATE INDEX trials_by_participant ON trials (participant_id, position);
    """,
    # One sequence numbers every recorded trial, study trials and the console's own, so
    # that the number a trial has is the same in this database, its recording and its
    # telemetry (the control process arms it under this number), and no two collide.
    # Existing study trials keep their ids.
    """
    CREATE TABLE trial_numbers (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        kind TEXT NOT NULL,
        created_at REAL NOT NULL
    );
    INSERT INTO trial_numbers (id, kind, created_at) SELECT id, 'study', 0 FROM trials;
    """,
    # A trial's files have a state of their own (``lifecycle.FilesStatus``): its end is
    # recorded when the control process ends it, and its stream is finalised to Parquet
    # after that ("pending" → "ready" | "failed"). Ended trials of older files take it
    # from the files they name; a trial without files has "".
    """
    ALTER TABLE trials ADD COLUMN files_status TEXT NOT NULL DEFAULT '';
    UPDATE trials SET files_status = CASE
        WHEN json_extract(files, '$.parquet') IS NOT NULL THEN 'ready'
        WHEN json_extract(files, '$.stream') IS NOT NULL THEN 'failed'
        ELSE '' END
    WHERE files IS NOT NULL AND status IN ('completed', 'aborted');
    """,
)
SCHEMA_VERSION = len(MIGRATIONS)
#: The database file's name inside a study or data folder.
DB_NAME = "haptwin-study.sqlite"
#: How long [ms] a write waits for another connection's lock (``haptwin study`` reading
#: while the console writes) before it fails with "database is locked".
BUSY_TIMEOUT_MS = 5000


class StudyDatabaseError(HaptwinError):
    """The study database is missing, unreadable or from a newer haptwin."""


class StorageError(StudyDatabaseError):
    """A read or write of the study database failed (a full disk, an I/O error)."""


def resolve(path: Path) -> Path:
    """A database file path from a file or a folder that holds ``DB_NAME``."""
    path = Path(path)
    return path / DB_NAME if path.is_dir() or path.suffix == "" else path


class Database:
    """A thread-safe connection (the recorder's thread writes too) to one study file."""

    def __init__(self, path: Path, create: bool = True) -> None:
        self.path = resolve(path)
        if not self.path.exists() and not create:
            raise StudyDatabaseError(f"no study database at {self.path}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.conn = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self.conn.row_factory = sqlite3.Row
            self.lock = threading.RLock()
            #: The last failed write ("" once a later write succeeded): ``/api/health``.
            self.error = ""
            self._refuse_newer()  # before anything is changed in the file
            self.conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
            self.conn.execute("PRAGMA foreign_keys = ON")
            self.conn.execute("PRAGMA journal_mode = WAL")
            self._migrate()
        except sqlite3.DatabaseError as exc:
            raise StudyDatabaseError(f"{self.path} is not a study database: {exc}") from exc

    @property
    def version(self) -> int:
        return int(self.conn.execute("PRAGMA user_version").fetchone()[0])

    def _refuse_newer(self) -> None:
        """``StudyDatabaseError`` for a file from a newer haptwin; reads only."""
        version = self.version
        if version > SCHEMA_VERSION:
            self.conn.close()
            raise StudyDatabaseError(
                f"{self.path} has schema version {version}; this haptwin reads up to "
                f"{SCHEMA_VERSION}: update haptwin"
            )

    def _migrate(self) -> None:
        version = self.version
        with self.lock:
            for i in range(version, SCHEMA_VERSION):
                self.conn.execute("BEGIN IMMEDIATE")
                try:
                    for statement in _statements(MIGRATIONS[i]):
                        self.conn.execute(statement)
                    self.conn.execute(f"PRAGMA user_version = {i + 1}")
                    self.conn.execute("COMMIT")
                except BaseException:
                    self.rollback()
                    raise

    def execute(self, sql: str, params: tuple | dict = ()) -> sqlite3.Cursor:
        """Run one statement; a failure of the file (full disk, I/O error, locked) is a
        ``StorageError`` and is kept in ``error`` until a later write succeeds."""
        with self.lock:
            try:
                cur = self.conn.execute(sql, params)
            except sqlite3.IntegrityError:
                raise
            except sqlite3.DatabaseError as exc:
                self.error = f"writing the study database {self.path} failed: {exc}"
                raise StorageError(self.error) from exc
            if self.error and not sql.lstrip().upper().startswith(("SELECT", "BEGIN")):
                self.error = ""
            return cur

    def writable(self) -> bool:
        """Whether the last failed write (``error``) no longer stands: when the database's
        folder takes a probe write (``disk_probe.has_room``), ``error`` is cleared (a full
        disk had room made; the next write succeeds)."""
        if not self.error:
            return True
        if not has_room(self.path.parent):
            return False
        with self.lock:
            self.error = ""
        return True

    def query(self, sql: str, params: tuple | dict = ()) -> list[dict]:
        with self.lock:
            try:
                return [dict(r) for r in self.conn.execute(sql, params).fetchall()]
            except sqlite3.DatabaseError as exc:
                raise StorageError(f"reading the study database {self.path} failed: {exc}") from exc

    def rollback(self) -> None:
        """Roll back the open transaction, if SQLite has not done so already."""
        with self.lock:
            try:
                self.conn.execute("ROLLBACK")
            except sqlite3.DatabaseError:
                pass

    def close(self) -> None:
        with self.lock:
            self.conn.close()


def _statements(script: str) -> list[str]:
    return [s.strip() for s in script.split(";") if s.strip()]
