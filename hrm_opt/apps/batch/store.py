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
``claims``
    The runs being computed now: run id, the claiming batch process (pid, host, a token
    unique to that process, the process's start time), when the run started (ISO 8601
    and Unix seconds) and its timeout [s]. A batch claims a run, in a transaction that
    also checks it is not stored yet, just before the run starts, and releases the claim
    in the transaction that stores the result (:meth:`ResultStore.claim`,
    :meth:`ResultStore.add`), so two batches on one database share the work and no run
    is computed twice. A claim whose process is gone (same host, pid not alive or
    another process by now) or that is older than its run's timeout plus
    :data:`CLAIM_MARGIN_S` is stale and can be taken over. Added to a database of
    schema version 1 the first time a batch writes to it; readers do not need it.

A file that is not SQLite, an SQLite file without the ``meta`` table, or one with another
schema version is refused with :class:`~hrm_opt.exceptions.BadInputError` before anything
is written to it; so is a database that cannot be written (a read-only file, or a
folder where SQLite cannot create its journal) when a batch has runs to store. A
database in a read-only folder can still be read (:class:`ResultStore` with
``readonly=True`` opens it immutable when its side files cannot be created).
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import time
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from hrm_opt._version import __version__
from hrm_opt.exceptions import BadInputError

__all__ = ["SCHEMA_VERSION", "CLAIM_MARGIN_S", "Claim", "RunRecord", "ResultStore", "check_store"]

#: Version of the table layout below; a database with another version is refused.
SCHEMA_VERSION = 1

#: Seconds a claimed run may last beyond its timeout before the claim counts as stale [s]
#: (the executor kills a run at its timeout; this covers start-up and storing).
CLAIM_MARGIN_S = 60.0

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

