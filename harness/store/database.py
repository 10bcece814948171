"""The results store: one SQLite file, written only by the driver, one commit per arrival.

Why SQLite: it is embedded (no server to start), survives a killed process (a commit is on
disk or it is not), and anyone can query it with ``sqlite3`` or pandas. The schema is
documented in ``docs/results.md``; :data:`SCHEMA_VERSION` changes whenever it does.

Design notes: docs/design-notes.md, `harness.store.database`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
import socket
import sqlite3
import urllib.parse
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness import paths
from harness.errors import HillbenchError
from harness.results import TargetResult, TrialResult
from harness.specs import TrialSpec, cell_label, options_label
from harness.store import drives as drive_store

#: 1: runs, run_trials, trials, targets (and, from the first closed-loop code on, drives and
#: drive_steps already); 2: drives and drive_steps always; 3: trials.run_length; 4: runs.pid,
#: runs.host and runs.heartbeat_at (whose driver is alive), and claims (which run is running
#: which trial)
SCHEMA_VERSION = 4
#: the oldest schema this code reads (and upgrades in place when it opens a file to write)
OLDEST_READABLE = 1
DEFAULT_DIR, DEFAULT_DB = paths.RESULTS_DIR, paths.RESULTS_DB
_SQLITE_MAGIC = b"SQLite format 3\x00"
_INT64 = 2**63 - 1
#: how long a run's claims hold without a heartbeat from its driver (it beats on every stored
#: trial and every few seconds while it waits); a run silent for longer is taken for dead
LEASE_S = 600.0
#: seconds to wait for another process's lock before saying the store is busy
BUSY_TIMEOUT_S = 30.0

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id            INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at        TEXT NOT NULL,
    finished_at       TEXT,
    status            TEXT NOT NULL,
    argv              TEXT NOT NULL,
    executor          TEXT,
    jobs              INTEGER,
    hillbench_version TEXT,
    versions          TEXT NOT NULL,
    recordings        TEXT,
    pid               INTEGER,
    host              TEXT,
    heartbeat_at      TEXT
);
CREATE TABLE IF NOT EXISTS run_trials (
    run_id   INTEGER NOT NULL REFERENCES runs(run_id),
    position INTEGER NOT NULL,
    suite    TEXT NOT NULL,
    scenario TEXT NOT NULL,
    cell     TEXT NOT NULL,
    identity TEXT NOT NULL,
    PRIMARY KEY (run_id, position)
);
CREATE INDEX IF NOT EXISTS run_trials_by_suite ON run_trials (suite, run_id);
CREATE TABLE IF NOT EXISTS claims (
    identity   TEXT PRIMARY KEY,
    run_id     INTEGER NOT NULL REFERENCES runs(run_id),
    claimed_at TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    identity         TEXT PRIMARY KEY,
    suite            TEXT NOT NULL,
    scenario         TEXT NOT NULL,
    cell             TEXT NOT NULL,
    cell_label       TEXT NOT NULL,
    config           TEXT NOT NULL,
    searcher         TEXT NOT NULL,
    searcher_options TEXT NOT NULL,
    searcher_label   TEXT NOT NULL,
    trial            INTEGER NOT NULL,
    suite_seed       INTEGER NOT NULL,
    seed             INTEGER NOT NULL,
    n_config         NOT NULL,  -- no type: an integer, or its decimal text past 64 bits
    budget           INTEGER NOT NULL,
    cycles           INTEGER NOT NULL,
    distinct_configs INTEGER NOT NULL,
    best_cost        REAL,
    wall_s           REAL NOT NULL,
    exhausted        INTEGER NOT NULL,
    status           TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    error            TEXT,
    instance         TEXT NOT NULL,
    trace            TEXT NOT NULL,
    attempts         INTEGER NOT NULL DEFAULT 1,
    run_id           INTEGER,
    finished_at      TEXT NOT NULL,
    run_length       TEXT NOT NULL DEFAULT 'simulated'  -- or 'exact' (computed: run_length.py)
);
CREATE INDEX IF NOT EXISTS trials_by_cell ON trials (suite, scenario, cell_label, searcher_label);
CREATE TABLE IF NOT EXISTS targets (
    identity TEXT NOT NULL,
    position INTEGER NOT NULL,
    label    TEXT NOT NULL,
    value    REAL,
    tol      REAL NOT NULL,
    cycles   INTEGER,
    K,              -- no type, like trials.n_config
    PRIMARY KEY (identity, label)
);
"""


