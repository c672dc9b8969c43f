"""Durable batch results: one SQLite row per run, written as each run finishes.

The database is a plain SQLite file (stdlib :mod:`sqlite3`) in WAL mode with
``synchronous=FULL``: every run is stored in its own transaction, so a coordinator that
is killed loses at most the runs still in flight, never a stored row, and readers
(``hrm-opt report``, a notebook) can open it while a batch is writing.

Tables
------
``meta``
    ``key``/``value`` text pairs: ``schema_version`` (:data:`SCHEMA_VERSION`),
    ``created_at``, ``created_by``.
``runs``
    One row per run, keyed by the run id (see :func:`hrm_opt.apps.batch.plan.run_id`): the problem
    (name, source, content hash), method, options JSON, seed, the outcome (status,
    message, path length [m], certified min clearance [m], max bend [deg], solve time
    [s], wall time of the worker process [s]), timings/stats JSON, the host and library
    versions of the worker, start/finish timestamps (ISO 8601, UTC) and the full result
    JSON (:meth:`hrm_opt.result.Result.to_dict`, samples included).

A file that is not SQLite, an SQLite file without the ``meta`` table, or one with another
schema version is refused with :class:`~hrm_opt.exceptions.BadInputError` before anything
is written to it.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from hrm_opt._version import __version__
from hrm_opt.exceptions import BadInputError

__all__ = ["SCHEMA_VERSION", "RunRecord", "ResultStore", "check_store"]

#: Version of the table layout below; a database with another version is refused.
SCHEMA_VERSION = 1

_MAGIC = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    problem TEXT NOT NULL,
    problem_source TEXT NOT NULL,
    problem_hash TEXT NOT NULL,
    method TEXT NOT NULL,
    options_json TEXT NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL,
    message TEXT NOT NULL,
    path_length_m REAL,
    min_clearance_m REAL,
    max_bend_deg REAL,
    solve_time_s REAL,
    wall_time_s REAL,
    timings_json TEXT NOT NULL,
    stats_json TEXT NOT NULL,
    host TEXT NOT NULL,
    versions_json TEXT NOT NULL,
    started_at TEXT NOT NULL,
    finished_at TEXT NOT NULL,
    result_json TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS runs_method ON runs (method);
CREATE INDEX IF NOT EXISTS runs_problem ON runs (problem);
"""

#: Columns of ``runs`` that :meth:`ResultStore.rows` returns (all but the full JSON).
ROW_COLUMNS = (
    "id",
    "problem",
    "problem_source",
    "problem_hash",
    "method",
    "options_json",
    "seed",
    "status",
    "message",
    "path_length_m",
    "min_clearance_m",
    "max_bend_deg",
    "solve_time_s",
    "wall_time_s",
    "host",
    "versions_json",
    "started_at",
    "finished_at",
)


def _json(x) -> str:
    return json.dumps(x, sort_keys=True, separators=(",", ":"), default=str)


@dataclass
class RunRecord:
    """One finished run, as stored.

    Attributes
    ----------
    id : str
        Run id (hex SHA-256, see :func:`hrm_opt.apps.batch.plan.run_id`).
    problem, problem_source, problem_hash : str
        Problem name, where it came from (file or family member), content hash.
    method : str
    options : dict
        The method options the batch set (on top of the problem's own table).
    seed : int
    result : dict
        :meth:`Result.to_dict` of the run (status ``error`` when the worker died).
    host : str
        Host name of the machine the worker ran on.
    versions : dict
        ``hrm_opt``, ``python``, ``numpy``, ``pinocchio``, ``coal``, ``casadi`` versions
        of the worker.
    started_at, finished_at : str
        ISO 8601 UTC timestamps around the worker process.
    wall_time_s : float
        Wall-clock time of the worker process, start-up included [s].
    """

    id: str
    problem: str
    problem_source: str
    problem_hash: str
    method: str
    options: dict
    seed: int
    result: dict
    host: str = ""
    versions: dict = field(default_factory=dict)
    started_at: str = ""
    finished_at: str = ""
    wall_time_s: float = float("nan")

    @property
    def status(self) -> str:
        """The run's status value (``"success"``, ..., ``"error"``)."""
        return str(self.result.get("status", "error"))


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def check_store(path: str | Path, *, must_exist: bool = False) -> bool:
    """Check that ``path`` is usable as a results database, without writing to it.

    Parameters
    ----------
    path : str or Path
    must_exist : bool
        Refuse a missing file (for reading) instead of accepting it as new.

    Returns
    -------
    bool
        True if the file exists and holds the tables, False if it is new (missing or
        an empty SQLite database).

    Raises
    ------
    BadInputError
        Not a file, not SQLite, not an hrm_opt results database, or another schema
        version; the message names the file.
    """
    path = Path(path)
    src = str(path)
    if not path.exists():
        if must_exist:
            raise BadInputError("results database not found", source=src)
        if not path.parent.is_dir():
            raise BadInputError("the folder of the results database does not exist", source=src)
        return False
    if not path.is_file():
        raise BadInputError("results database is not a file", source=src)
    try:
        with path.open("rb") as fh:
            head = fh.read(len(_MAGIC))
    except OSError as exc:
        raise BadInputError(f"cannot read the results database ({exc})", source=src) from None
    if not head:
        if must_exist:
            raise BadInputError("empty file, not an hrm-opt results database", source=src)
        return False
    if head != _MAGIC:
        raise BadInputError(
            "not an SQLite database; give a new file name or an hrm-opt results database",
            source=src,
        )
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
            if not tables:
                if must_exist:
                    raise BadInputError("empty SQLite database, no runs stored", source=src)
                return False
            if "meta" not in tables:
                raise BadInputError(
                    "an SQLite database but not an hrm-opt results database (no meta table)",
                    source=src,
                )
            row = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise BadInputError(f"not a readable SQLite database ({exc})", source=src) from None
    version = None if row is None else row[0]
    if version != str(SCHEMA_VERSION):
        raise BadInputError(
            f"results database has schema version {version}, this hrm_opt {__version__} uses "
            f"version {SCHEMA_VERSION}; give a new --db file",
            source=src,
        )
    if "runs" not in tables:
        raise BadInputError("results database has no runs table", source=src)
    return True