_CLAIMS = """
CREATE TABLE IF NOT EXISTS claims (
    id TEXT PRIMARY KEY,
    pid INTEGER NOT NULL,
    host TEXT NOT NULL,
    token TEXT NOT NULL,
    process_start TEXT NOT NULL,
    started_at TEXT NOT NULL,
    started_unix REAL NOT NULL,
    timeout_s REAL
)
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


# ---------------------------------------------------------------- processes and claims
def _process_info(pid: int) -> tuple[str, str] | None:
    """``(state, start time)`` of a process on this host from ``/proc`` (Linux), or None
    where ``/proc`` is not there; ``("", "")`` when the process does not exist."""
    try:
        with open(f"/proc/{int(pid)}/stat") as fh:
            text = fh.read()
    except FileNotFoundError:
        return ("", "") if os.path.isdir("/proc/self") else None
    except OSError:
        return None
    fields = text[text.rfind(")") + 2 :].split()  # after "pid (comm) ": state is field 3
    return (fields[0], fields[19]) if len(fields) > 19 else None


def _process_start(pid: int) -> str:
    """The start time of a process (clock ticks after boot, Linux), "" if unknown."""
    info = _process_info(pid)
    return info[1] if info else ""


def _pid_alive(pid: int, process_start: str = "") -> bool:
    """Whether process ``pid`` on this host is alive, and the same process that had
    ``process_start`` (when given) rather than a later one with its number."""
    if pid <= 0:
        return False
    info = _process_info(pid)
    if info is not None:
        state, start = info
        if not state or state in ("Z", "X"):  # gone, or a zombie not reaped yet
            return False
        return not (process_start and start and start != process_start)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process
        return True
    return True


#: Tokens of the stores open for writing in this process (their claims are live).
_OPEN_TOKENS: set[str] = set()


@dataclass(frozen=True)
class Claim:
    """A run being computed by some batch process (a row of ``claims``).

    Attributes
    ----------
    id : str
        Run id.
    pid : int
        Process id of the batch (coordinator) process that claimed it.
    host : str
        Host name of that process.
    token : str
        Unique to the :class:`ResultStore` that claimed it.
    process_start : str
        Start time of the claiming process (Linux clock ticks after boot; "" elsewhere),
        so that a later process with the same pid is not taken for it.
    started_at : str
        ISO 8601 UTC time of the claim.
    started_unix : float
        The same, Unix time [s].
    timeout_s : float or None
        The run's timeout [s] (None: no limit).
    """

    id: str
    pid: int
    host: str
    token: str
    process_start: str
    started_at: str
    started_unix: float
    timeout_s: float | None = None

    def stale(self, now: float | None = None, host: str | None = None) -> bool:
        """True when the claim can be taken over: older than its timeout plus
        :data:`CLAIM_MARGIN_S`, or made on this host by a process that is gone (or by a
        store of this process that is closed). A claim from another host without a
        timeout stays until that host releases it.

        Parameters
        ----------
        now : float, optional
            Unix time [s] (default now).
        host : str, optional
            This host's name (default :func:`socket.gethostname`).
        """
        now = time.time() if now is None else now
        if self.timeout_s is not None and now - self.started_unix > self.timeout_s + CLAIM_MARGIN_S:
            return True
        if self.host != (socket.gethostname() if host is None else host):
            return False
        if self.pid == os.getpid():
            return self.token not in _OPEN_TOKENS
        return not _pid_alive(self.pid, self.process_start)


# ---------------------------------------------------------------- opening
def _connect_ro(path: Path, immutable: bool = False) -> tuple[sqlite3.Connection, bool]:
    """A read-only connection; immutable (no side files, no locks) when asked or when a
    read-only connection cannot be opened (a WAL database in a read-only folder).
    Returns the connection and whether it is immutable."""
    uri = path.resolve().as_uri()
    if not immutable:
        conn = sqlite3.connect(f"{uri}?mode=ro", uri=True, timeout=30.0, isolation_level=None)
        try:
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
            return conn, False
        except sqlite3.OperationalError:
            conn.close()
    conn = sqlite3.connect(f"{uri}?immutable=1", uri=True, isolation_level=None)
    return conn, True


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _check_writable(path: Path, exists: bool) -> None:
    """Refuse a database a batch cannot store runs in (see :func:`check_store`)."""
    from hrm_opt.apps.outputs import probe_folder

    src = str(path)
    folder = path.parent
    if exists:
        try:
            os.close(os.open(path, os.O_RDWR))
        except OSError as exc:
            raise BadInputError(
                f"results database is read-only ({_why(exc)}); a batch with runs to do "
                "needs a writable --db (`hrm-opt report` reads it)",
                source=src,
            ) from None
    error = probe_folder(folder)
    if error is not None:
        what = "SQLite cannot write its journal next to it" if exists else "cannot create it"
        raise BadInputError(
            f"{what}: the folder '{folder}' is not writable ({_why(error)})", source=src
        )


def check_store(
    path: str | Path, *, must_exist: bool = False, writable: bool = False, immutable: bool = False
) -> bool:
    """Check that ``path`` is usable as a results database, without writing to it.

    Parameters
    ----------
    path : str or Path
    must_exist : bool
        Refuse a missing file (for reading) instead of accepting it as new.
    writable : bool
        Also refuse a database runs cannot be stored in: an existing file that cannot
        be opened for writing (read-only, immutable, on a read-only file system) or a
        folder no file can be created in (tested by a real write, so root is not
        fooled by permission bits).
    immutable : bool
        Read the file as immutable (no side files are made; see :class:`ResultStore`).

    Returns
    -------
    bool
        True if the file exists and holds the tables, False if it is new (missing or
        an empty SQLite database).

    Raises
    ------
    BadInputError
        Not a file, not SQLite, not an hrm_opt results database, another schema
        version, or (``writable``) not writable; the message names the file.
    """
    path = Path(path)
    src = str(path)
    if not path.exists():
        if must_exist:
            raise BadInputError("results database not found", source=src)
        if not path.parent.is_dir():
            raise BadInputError("the folder of the results database does not exist", source=src)
        if writable:
            _check_writable(path, exists=False)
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
        if writable:
            _check_writable(path, exists=True)
        return False
    if head != _MAGIC:
        raise BadInputError(
            "not an SQLite database; give a new file name or an hrm-opt results database",
            source=src,
        )
    try:
        conn, _ = _connect_ro(path, immutable)
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
            if not tables:
                if must_exist:
                    raise BadInputError("empty SQLite database, no runs stored", source=src)
                if writable:
                    _check_writable(path, exists=True)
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
    if writable:
        _check_writable(path, exists=True)
    return True


def _tidy_side_files(path: Path) -> None:
    """After a read-only connection: SQLite leaves the ``-wal`` and ``-shm`` files a
    reader needed; a brief writable connection closed at once checkpoints and removes
    them when no other connection has the database open (a running batch keeps them;
    nothing stored changes). Quietly skipped where the folder is not writable."""
    side = [path.with_name(path.name + s) for s in ("-wal", "-shm")]
    if not any(p.exists() for p in side) or not os.access(path.parent, os.W_OK):
        return
    try:
        conn = sqlite3.connect(path, timeout=1.0)
        try:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        finally:
            conn.close()
    except sqlite3.Error:  # busy or locked: another connection will tidy up
        pass


class ResultStore:
    """A results database, opened for writing (a batch) or reading (a report).

    Parameters
    ----------
    path : str or Path
        The SQLite file; created (with its tables) when missing, unless ``readonly``.
    readonly : bool
        Open for reading only; the file must exist and be a results database. In a
        folder where SQLite cannot create its side files (``-wal``, ``-shm``) it is
        opened immutable (see ``immutable``).
    immutable : bool
        Read only, and treat the file as unchanging: no side files, no locks, nothing
        written anywhere (a database on read-only media; ``hrm-opt report --read-only``).
        Runs a batch has not checkpointed from its write-ahead log yet are not seen.

    Attributes
    ----------
    immutable : bool
        Whether the connection is immutable (asked for, or the read-only fallback).
    token : str
        Unique to this store; its claims carry it (empty when read-only).

    Raises
    ------
    BadInputError
        See :func:`check_store` (``writable=True`` unless read-only); nothing is written
        to a refused file.

    Notes
    -----
    One connection, used by the thread that opened it. Every :meth:`add` and
    :meth:`claim` is its own transaction. Closing releases the claims still held.
    """

    def __init__(self, path: str | Path, *, readonly: bool = False, immutable: bool = False):
        self.path = Path(path)
        self.readonly = readonly or immutable
        exists = check_store(
            self.path, must_exist=self.readonly, writable=not self.readonly, immutable=immutable
        )
        self.token = "" if self.readonly else uuid.uuid4().hex
        self.host, self.pid = socket.gethostname(), os.getpid()
        self.immutable = False
        try:
            if self.readonly:
                self._conn, self.immutable = _connect_ro(self.path, immutable)
            else:
                self._conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
                self._conn.execute("PRAGMA journal_mode=WAL")
                self._conn.execute("PRAGMA synchronous=FULL")
                if not exists:
                    self._create()
                self._conn.execute(_CLAIMS)
                _OPEN_TOKENS.add(self.token)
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

    # ------------------------------------------------------------ claims
    def claim(
        self, run_id: str, *, timeout_s: float | None = None, replace_error: bool = False
    ) -> str:
        """Claim a run before it starts, in one transaction with the check that it is
        neither stored nor claimed by a live batch.

        Parameters
        ----------
        run_id : str
        timeout_s : float, optional
            The run's timeout [s]: past it plus :data:`CLAIM_MARGIN_S` the claim is stale.
        replace_error : bool
            A stored row of status ``error`` does not count as stored (``--retry-errors``).

        Returns
        -------
        str
            ``"claimed"`` (this store runs it; a stale claim of a dead process is taken
            over), ``"stored"`` (nothing to do) or ``"busy"`` (another live batch runs
            it).
        """
        c = self._conn
        now = time.time()
        c.execute("BEGIN IMMEDIATE")
        try:
            row = c.execute("SELECT status FROM runs WHERE id = ?", (run_id,)).fetchone()
            if row is not None and not (replace_error and row[0] == "error"):
                verdict = "stored"
            else:
                held = c.execute(f"SELECT {_CLAIM_COLUMNS} FROM claims WHERE id = ?", (run_id,))
                held = held.fetchone()
                if held is not None and held[3] != self.token and not Claim(*held).stale(now):
                    verdict = "busy"
                else:
                    c.execute(
                        "INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                        (run_id, self.pid, self.host, self.token, _process_start(self.pid),
                         _utc_now(), now, timeout_s),
                    )  # fmt: skip
                    verdict = "claimed"
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise
        return verdict

    def release(self, run_id: str | None = None) -> int:
        """Drop this store's claim of ``run_id`` (default: all of them); returns how many."""
        if self.readonly:
            return 0
        if run_id is None:
            cur = self._conn.execute("DELETE FROM claims WHERE token = ?", (self.token,))
        else:
            cur = self._conn.execute(
                "DELETE FROM claims WHERE id = ? AND token = ?", (run_id, self.token)
            )
        return cur.rowcount

    def claims(self) -> list[Claim]:
        """Every claim in the database (none in one a batch never wrote claims to)."""
        try:
            cur = self._conn.execute(f"SELECT {_CLAIM_COLUMNS} FROM claims ORDER BY started_unix")
        except sqlite3.OperationalError:  # no claims table yet
            return []
        return [Claim(*row) for row in cur]

    # ------------------------------------------------------------ writing
    def add(self, record: RunRecord, *, replace_error: bool = False) -> bool:
        """Store one run in its own transaction, releasing this store's claim of it.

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
            written = cur.rowcount == 1
            c.execute("DELETE FROM claims WHERE id = ? AND token = ?", (record.id, self.token))
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise
        return written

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
        """Release this store's claims (runs it did not finish) and close."""
        try:
            if not self.readonly:
                try:
                    self.release()
                except sqlite3.Error:  # pragma: no cover - a broken connection
                    pass
        finally:
            _OPEN_TOKENS.discard(self.token)
            self._conn.close()
            if self.readonly and not self.immutable:
                _tidy_side_files(self.path)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_CLAIM_COLUMNS = "id, pid, host, token, process_start, started_at, started_unix, timeout_s"
