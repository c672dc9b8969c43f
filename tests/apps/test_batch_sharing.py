"""Batch databases: read-only ones refused up front (or read where that is all a command
needs), two batches on one database sharing the work, claims of dead batches taken
over."""

from __future__ import annotations

import os
import shutil
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import pytest

from hrm_opt.apps import cli
from hrm_opt.apps.batch import cli as batch_cli
from hrm_opt.apps.batch.plan import collect_problems, plan_batch
from hrm_opt.apps.batch.store import CLAIM_MARGIN_S, Claim, ResultStore

from ..conftest import ROOT
from ..plugins.counting_method import BARRIER_ENV, COUNT_ENV

SINE = str(ROOT / "problems" / "paper_sine.toml")
FAMILY = "family:cylinders?n=3"
PLUGIN = "tests.plugins.counting_method"
CODE = (
    "from hrm_opt.apps import cli\n"
    "from hrm_opt.apps.batch import cli as batch_cli\n"
    "if batch_cli.register not in cli._REGISTRY: cli._REGISTRY.append(batch_cli.register)\n"
    "raise SystemExit(cli.main())\n"
)


def main(*args) -> int:
    if batch_cli.register not in cli._REGISTRY:
        cli._REGISTRY.append(batch_cli.register)
    return cli.main([str(a) for a in args])


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def count_rows(db) -> int:
    with sqlite3.connect(db) as c:
        n = c.execute("SELECT count(*) FROM runs").fetchone()[0]
    c.close()
    return n


@pytest.fixture
def sine_db(tmp_path):
    """A results database holding paper_sine x geometric at seed 0."""
    db = tmp_path / "folder" / "r.sqlite"
    db.parent.mkdir()
    assert main("batch", SINE, "--methods", "geometric", "--db", db, "--quiet") == 0
    return db


# ---------------------------------------------------------------- read-only databases
def _chattr(flag: str, path: Path) -> bool:
    if shutil.which("chattr") is None:
        return False
    proc = subprocess.run(["chattr", flag, str(path)], capture_output=True)
    return proc.returncode == 0


@contextmanager
def read_only(path: Path):
    """Make a file or folder read-only for this user, for real: chmod for a normal user;
    the immutable attribute for root (whom permission bits do not stop). Skips the test
    where neither works."""
    if os.geteuid() != 0:
        mode = path.stat().st_mode
        path.chmod(0o555 if path.is_dir() else 0o444)
        try:
            yield
        finally:
            path.chmod(mode)
        return
    if not _chattr("+i", path):
        pytest.skip("root without chattr +i here: nothing is read-only for root")
    try:
        yield
    finally:
        _chattr("-i", path)


NEW_RUNS = ["--methods", "geometric", "--seeds", "0..1", "--quiet"]


def test_read_only_database_file_refused_before_any_run(sine_db, capsys):
    before = sine_db.read_bytes()
    with read_only(sine_db), pytest.MonkeyPatch.context() as mp:
        mp.setenv("HRM_OPT_BATCH_FAULT", "exit:geometric")  # a run that started: an error
        assert main("batch", SINE, *NEW_RUNS, "--db", sine_db) == 2
        line = one_line_error(capsys)
        assert str(sine_db) in line and "results database is read-only" in line
        # nothing new to run: fine, the database is only read
        assert main("batch", SINE, "--methods", "geometric", "--db", sine_db, "--quiet") == 0
        assert "1 already stored; 0 now; 0 to do" in capsys.readouterr().out
        assert main("report", sine_db) == 0
        assert "geometric" in capsys.readouterr().out
    assert sine_db.read_bytes() == before and count_rows(sine_db) == 1


def test_database_in_a_read_only_folder(sine_db, capsys):
    folder = sine_db.parent
    with read_only(folder):
        assert main("batch", SINE, *NEW_RUNS, "--db", sine_db) == 2
        line = one_line_error(capsys)
        assert "SQLite cannot write its journal next to it" in line and str(folder) in line
        assert main("batch", SINE, *NEW_RUNS, "--db", folder / "new.sqlite") == 2
        assert "cannot create it: the folder" in one_line_error(capsys)
        assert main("batch", SINE, "--methods", "geometric", "--db", sine_db, "--quiet") == 0
        capsys.readouterr()
        for extra in ([], ["--read-only"]):  # read, not "not a readable SQLite database"
            assert main("report", sine_db, *extra) == 0
            out, err = capsys.readouterr()
            assert "geometric" in out and "100.0%" in out and err == ""
    assert sorted(p.name for p in folder.iterdir()) == ["r.sqlite"]
    assert count_rows(sine_db) == 1


def test_report_read_only_touches_nothing(sine_db, capsys):
    folder = sine_db.parent
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    assert main("report", sine_db, "--read-only") == 0
    assert "geometric" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


# ---------------------------------------------------------------- two batches, one database
def _env(count_file: Path) -> dict:
    env = {**os.environ, "HRM_OPT_METHODS": PLUGIN, COUNT_ENV: str(count_file)}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def _mine(out: str) -> int:
    """Runs a batch says it computed itself."""
    line = next(ln for ln in out.splitlines() if ln.startswith("batch: "))
    return int(line.split(" by this process")[0].rsplit("(", 1)[1])


