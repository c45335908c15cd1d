"""A pasture's monitoring state: one SQLite database per pasture (`<monitor.folder>/<pasture>/
state.sqlite`), with a lock that keeps a second run on the same pasture out.

Why SQLite: every step of a monitoring run commits what it did in one transaction (a flight's
record and its map; a flight's nowcast days and its mark as assimilated), so a run killed at
any point leaves the state as it was after the last commit, and the next run carries on from
there; it is one file any tool opens, it needs no server, and Python ships it. Maps are stored
as .npy bytes (float32) in BLOB columns. Nothing here holds a wall-clock time: the same flights
give the same state (`digest`), however many runs and restarts it took.

Tables: `meta` (the pasture's georeference, set by its first flight), `flights` (every file
seen, by content hash: ingested with its heightmap, or quarantined with the reason),
`nowcast` (one map per day up to the last flight), `forecasts` and `plans` (per run date),
`publications` (the MLflow run of each run date).
"""

from __future__ import annotations

import datetime
import fcntl
import hashlib
import io
import json
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.params import Params
from pasture.days import calendar_days
from pasture.errors import InputError
from pasture.monitoring.nowcast import Nowcast

def ordinal_calendar_days(days: np.ndarray) -> np.ndarray:
    """`calendar_days` of proleptic ordinals (`datetime.date.toordinal`), the day numbers the
    state keeps."""
    return calendar_days(pd.to_datetime([datetime.date.fromordinal(int(d)) for d in days]))


SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS flights (
    sha256 TEXT PRIMARY KEY, file TEXT NOT NULL, flight_date TEXT, status TEXT NOT NULL,
    reason TEXT, statistic TEXT, quality TEXT, heightmap BLOB, assimilated INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS nowcast (
    day INTEGER PRIMARY KEY, mean BLOB NOT NULL, std BLOB NOT NULL, source TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS forecasts (
    as_of TEXT PRIMARY KEY, dates TEXT NOT NULL, mean BLOB NOT NULL, std BLOB NOT NULL,
    model TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS plans (as_of TEXT PRIMARY KEY, summary TEXT NOT NULL,
                                  picks TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS publications (as_of TEXT PRIMARY KEY, run_id TEXT NOT NULL);
"""
TABLES = ("meta", "flights", "nowcast", "forecasts", "plans")   # the state (`digest`)


class PastureBusy(InputError):
    """Another run holds the pasture's lock."""


def to_blob(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array, np.float32), allow_pickle=False)
    return buffer.getvalue()


def from_blob(blob: bytes) -> np.ndarray:
    return np.load(io.BytesIO(blob), allow_pickle=False).astype(np.float64)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def pasture_folder(params: Params, root: Path, pasture: str) -> Path:
    """The folder of `pasture`'s state and files under the project `root`."""
    if not pasture or any(ch in pasture for ch in "/\\") or pasture.startswith("."):
        raise InputError("--pasture", f"{pasture!r} is not a folder name for a pasture")
    return root / params.monitor.folder / pasture


@dataclass(frozen=True)
class FlightRecord:
    sha256: str
    file: str
    flight_date: str | None
    status: str                     # ingested | quarantined
    reason: str | None


class MonitorStore:
    """The state of one pasture folder; open it with `MonitorStore.open` (takes the lock)."""

    def __init__(self, folder: Path, connection: sqlite3.Connection) -> None:
        self.folder = folder
        self.db = connection

    @classmethod
    @contextmanager
    def open(cls, folder: Path) -> Iterator[MonitorStore]:
        """The pasture's state, locked for this process until the block ends (the kernel
        drops the lock when a killed process dies). A second run is refused, not queued."""
        folder.mkdir(parents=True, exist_ok=True)
        lock_path = folder / ".lock"
        with lock_path.open("a+") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.seek(0)
                holder = lock.read().strip() or "another process"
                raise PastureBusy(str(folder), f"another monitoring run ({holder}) holds this "
                                  "pasture; runs of one pasture go one at a time") from None
            lock.seek(0)
            lock.truncate()
            lock.write(f"pid {os.getpid()}")
            lock.flush()
            connection = sqlite3.connect(folder / catalog.MONITOR_STATE, isolation_level=None,
                                         check_same_thread=False)   # tasks may run elsewhere
            try:
                connection.execute("PRAGMA journal_mode=WAL")
                connection.execute("PRAGMA synchronous=FULL")
                connection.executescript(SCHEMA)
                yield cls(folder, connection)
            finally:
                connection.close()
                fcntl.flock(lock, fcntl.LOCK_UN)

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """Everything in the block is committed together or not at all."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    # --- meta ---------------------------------------------------------------------------------
    def get_meta(self, key: str) -> object | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    # --- flights ------------------------------------------------------------------------------
    def flight(self, sha256: str) -> FlightRecord | None:
        row = self.db.execute("SELECT sha256, file, flight_date, status, reason FROM flights "
                              "WHERE sha256 = ?", (sha256,)).fetchone()
        return None if row is None else FlightRecord(*row)

    def record_flight(self, record: FlightRecord, heightmap: np.ndarray | None = None,
                      statistic: str | None = None, quality: dict | None = None,
                      meta: dict[str, object] | None = None) -> None:
        """A flight's record (and map), with `meta` keys set only where not yet set."""
        with self.transaction() as db:
            db.execute("INSERT INTO flights VALUES (?, ?, ?, ?, ?, ?, ?, ?, 0)",
                       (record.sha256, record.file, record.flight_date, record.status,
                        record.reason, statistic,
                        None if quality is None else json.dumps(quality, sort_keys=True),
                        None if heightmap is None else to_blob(heightmap)))
            for key, value in (meta or {}).items():
                db.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)",
                           (key, json.dumps(value, sort_keys=True)))

    def flights(self) -> pd.DataFrame:
        return pd.read_sql_query("SELECT sha256, file, flight_date, status, reason, statistic, "
                                 "assimilated FROM flights ORDER BY flight_date, file", self.db)

    def last_flight_date(self) -> str | None:
        row = self.db.execute("SELECT MAX(flight_date) FROM flights WHERE status = 'ingested'"
                              ).fetchone()
        return row[0]

    def unassimilated(self) -> list[tuple[str, str, np.ndarray]]:
        """(sha256, date, heightmap) of ingested flights not yet in the nowcast, in order."""
        rows = self.db.execute("SELECT sha256, flight_date, heightmap FROM flights WHERE "
                               "status = 'ingested' AND assimilated = 0 "
                               "ORDER BY flight_date, file").fetchall()
        return [(sha, date, from_blob(blob)) for sha, date, blob in rows]

    # --- nowcast ------------------------------------------------------------------------------
    def nowcast(self) -> Nowcast | None:
        rows = self.db.execute("SELECT day, mean, std FROM nowcast ORDER BY day").fetchall()
        if not rows:
            return None
        return Nowcast(rows[0][0], np.stack([from_blob(r[1]) for r in rows]),
                       np.stack([from_blob(r[2]) for r in rows]))

    def assimilated(self, sha256: str, first_day: int, mean: np.ndarray, std: np.ndarray,
                    sources: list[str]) -> None:
        """The nowcast days a flight gives (from `first_day` on) and the flight's mark."""
        with self.transaction() as db:
            for offset, (m, s, source) in enumerate(zip(mean, std, sources, strict=True)):
                db.execute("INSERT OR REPLACE INTO nowcast VALUES (?, ?, ?, ?)",
                           (first_day + offset, to_blob(m), to_blob(s), source))
            db.execute("UPDATE flights SET assimilated = 1 WHERE sha256 = ?", (sha256,))

    # --- forecasts, plans, publications -------------------------------------------------------
    def save_forecast(self, as_of: str, dates: list[str], mean: np.ndarray, std: np.ndarray,
                      model: dict[str, str]) -> None:
        with self.transaction() as db:
            db.execute("INSERT OR REPLACE INTO forecasts VALUES (?, ?, ?, ?, ?)",
                       (as_of, json.dumps(dates), to_blob(mean), to_blob(std),
                        json.dumps(model, sort_keys=True)))

    def forecast(self, as_of: str) -> tuple[list[str], np.ndarray, np.ndarray, dict] | None:
        row = self.db.execute("SELECT dates, mean, std, model FROM forecasts WHERE as_of = ?",
                              (as_of,)).fetchone()
        if row is None:
            return None
        return json.loads(row[0]), from_blob(row[1]), from_blob(row[2]), json.loads(row[3])

    def save_plan(self, as_of: str, summary: dict[str, object], picks: pd.DataFrame) -> None:
        with self.transaction() as db:
            db.execute("INSERT OR REPLACE INTO plans VALUES (?, ?, ?)",
                       (as_of, json.dumps(summary, sort_keys=True),
                        picks.to_json(orient="records", double_precision=10)))

    def plan(self, as_of: str) -> tuple[dict[str, object], pd.DataFrame] | None:
        row = self.db.execute("SELECT summary, picks FROM plans WHERE as_of = ?",
                              (as_of,)).fetchone()
        if row is None:
            return None
        return json.loads(row[0]), pd.DataFrame(json.loads(row[1]))

    def publication(self, as_of: str) -> str | None:
        row = self.db.execute("SELECT run_id FROM publications WHERE as_of = ?",
                              (as_of,)).fetchone()
        return None if row is None else row[0]

    def published(self, as_of: str, run_id: str) -> None:
        with self.transaction() as db:
            db.execute("INSERT OR REPLACE INTO publications VALUES (?, ?)", (as_of, run_id))

    def digest(self) -> str:
        """A hash of the state's content, every table in key order (equal states, equal
        digests)."""
        digest = hashlib.sha256()
        for table in TABLES:
            for row in self.db.execute(f"SELECT * FROM {table} ORDER BY 1"):
                digest.update(repr(row).encode())
        return digest.hexdigest()