#: columns a later schema added to a table an older file already has: (table, column, type)
_ADDED_COLUMNS = (
    # version 2 and older: every trial was simulated
    ("trials", "run_length", "TEXT NOT NULL DEFAULT 'simulated'"),
    ("runs", "pid", "INTEGER"),
    ("runs", "host", "TEXT"),
    ("runs", "heartbeat_at", "TEXT"),
)


class StoreError(HillbenchError):
    """The results database cannot be opened or written; the message names the file and the fix."""


@dataclass(frozen=True)
class PlanEntry:
    """One trial as a run's suite lists it: its names, and the identity its numbers are under."""

    suite: str
    scenario: str
    cell: dict[str, Any]
    identity: str


@dataclass
class StoredTrial:
    """One row of ``trials`` with its targets, as the statistics and the report read it."""

    identity: str
    result: TrialResult
    config: dict[str, Any]
    cell_label: str
    searcher_label: str
    suite_seed: int
    status: str
    attempts: int
    run_id: int | None
    finished_at: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _big(n: int | None):
    """SQLite integers are 64-bit; a larger n_config (or K) is stored as its decimal text."""
    if n is None:
        return None
    n = int(n)
    return n if -_INT64 <= n <= _INT64 else str(n)


def _unbig(v) -> int | None:
    return None if v is None else int(v)


def _real(x: float | None):
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def _unreal(x) -> float:
    return float("nan") if x is None else float(x)


def _dumps(obj: Any) -> str:
    from harness.specs import canonical

    return canonical(obj)


def _connect(path: Path, create: bool, busy_timeout: float) -> sqlite3.Connection:
    """A connection: read-write with ``create``, else read-only, so a store in a read-only
    folder (or on a read-only disk) still reads. There, SQLite cannot make the write-ahead
    log's index file: when no log is pending, the file is opened as immutable (it cannot
    change: nothing can write in that folder)."""
    if create:
        return sqlite3.connect(path, timeout=busy_timeout, isolation_level=None)
    uri = f"file:{urllib.parse.quote(str(path.resolve()))}?mode=ro"
    conn = sqlite3.connect(uri, uri=True, timeout=busy_timeout, isolation_level=None)
    try:
        conn.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
        return conn
    except sqlite3.OperationalError:
        wal = Path(f"{path}-wal")
        if os.access(path.parent, os.W_OK) or (wal.exists() and wal.stat().st_size > 0):
            return conn  # the real problem shows when it is used: reported there
        conn.close()
    return sqlite3.connect(uri + "&immutable=1", uri=True, isolation_level=None)


def _is_busy(err: BaseException) -> bool:
    text = str(err)
    return "database is locked" in text or "database is busy" in text or "SQLITE_BUSY" in text


def _busy_message(path: Path, waited: float) -> str:
    return (
        f"{path}: busy: another process held a lock on the results database for {waited:g} s "
        f"(a run writing to it?); it is not damaged: wait for that process, or pass --db PATH"
    )


def _driver_alive(pid: int | None, host: str | None, beat: str | None, started: str) -> bool:
    """Whether a ``running`` run's driver may still be running (see :meth:`ResultsStore._reap`)."""
    if pid is not None and host == socket.gethostname():
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return False
        except OSError:
            return True  # someone else's process: alive
        return True
    try:  # another host, or a hillbench before schema 3: alive while within its lease
        last = _dt.datetime.fromisoformat(beat or started)
        return (_dt.datetime.now(_dt.UTC) - last).total_seconds() <= LEASE_S
    except (TypeError, ValueError):
        return False