@pytest.mark.slow  # waits out a connection timeout / two batches (6-8 s)
def test_two_batches_share_the_work(tmp_path):
    """Two batch processes on one database: every run computed exactly once, the work
    split between them, both summaries counting what each did and what the other did."""
    db, counts = tmp_path / "shared.sqlite", tmp_path / "calls.txt"
    args = ["batch", FAMILY, "--methods", "counted", "--seeds", "0..3", "--db", str(db)]
    args += ["--workers", "1", "--quiet"]
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CODE, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,  # each batch's first run waits until the other's has started too
            env={**_env(counts), BARRIER_ENV: f"{barrier}:{name}:2"},
            cwd=tmp_path,
        )
        for name in ("a", "b")
    ]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert "0 to do" in out and "12 runs, 0 already stored; 12 now" in out, out
    calls = Counter(tuple(line.split()[:2]) for line in counts.read_text().splitlines())
    assert len(calls) == 12 and set(calls.values()) == {1}, calls  # each run computed once
    assert count_rows(db) == 12
    mine = [_mine(out) for out, _ in outs]
    assert sum(mine) == 12 and min(mine) > 0, outs  # both did some of the work
    for (out, _), n in zip(outs, mine, strict=True):
        assert f"{12 - n} by another batch" in out or n == 12
    with ResultStore(db, readonly=True) as store:
        assert store.claims() == [] and store.integrity_check() == "ok"


def _plan_ids(seeds: str) -> list[str]:
    from hrm_opt.apps.batch.plan import parse_seeds

    plan = plan_batch(collect_problems([SINE]), ["geometric"], parse_seeds(seeds), [])
    return [r.id for r in plan.runs]


def _claim(db: Path, run_id: str, pid: int, host: str | None = None, **kw) -> None:
    with ResultStore(db) as store:  # creates the tables
        pass
    row = dict(
        id=run_id, pid=pid, host=host or socket.gethostname(), token="someone-else",
        process_start="", started_at="2020-01-01T00:00:00+00:00", started_unix=time.time(),
        timeout_s=None,
    )  # fmt: skip
    row.update(kw)
    with sqlite3.connect(db) as c:
        c.execute(f"INSERT INTO claims VALUES ({', '.join('?' * len(row))})", tuple(row.values()))
    c.close()
    del store


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_claim_of_a_dead_batch_is_taken_over(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    ids = _plan_ids("0..1")
    _claim(db, ids[0], _dead_pid())
    args = [SINE, "--methods", "geometric", "--seeds", "0..1", "--db", db, "--quiet"]
    assert main("batch", *args) == 0
    out = capsys.readouterr().out
    assert "2 now in" in out and "(2 by this process" in out and "0 to do" in out
    assert count_rows(db) == 2
    with ResultStore(db, readonly=True) as store:
        assert store.claims() == []


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_claim_of_a_live_batch_is_waited_for_then_taken_over_when_it_dies(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    ids = _plan_ids("0..1")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _claim(db, ids[1], sleeper.pid)
        threading.Timer(3.0, sleeper.kill).start()
        t0 = time.monotonic()
        args = [SINE, "--methods", "geometric", "--seeds", "0..1", "--db", db, "--quiet"]
        assert main("batch", *args) == 0
        waited = time.monotonic() - t0
    finally:
        sleeper.kill()
        sleeper.wait()
    assert waited >= 2.5  # it waited for the live claim
    assert count_rows(db) == 2 and "0 to do" in capsys.readouterr().out


def test_claim_staleness_rules():
    host, now = socket.gethostname(), time.time()

    def claim(**kw):
        base = dict(id="r", pid=os.getpid(), host=host, token="t", process_start="",
                    started_at="", started_unix=now, timeout_s=None)  # fmt: skip
        return Claim(**{**base, **kw})

    assert claim(pid=_dead_pid()).stale(now)
    assert not claim(pid=os.getppid()).stale(now)  # a live process on this host
    assert claim(host="elsewhere", timeout_s=10.0).stale(now + 10.0 + CLAIM_MARGIN_S + 1)
    assert not claim(host="elsewhere", timeout_s=10.0).stale(now + 10.0)
    assert not claim(host="elsewhere").stale(now + 1e6)  # no timeout: its host decides
    assert claim(token="closed-store").stale(now)  # this process, a store that is closed
    start = _process_start_of(os.getppid())
    if start:  # Linux: a later process with a reused pid is not the claimant
        assert claim(pid=os.getppid(), process_start=str(int(start) - 1)).stale(now)
        assert not claim(pid=os.getppid(), process_start=start).stale(now)


def _process_start_of(pid: int) -> str:
    from hrm_opt.apps.batch.store import _process_start

    return _process_start(pid)


def test_store_claims_and_releases(tmp_path):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as a, ResultStore(db) as b:
        assert a.claim("run1") == "claimed"
        assert b.claim("run1") == "busy"  # a's store is open in this process: live
        assert a.claim("run1") == "claimed"  # its own claim again
        assert [c.id for c in b.claims()] == ["run1"]
        a.close()
        assert b.claim("run1") == "claimed"  # a closed and released it
    with ResultStore(db, readonly=True) as ro:
        assert ro.claims() == []  # closing released b's claim too