class ResultStore:
    """A results database, opened for writing (a batch) or reading (a report).

    Parameters
    ----------
    path : str or Path
        The SQLite file; created (with its tables) when missing, unless ``readonly``.
    readonly : bool
        Open for reading only; the file must exist and be a results database.

    Raises
    ------
    BadInputError
        See :func:`check_store`; nothing is written to a refused file.

    Notes
    -----
    One connection, used by the thread that opened it. Every :meth:`add` is its own
    transaction.
    """

    def __init__(self, path: str | Path, *, readonly: bool = False):
        self.path = Path(path)
        exists = check_store(self.path, must_exist=readonly)
        self.readonly = readonly
        try:
            if readonly:
                uri = f"{self.path.resolve().as_uri()}?mode=ro"
                self._conn = sqlite3.connect(uri, uri=True, timeout=30.0, isolation_level=None)
            else:
                self._conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
                self._conn.execute("PRAGMA journal_mode=WAL")
                self._conn.execute("PRAGMA synchronous=FULL")
                if not exists:
                    self._create()
        except sqlite3.Error as exc:
            msg = f"cannot open the results database ({exc})"
            raise BadInputError(msg, source=str(path)) from None

    def _create(self) -> None:
        c = self._conn
        c.execute("BEGIN IMMEDIATE")
        try:
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    c.execute(statement)
            for key, value in (
                ("schema_version", str(SCHEMA_VERSION)),
                ("created_at", _utc_now()),
                ("created_by", f"hrm_opt {__version__}"),
            ):
                c.execute("INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)", (key, value))
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise

    # ------------------------------------------------------------ writing
    def add(self, record: RunRecord, *, replace_error: bool = False) -> bool:
        """Store one run in its own transaction.

        Parameters
        ----------
        record : RunRecord
        replace_error : bool
            Replace a stored row of the same id whose status is ``error``.

        Returns
        -------
        bool
            True if the row was written, False if the id was already stored.
        """
        r = record.result
        values = (
            record.id,
            record.problem,
            record.problem_source,
            record.problem_hash,
            record.method,
            _json(record.options),
            int(record.seed),
            record.status,
            str(r.get("message", "")),
            r.get("path_length_m"),
            r.get("min_clearance_m"),
            r.get("max_bend_deg"),
            r.get("solve_time_s"),
            record.wall_time_s,
            _json(r.get("timings", {})),
            _json(r.get("stats", {})),
            record.host,
            _json(record.versions),
            record.started_at,
            record.finished_at,
            _json(r),
        )
        c = self._conn
        c.execute("BEGIN IMMEDIATE")
        try:
            if replace_error:
                c.execute("DELETE FROM runs WHERE id = ? AND status = 'error'", (record.id,))
            cur = c.execute(
                f"INSERT OR IGNORE INTO runs VALUES ({', '.join('?' * len(values))})", values
            )
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise
        return cur.rowcount == 1

    # ------------------------------------------------------------ reading
    def statuses(self) -> dict[str, str]:
        """``{run id: status}`` of every stored run."""
        return dict(self._conn.execute("SELECT id, status FROM runs"))

    def __len__(self) -> int:
        return int(self._conn.execute("SELECT count(*) FROM runs").fetchone()[0])

    def rows(self) -> list[dict]:
        """Every stored run as a dict of :data:`ROW_COLUMNS` (no full result JSON)."""
        cur = self._conn.execute(f"SELECT {', '.join(ROW_COLUMNS)} FROM runs ORDER BY rowid")
        return [dict(zip(ROW_COLUMNS, row, strict=True)) for row in cur]

    def result(self, run_id: str) -> dict | None:
        """The full result JSON of a run (parsed), or None if it is not stored."""
        row = self._conn.execute("SELECT result_json FROM runs WHERE id = ?", (run_id,)).fetchone()
        return None if row is None else json.loads(row[0])

    def meta(self) -> dict[str, str]:
        """The ``meta`` table."""
        return dict(self._conn.execute("SELECT key, value FROM meta"))

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` verdict (``"ok"`` when sound)."""
        return "; ".join(r[0] for r in self._conn.execute("PRAGMA integrity_check"))

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