def _check_path(path: Path, create: bool, fresh: str) -> None:
    """Raise :class:`StoreError` for a path no store can open (a folder, a missing file without
    ``create``, an uncreatable folder, a file that is not SQLite); touch nothing."""
    if path.is_dir():
        raise StoreError(
            f"{path}: is a directory, not a results database; pass --db {path}/results.sqlite"
        )
    if not path.exists():
        if not create:
            raise StoreError(
                f"{path}: no results database here; run `hillbench run` first or pass --db PATH"
            )
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StoreError(
                f"{path}: cannot create the directory {path.parent}: {err.strerror}; "
                f"pass --db PATH in a writable directory"
            ) from err
    else:
        try:
            with path.open("rb") as fh:
                head = fh.read(len(_SQLITE_MAGIC))
        except OSError as err:
            raise StoreError(f"{path}: cannot read the results database: {err.strerror}") from err
        if head and head != _SQLITE_MAGIC:
            raise StoreError(
                f"{path}: not a SQLite database (another file, or damaged beyond its header); "
                f"it was left untouched: {fresh}"
            )


def _unusable(path: Path, err: sqlite3.DatabaseError, busy_timeout: float, fresh: str):
    """The :class:`StoreError` for a database that opened but could not be prepared."""
    text = str(err)
    if _is_busy(err):
        return StoreError(_busy_message(path, busy_timeout))
    if "readonly" in text or "unable to open" in text or "disk I/O" in text:
        return StoreError(
            f"{path}: cannot write the results database ({text}); "
            f"pass --db PATH in a writable directory"
        )
    return StoreError(
        f"{path}: the results database is damaged (sqlite: {text}); it was left untouched: "
        f"salvage it with `sqlite3 {path} .recover | sqlite3 recovered.sqlite`, or {fresh}"
    )


def _check_integrity(c: sqlite3.Connection) -> None:
    """Raise ``sqlite3.DatabaseError`` naming the first problem SQLite's quick check finds."""
    problems = [r[0] for r in c.execute("PRAGMA quick_check(20)")]
    if problems != ["ok"]:
        lines = [ln for p in problems for ln in str(p).splitlines() if "***" not in ln]
        more = f" and {len(lines) - 1} more problems" if len(lines) > 1 else ""
        raise sqlite3.DatabaseError(f"integrity check failed: {lines[0] if lines else '?'}{more}")


class ResultsStore:
    """The SQLite results database. Open with :meth:`open`; one instance per driver process."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self._conn = conn

    # -- opening ---------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        path: str | Path = DEFAULT_DB,
        *,
        create: bool = True,
        busy_timeout: float = BUSY_TIMEOUT_S,
    ) -> ResultsStore:
        """Open (and with ``create``, make) the database; raise :class:`StoreError` if unusable.

        Nothing is ever deleted or rewritten here: a file that is not a hillbench database is
        left exactly as it was, and the error says how to get going again. Without ``create``
        the file is opened read-only (``report``, ``export``), so a store in a read-only folder
        reads. With it, runs whose driver is gone are marked ``killed`` (:meth:`_reap`). A lock
        another process holds for longer than ``busy_timeout`` seconds is "busy", never
        "damaged".
        """
        path = Path(path)
        fresh = f"pass --db NEW_PATH to use another file, or move {path} aside"
        _check_path(path, create, fresh)
        try:
            conn = _connect(path, create, busy_timeout)
        except sqlite3.Error as err:
            raise StoreError(
                f"{path}: cannot open the results database: {err}; "
                f"pass --db PATH in a writable directory"
            ) from err
        store = cls(path, conn)
        store._busy_timeout = busy_timeout
        try:
            store._prepare(create)
        except sqlite3.DatabaseError as err:
            conn.close()
            raise _unusable(path, err, busy_timeout, fresh) from err
        return store

    def _prepare(self, create: bool) -> None:
        c = self._conn
        c.execute(f"PRAGMA busy_timeout = {int(self._busy_timeout * 1000)}")
        _check_integrity(c)
        tables = {r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables and "meta" not in tables:
            raise StoreError(
                f"{self.path}: a SQLite database, but not a hillbench results database "
                f"(tables: {', '.join(sorted(tables))}); it was left untouched: pass --db NEW_PATH"
            )
        version = self._schema_version(c, tables)
        if not tables and not create:
            raise StoreError(
                f"{self.path}: an empty file, not a results database yet; run "
                f"`hillbench run --db {self.path}` to fill it, or pass --db PATH"
            )
        if not create:
            return  # read as it is: an older file lacks only tables that would be empty
        self._create_or_upgrade(c, version)

    def _schema_version(self, c: sqlite3.Connection, tables: set[str]) -> int:
        """The file's schema version (this hillbench's for a new file); raise when this
        hillbench cannot read it."""
        version = SCHEMA_VERSION
        if "meta" in tables:
            row = c.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            version = int(row[0]) if row else 0
            if version > SCHEMA_VERSION:
                raise StoreError(
                    f"{self.path}: results schema version {version} is newer than this hillbench "
                    f"reads ({SCHEMA_VERSION}); upgrade hillbench (pip install -U hillbench, or "
                    f"the checkout that wrote it), or pass --db NEW_PATH"
                )
            if version < OLDEST_READABLE:
                raise StoreError(
                    f"{self.path}: results schema version {version}, this hillbench reads "
                    f"versions {OLDEST_READABLE} to {SCHEMA_VERSION}; use the hillbench that "
                    f"wrote it, or pass --db NEW_PATH"
                )
        return version

    def _create_or_upgrade(self, c: sqlite3.Connection, version: int) -> None:
        """Create the tables a file of ``version`` lacks, in one transaction, and reap."""
        # WAL keeps readers (hillbench report) working while a run writes; a killed process
        # loses at most the transaction it was in.
        c.execute("PRAGMA journal_mode = WAL")
        c.execute("PRAGMA synchronous = NORMAL")
        c.execute("BEGIN IMMEDIATE")
        try:
            for statement in _SCHEMA.split(";"):  # executescript would commit half-way
                if statement.strip():
                    c.execute(statement)
            drive_store.create(c)
            for table, column, kind in _ADDED_COLUMNS:  # an older file's tables, extended
                have = {r[1] for r in c.execute(f"PRAGMA table_info({table})")}
                if column not in have:
                    c.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
            c.execute(
                "INSERT OR IGNORE INTO meta (key, value) "
                "VALUES ('schema_version', ?), ('created_at', ?)",
                (str(SCHEMA_VERSION), _now()),
            )
            if version < SCHEMA_VERSION:
                # An older file, upgraded in place: every version only added tables (created
                # above, empty) or columns that are nullable or have a default, so its rows
                # read as before. Older
                # hillbench refuses it after.
                c.execute(
                    "UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),)
                )
                c.execute(
                    "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                    (f"upgraded_from_{version}", _now()),
                )
            self._reap(c)
            c.execute("COMMIT")
        except BaseException:
            if c.in_transaction:
                c.execute("ROLLBACK")
            raise

    @staticmethod
    def _reap(c: sqlite3.Connection) -> None:
        """Mark ``killed`` every run still ``running`` whose driver is gone, and free its claims.

        Gone: on this host, no process with its pid; on another host (a shared folder), no
        heartbeat for :data:`LEASE_S`. A run of a hillbench older than schema 3 has no pid: it
        is taken for dead once it started longer than the lease ago.
        """
        rows = c.execute(
            "SELECT run_id, pid, host, heartbeat_at, started_at FROM runs WHERE status = 'running'"
        ).fetchall()
        dead = [run_id for run_id, *rest in rows if not _driver_alive(*rest)]
        for run_id in dead:
            c.execute(
                "UPDATE runs SET status = 'killed', finished_at = ? WHERE run_id = ?",
                (_now(), run_id),
            )
            c.execute("DELETE FROM claims WHERE run_id = ?", (run_id,))

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _write(self, fn, *args):
        """Run ``fn`` in one transaction; a failing disk becomes a StoreError naming the file."""
        c = self._conn
        try:
            c.execute("BEGIN IMMEDIATE")
            try:
                out = fn(c, *args)
                c.execute("COMMIT")
            except BaseException:
                if c.in_transaction:
                    c.execute("ROLLBACK")
                raise
        except sqlite3.Error as err:
            if _is_busy(err):
                raise StoreError(_busy_message(self.path, self._busy_timeout)) from err
            raise StoreError(
                f"{self.path}: cannot write the results database: {err}; the trials committed so "
                f"far are kept: fix the cause (disk space, permissions) and rerun to resume"
            ) from err
        return out

    # -- runs ------------------------------------------------------------------------------

    def begin_run(
        self,
        argv: Sequence[str],
        executor: str,
        jobs: int,
        versions: dict[str, str],
        recordings: str | None,
        hillbench_version: str,
    ) -> int:
        def go(c):
            now = _now()
            cur = c.execute(
                "INSERT INTO runs (started_at, status, argv, executor, jobs, hillbench_version, "
                "versions, recordings, pid, host, heartbeat_at) "
                "VALUES (?, 'running', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    now,
                    json.dumps(list(argv)),
                    executor,
                    jobs,
                    hillbench_version,
                    _dumps(versions),
                    recordings,
                    os.getpid(),
                    socket.gethostname(),
                    now,
                ),
            )
            return int(cur.lastrowid)

        return self._write(go)

    def plan(self, run_id: int, entries: Iterable[PlanEntry]) -> None:
        """Record which trials the run's suites list, in suite order, with their names.

        Names live here, not in the identity: two scenarios may hold the very same cell (the
        paper's three sweeps share their centre point), which is then run and stored once and
        listed under both names.
        """
        rows = [
            # the cell in the scenario's key order (not canonical): its label reads as the
            # scenario, the progress and the recording paths write it
            (run_id, pos, e.suite, e.scenario, json.dumps(e.cell, default=str), e.identity)
            for pos, e in enumerate(entries)
        ]
        self._write(
            lambda c: c.executemany("INSERT INTO run_trials VALUES (?, ?, ?, ?, ?, ?)", rows)
        )

    def end_run(self, run_id: int, status: str) -> None:
        def go(c):
            c.execute(
                "UPDATE runs SET finished_at = ?, status = ? WHERE run_id = ?",
                (_now(), status, run_id),
            )
            c.execute("DELETE FROM claims WHERE run_id = ?", (run_id,))

        self._write(go)

    def heartbeat(self, run_id: int) -> None:
        """Say the run's driver is alive (its claims hold for :data:`LEASE_S` more)."""
        self._write(
            lambda c: c.execute(
                "UPDATE runs SET heartbeat_at = ? WHERE run_id = ?", (_now(), run_id)
            )
        )

    def claim(self, run_id: int, identities: Iterable[str]) -> dict[str, int]:
        """Claim the trials ``identities`` for run ``run_id``, in one transaction, so that two
        runs sharing the store never compute a trial twice.

        Returns the identities another live run has claimed (identity -> its run id): this run
        leaves them to it. Claims of a run whose driver is gone are taken over (that run is
        marked ``killed``); a run's claims end with it (:meth:`end_run`).
        """
        ids = list(identities)

        def go(c):
            self._reap(c)
            taken: dict[str, int] = {}
            for i in range(0, len(ids), 500):
                chunk = ids[i : i + 500]
                q = (
                    "SELECT identity, run_id FROM claims WHERE run_id != ? AND identity IN "
                    f"({','.join('?' * len(chunk))})"
                )
                taken.update(c.execute(q, (run_id, *chunk)).fetchall())
            now = _now()
            c.executemany(
                "INSERT OR REPLACE INTO claims (identity, run_id, claimed_at) VALUES (?, ?, ?)",
                [(i, run_id, now) for i in ids if i not in taken],
            )
            return taken

        return self._write(go)

    def runs(self) -> list[dict[str, Any]]:
        cur = self._conn.execute("SELECT * FROM runs ORDER BY run_id")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, row, strict=True)) for row in cur]

    # -- trials ----------------------------------------------------------------------------

    def finished(self, identities: Iterable[str]) -> set[str]:
        """The identities among ``identities`` stored with status ``ok`` (not to be rerun)."""
        return self._status_in(identities, "ok")

    def failed(self, identities: Iterable[str]) -> set[str]:
        return self._status_in(identities, "failed")

    def _status_in(self, identities: Iterable[str], status: str) -> set[str]:
        ids = list(identities)
        out: set[str] = set()
        for i in range(0, len(ids), 500):
            chunk = ids[i : i + 500]
            marks = ",".join("?" * len(chunk))
            q = f"SELECT identity FROM trials WHERE status = ? AND identity IN ({marks})"
            out.update(r[0] for r in self._conn.execute(q, (status, *chunk)))
        return out

    def put(
        self, items: Iterable[tuple[str, TrialSpec, TrialResult]], run_id: int | None = None
    ) -> int:
        """Store finished trials in one transaction; a rerun trial replaces its old row."""
        items = list(items)

        def go(c):
            for identity, spec, result in items:
                self._put_one(c, identity, spec, result, run_id)
            if run_id is not None:  # its driver is alive
                c.execute("UPDATE runs SET heartbeat_at = ? WHERE run_id = ?", (_now(), run_id))
            return len(items)

        return self._write(go)

    @staticmethod
    def _put_one(c, identity: str, spec: TrialSpec, r: TrialResult, run_id: int | None) -> None:
        row = c.execute("SELECT attempts FROM trials WHERE identity = ?", (identity,)).fetchone()
        attempts = 1 + (row[0] if row else 0)
        c.execute("DELETE FROM targets WHERE identity = ?", (identity,))
        config = {
            **spec.cell.describe(),
            "evaluation": spec.cell.evaluation,
            "table_limit": spec.cell.table_limit,
        }
        if spec.cell.run_length != "simulate":
            config["run_length"] = spec.cell.run_length
            config["exact_above"] = spec.cell.exact_above
        c.execute(
            "INSERT OR REPLACE INTO trials VALUES "
            "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                identity,
                r.suite,
                r.scenario,
                _dumps(r.cell),
                cell_label(r.cell),
                _dumps(config),
                r.searcher,
                _dumps(r.searcher_options),
                options_label(r.searcher, r.searcher_options),
                r.trial,
                spec.suite_seed,
                _big(r.seed),
                _big(r.n_config),
                r.budget,
                r.cycles,
                r.distinct,
                _real(r.best_cost),
                float(r.wall_s),
                int(bool(r.exhausted)),
                "failed" if r.error else "ok",
                r.error,
                _dumps(r.instance),
                _dumps([[int(a), float(b)] for a, b in r.trace]),
                attempts,
                run_id,
                _now(),
                r.run_length,
            ),
        )
        c.executemany(
            "INSERT INTO targets VALUES (?, ?, ?, ?, ?, ?, ?)",
            [
                (identity, pos, t.label, _real(t.value), float(t.tol), t.cycles, _big(t.K))
                for pos, t in enumerate(r.targets.values())
            ],
        )
        drive_store.put(c, identity, r.drive)

    def load(
        self,
        identities: Sequence[str] | None = None,
        suites: Sequence[str] | None = None,
    ) -> list[StoredTrial]:
        """Stored trials: these identities in this order, or all (of ``suites``) as inserted."""
        if identities is not None:
            found: dict[str, StoredTrial] = {}
            ids = list(identities)
            for i in range(0, len(ids), 500):
                chunk = ids[i : i + 500]
                where = f"identity IN ({','.join('?' * len(chunk))})"
                for t in self._select(where, chunk):
                    found[t.identity] = t
            return [found[i] for i in ids if i in found]
        if suites:
            return self._select(f"suite IN ({','.join('?' * len(suites))})", list(suites))
        return self._select("1", [])

    def _select(self, where: str, params: list) -> list[StoredTrial]:
        c = self._conn
        cur = c.execute(f"SELECT * FROM trials WHERE {where} ORDER BY rowid", params)
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, row, strict=True)) for row in cur]
        if not rows:
            return []
        targets: dict[str, list[TargetResult]] = {r["identity"]: [] for r in rows}
        ids = list(targets)
        for i in range(0, len(ids), 500):
            chunk = ids[i : i + 500]
            q = (
                f"SELECT identity, label, value, tol, cycles, K FROM targets WHERE identity IN "
                f"({','.join('?' * len(chunk))}) ORDER BY identity, position"
            )
            for ident, label, value, tol, cycles, k in c.execute(q, chunk):
                targets[ident].append(TargetResult(label, _unreal(value), tol, cycles, _unbig(k)))
        drives = drive_store.load(c, ids)
        out = []
        for r in rows:
            result = TrialResult(
                suite=r["suite"],
                scenario=r["scenario"],
                cell=json.loads(r["cell"]),
                searcher=r["searcher"],
                searcher_options=json.loads(r["searcher_options"]),
                trial=r["trial"],
                seed=int(r["seed"]),
                n_config=int(r["n_config"]),
                budget=r["budget"],
                instance=json.loads(r["instance"]),
                targets={t.label: t for t in targets[r["identity"]]},
                best_cost=_unreal(r["best_cost"]),
                cycles=r["cycles"],
                distinct=r["distinct_configs"],
                wall_s=r["wall_s"],
                exhausted=bool(r["exhausted"]),
                trace=[(int(a), float(b)) for a, b in json.loads(r["trace"])],
                error=r["error"],
                drive=drives.get(r["identity"]),
                run_length=r.get("run_length", "simulated"),  # a version 2 file read as it is
            )
            out.append(
                StoredTrial(
                    identity=r["identity"],
                    result=result,
                    config=json.loads(r["config"]),
                    # an unswept cell is "default" (stores before the label was one were "-")
                    cell_label=r["cell_label"] if result.cell else cell_label({}),
                    searcher_label=r["searcher_label"],
                    suite_seed=r["suite_seed"],
                    status=r["status"],
                    attempts=r["attempts"],
                    run_id=r["run_id"],
                    finished_at=r["finished_at"],
                )
            )
        return out

    def latest_runs(self, suites: Sequence[str] | None = None) -> dict[str, int]:
        """For each suite, the most recent run that listed it (what report and export show).

        Older trials of an edited scenario stay in the database (``export --all`` lists them)
        but would mix two versions of a cell in one table, so a report takes the latest plan.
        """
        rows = self._conn.execute(
            "SELECT suite, MAX(run_id) FROM run_trials GROUP BY suite ORDER BY MIN(run_id)"
        ).fetchall()
        return {suite: run_id for suite, run_id in rows if not suites or suite in suites}

    def load_plan(self, run_id: int, suite: str) -> list[StoredTrial]:
        """The trials a run listed for a suite, in suite order, named as that run named them.

        Trials not (yet) stored, e.g. after a kill, are left out.
        """
        entries = self._conn.execute(
            "SELECT scenario, cell, identity FROM run_trials WHERE run_id = ? AND suite = ? "
            "ORDER BY position",
            (run_id, suite),
        ).fetchall()
        stored = {t.identity: t for t in self.load([e[2] for e in entries])}
        out = []
        for scenario, cell, identity in entries:
            t = stored.get(identity)
            if t is None:
                continue
            cell_d = json.loads(cell)
            result = dataclasses.replace(
                t.result,
                suite=suite,
                scenario=scenario,
                cell=cell_d,
                targets=dict(t.result.targets),
            )
            out.append(dataclasses.replace(t, result=result, cell_label=cell_label(cell_d)))
        return out

    def has_latest(self, suites: Sequence[str] | None = None) -> bool:
        """Whether any suite's latest plan has a stored trial: :meth:`load_latest` would not
        be empty (asked in SQL, without loading a trial)."""
        q = (
            "SELECT EXISTS(SELECT 1 FROM run_trials r JOIN trials t ON t.identity = r.identity "
            "WHERE r.run_id = ? AND r.suite = ?)"
        )
        return any(
            self._conn.execute(q, (run_id, suite)).fetchone()[0]
            for suite, run_id in self.latest_runs(suites).items()
        )

    def plan_state(self, suites: Sequence[str] | None = None) -> list[tuple]:
        """Each suite's latest plan as rows of names, identity and the stored state (status,
        attempts, when): what a report shows, without loading a trial (its cache key)."""
        q = (
            "SELECT r.suite, r.scenario, r.cell, r.identity, t.status, t.attempts, t.finished_at "
            "FROM run_trials r LEFT JOIN trials t ON t.identity = r.identity "
            "WHERE r.run_id = ? AND r.suite = ? ORDER BY r.position"
        )
        out: list[tuple] = []
        for suite, run_id in self.latest_runs(suites).items():
            out.extend(self._conn.execute(q, (run_id, suite)).fetchall())
        return out

    def load_latest(self, suites: Sequence[str] | None = None) -> list[StoredTrial]:
        """Every suite's latest plan, suite after suite."""
        out = []
        for suite, run_id in self.latest_runs(suites).items():
            out.extend(self.load_plan(run_id, suite))
        return out

    def stored_by(self, run_id: int) -> int:
        """Trials (finished or failed) whose stored row was written by run ``run_id``."""
        q = "SELECT COUNT(*) FROM trials WHERE run_id = ?"
        return self._conn.execute(q, (run_id,)).fetchone()[0]

    def count(self) -> dict[str, int]:
        rows = self._conn.execute("SELECT status, COUNT(*) FROM trials GROUP BY status").fetchall()
        return {status: n for status, n in rows}
