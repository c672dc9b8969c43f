"""Batch runs and reports: run ids, the cross product, the SQLite store, resume after a
kill, contained worker crashes and timeouts, Dask against the local pool, bad input."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from hrm_opt.apps import cli
from hrm_opt.apps.batch import cli as batch_cli
from hrm_opt.apps.batch import plan as batch_plan
from hrm_opt.apps.batch.plan import (
    BatchProblem,
    Param,
    parse_params,
    parse_seeds,
    parse_value,
    plan_batch,
    run_id,
)
from hrm_opt.apps.batch.store import SCHEMA_VERSION, ResultStore
from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.problem import load_problem
from hrm_opt.result import Result

from ..conftest import ROOT

SINE = str(ROOT / "problems" / "paper_sine.toml")
CYL2 = "family:cylinders?n=2"
#: The CLI with the batch commands, for subprocesses (`python -c CODE ARGS`).
CODE = (
    "from hrm_opt.apps import cli\n"
    "from hrm_opt.apps.batch import cli as batch_cli\n"
    "if batch_cli.register not in cli._REGISTRY: cli._REGISTRY.append(batch_cli.register)\n"
    "raise SystemExit(cli.main())\n"
)


def main(*args: str) -> int:
    if batch_cli.register not in cli._REGISTRY:
        cli._REGISTRY.append(batch_cli.register)
    return cli.main([str(a) for a in args])


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def rows(db, columns="id, status, message") -> list[tuple]:
    with sqlite3.connect(db) as c:
        return list(c.execute(f"SELECT {columns} FROM runs ORDER BY id"))


# ---------------------------------------------------------------- ids and the cross product
def test_run_ids_stable_and_distinct():
    a = run_id("h", "geometric", {"margin": 0.002, "lookahead": 3}, 0)
    assert a == run_id("h", "geometric", {"lookahead": 3, "margin": 0.002}, 0)  # key order
    assert len(a) == 64 and int(a, 16) >= 0
    others = {
        run_id("h2", "geometric", {"margin": 0.002, "lookahead": 3}, 0),
        run_id("h", "sqp", {"margin": 0.002, "lookahead": 3}, 0),
        run_id("h", "geometric", {"margin": 0.004, "lookahead": 3}, 0),
        run_id("h", "geometric", {"margin": 0.002, "lookahead": 3}, 1),
        run_id("h", "geometric", {"margin": 0.002, "lookahead": 3}, 0, version="9.9"),
    }
    assert a not in others and len(others) == 5


def test_parse_seeds_and_params():
    assert parse_seeds("0..3") == [0, 1, 2, 3]
    assert parse_seeds("0,3,5") == [0, 3, 5]
    assert parse_seeds("0..2,7,1") == [0, 1, 2, 7]
    for bad in ("", "3..1", "-1", "a", "1.5", "0..", "1,,2"):
        with pytest.raises(BadInputError):
            parse_seeds(bad)
    assert [parse_value(v) for v in ("true", "3", "0.5", "osqp")] == [True, 3, 0.5, "osqp"]
    ps = parse_params(["margin=0.002,0.004", "sqp.qp_solver=osqp,daqp"])
    assert ps == [Param("margin", (0.002, 0.004)), Param("qp_solver", ("osqp", "daqp"), "sqp")]
    for bad in (["margin"], ["=1"], ["margin="], ["1x=2"], ["a=1", "a=2"], ["m=nan"]):
        with pytest.raises(BadInputError):
            parse_params(bad)


def test_cross_product_size_and_order():
    probs = [BatchProblem(load_problem(SINE)), *batch_plan.collect_problems([CYL2])]
    params = parse_params(["margin=0.002,0.003", "geometric.lookahead=2,3,4"])
    plan = plan_batch(probs, ["geometric", "sqp"], [0, 1], params)
    # per problem: geometric 2 margins x 3 lookaheads x 2 seeds + sqp 2 margins x 2 seeds
    assert len(plan.runs) == 3 * (12 + 4)
    assert len({r.id for r in plan.runs}) == len(plan.runs)
    assert plan.runs[0].problem == "paper_sine" and plan.runs[-1].method == "sqp"
    assert {type(r.options["margin"]) for r in plan.runs} == {float}
    # the same problem twice: duplicates dropped
    again = plan_batch(probs + probs[:1], ["geometric"], [0])
    assert len(again.runs) == 3 and again.duplicates == 1


def test_every_method_has_an_options_class():
    from hrm_opt.methods import available_methods

    for kind in ("traverse", "scan", "reach"):
        for m in available_methods(kind):
            assert batch_plan._option_class(kind, m) is not None, (kind, m)


# ---------------------------------------------------------------- a small batch and resume
@pytest.fixture(scope="module")
def small_db(tmp_path_factory):
    db = tmp_path_factory.mktemp("batch") / "small.sqlite"
    args = [SINE, CYL2, "--methods", "geometric", "--db", db, "--workers", "2", "--quiet"]
    assert main("batch", *args) == 0
    return db


def test_small_batch_stores_all_rows(small_db):
    # paper_sine x seeds 0..3, two cylinders problems at their own seeds
    args = [SINE, "--methods", "geometric", "--seeds", "0..3", "--db", small_db, "--quiet"]
    assert main("batch", *args) == 0
    with ResultStore(small_db, readonly=True) as store:
        got = store.rows()
        assert store.meta()["schema_version"] == str(SCHEMA_VERSION)
    assert len(got) == 1 + 2 + 3  # seed 0 of paper_sine was run by the fixture already
    by_problem = {}
    for r in got:
        by_problem.setdefault(r["problem"], []).append(r)
    sine = by_problem.pop("paper_sine")
    assert sorted(r["seed"] for r in sine) == [0, 1, 2, 3]
    assert {r["status"] for r in sine} == {"success"}
    assert all(r["path_length_m"] == pytest.approx(0.990, abs=1e-3) for r in sine)
    fam = [r for rs in by_problem.values() for r in rs]
    assert len(fam) == 2 and all(r["problem"].startswith("cylinders_") for r in fam)
    assert all(r["status"] in ("success", "failed", "collision", "infeasible") for r in fam)
    r0 = sine[0]
    versions = json.loads(r0["versions_json"])
    assert set(versions) == {"hrm_opt", "python", "numpy", "pinocchio", "coal", "casadi"}
    assert r0["host"] and r0["started_at"] <= r0["finished_at"]
    assert json.loads(r0["options_json"]) == {}


def test_rerun_stores_nothing_new(small_db, capsys):
    before = rows(small_db, "id, finished_at")
    assert main("batch", SINE, CYL2, "--methods", "geometric", "--db", small_db, "--quiet") == 0
    assert "3 runs, 3 already stored; 0 now; 0 to do" in capsys.readouterr().out
    assert rows(small_db, "id, finished_at") == before


def test_report_table_csv_and_plot(small_db, tmp_path, capsys):
    csv_path, png = tmp_path / "r.csv", tmp_path / "r.png"
    args = ["--group-by", "method,problem", "--csv", csv_path, "--plot", png]
    assert main("report", small_db, *args) == 0
    out = capsys.readouterr().out
    assert "paper_sine" in out and "success" in out and "p95" in out
    sine_line = next(ln for ln in out.splitlines() if ln.startswith("geometric  paper_sine"))
    assert "100.0%" in sine_line and "990.0" in sine_line
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("method,problem,runs,successes,errors,success_rate")
    assert len(lines) == 1 + 3
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    assert main("report", small_db, "--group-by", "nonsense") == 2
    assert "cannot group by" in one_line_error(capsys)


# ---------------------------------------------------------------- robustness
def test_kill_and_resume(tmp_path):
    db = tmp_path / "kill.sqlite"
    args = [SINE, "--methods", "geometric", "--seeds", "0..11", "--db", str(db), "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, "-c", CODE, "batch", *args, "--workers", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        n = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists():
                try:
                    n = len(rows(db, "id"))
                except sqlite3.OperationalError:  # tables not created yet
                    n = 0
                if n >= 2:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, f"batch ended before it was killed: {proc.stderr.read()}"
        assert n >= 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert len(rows(db, "id")) < 12
    assert main("batch", *args, "--workers", "2") == 0
    got = rows(db, "id, status, result_json")
    ids = [g[0] for g in got]
    h = load_problem(SINE).content_hash
    expected = {batch_plan.run_id(h, "geometric", {}, s) for s in range(12)}
    assert len(ids) == 12 and set(ids) == expected
    for _, status, text in got:
        r = Result.from_dict(json.loads(text))
        assert status == r.status.value == "success"
    with ResultStore(db, readonly=True) as store:
        assert store.integrity_check() == "ok"


def test_worker_crash_is_an_error_row(tmp_path, monkeypatch, capsys):
    db = tmp_path / "crash.sqlite"
    monkeypatch.setenv("HRM_OPT_BATCH_FAULT", "segv:seed=1,raise:seed=2")
    code = main("batch", SINE, "--methods", "geometric", "--seeds", "0..2", "--db", db, "--quiet")
    assert code == 1  # some runs ended in error
    assert "2 runs ended with status error" in capsys.readouterr().err
    got = {seed: (status, msg) for seed, status, msg in rows(db, "seed, status, message")}
    assert got[0][0] == "success"
    assert got[1] == ("error", "worker died with signal 11 (SIGSEGV)")
    assert got[2][0] == "error" and "fault injected" in got[2][1]
    # the error rows are kept on a plain rerun and run again with --retry-errors
    monkeypatch.delenv("HRM_OPT_BATCH_FAULT")
    args = ["batch", SINE, "--methods", "geometric", "--seeds", "0..2", "--db", db, "--quiet"]
    assert main(*args) == 1
    assert main(*args, "--retry-errors") == 0
    assert {s for _, s, _ in rows(db)} == {"success"} and len(rows(db)) == 3


def test_timeout_is_an_error_row(tmp_path, monkeypatch):
    db = tmp_path / "timeout.sqlite"
    monkeypatch.setenv("HRM_OPT_BATCH_FAULT", "sleep:geometric")
    t0 = time.monotonic()
    code = main("batch", SINE, "--methods", "geometric", "--db", db, "--timeout", "2", "--quiet")
    assert code == 1 and time.monotonic() - t0 < 30
    assert [r[1:] for r in rows(db)] == [("error", "timed out after 2 s")]


def _no_loopback_sockets() -> str | None:
    """Why no local Dask cluster can start on this machine (its scheduler and workers
    talk over loopback TCP), or None when a loopback socket can listen."""
    import socket

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            s.listen(1)
    except OSError as exc:  # pragma: no cover - a sandbox without networking
        return f"no loopback TCP socket ({exc})"
    return None


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_dask_local_matches_local_pool(tmp_path, capsys):
    pytest.importorskip("distributed", reason="dask[distributed] is not installed")
    why = _no_loopback_sockets()
    if why:  # pragma: no cover
        pytest.skip(f"a local Dask cluster cannot start here: {why}")
    args = [SINE, "family:plates?n=1&seed=100", "--methods", "geometric", "--seeds", "0,1"]
    local, dask = tmp_path / "local.sqlite", tmp_path / "dask.sqlite"
    assert main("batch", *args, "--db", local, "--workers", "2", "--quiet") == 0
    # anything else - an exception, exit 2 ("cannot start a local Dask cluster") - fails
    code = main("batch", *args, "--db", dask, "--workers", "2", "--dask", "local", "--quiet")
    assert code == 0, capsys.readouterr().err
    cols = "id, status, message, path_length_m, min_clearance_m, max_bend_deg"
    a, b = rows(local, cols), rows(dask, cols)
    assert len(a) == 4 and a == b


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        ([SINE, "--methods", "geometric,warp"], "unknown method 'warp'"),
        (["no/such/problem.toml", "--methods", "geometric"], "problem file not found"),
        (["family:spirals", "--methods", "geometric"], "unknown family"),
        ([SINE, "--methods", "geometric", "--seeds", "3..1"], "bad seeds"),
        ([SINE, "--methods", "geometric", "--param", "margin"], "bad --param"),
        ([SINE, "--methods", "geometric", "--param", "nope=1"], "unknown option"),
        ([SINE, "--methods", "geometric", "--param", "sqp.margin=1"], "not in --methods"),
        ([SINE, "--methods", "geometric", "--workers", "0"], "positive integer"),
    ],
)
def test_bad_input_exit_2_nothing_stored(tmp_path, capsys, argv, needle):
    db = tmp_path / "never.sqlite"
    assert main("batch", *argv, "--db", db, "--quiet") == 2
    assert needle in one_line_error(capsys)
    assert not db.exists()


def test_non_sqlite_db_untouched(tmp_path, capsys):
    db = tmp_path / "notes.sqlite"
    db.write_bytes(b"these are my notes, not a database\n" * 10)
    before = db.read_bytes()
    assert main("batch", SINE, "--methods", "geometric", "--db", db, "--quiet") == 2
    assert "not an SQLite database" in one_line_error(capsys)
    assert main("report", db) == 2
    assert "not an SQLite database" in one_line_error(capsys)
    assert db.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.sqlite"]


@pytest.mark.parametrize("kind", ["other_version", "foreign"])
def test_other_sqlite_db_untouched(tmp_path, capsys, kind):
    db = tmp_path / "old.sqlite"
    with sqlite3.connect(db) as c:
        if kind == "other_version":
            c.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            c.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION + 1),))
        else:
            c.execute("CREATE TABLE songs (title TEXT)")
    c.close()
    before = db.read_bytes()
    assert main("batch", SINE, "--methods", "geometric", "--db", db, "--quiet") == 2
    needle = "schema version" if kind == "other_version" else "not an hrm-opt results database"
    assert needle in one_line_error(capsys)
    assert db.read_bytes() == before


@pytest.mark.slow  # waits out a connection timeout / two batches (6-8 s)
def test_dask_address_that_does_not_answer(tmp_path, capsys):
    pytest.importorskip("distributed", reason="dask[distributed] is not installed")
    db = tmp_path / "never.sqlite"
    t0 = time.monotonic()
    code = main("batch", SINE, "--methods", "geometric", "--db", db, "--dask", "tcp://127.0.0.1:9")
    assert code == 2 and time.monotonic() - t0 < 12
    assert "cannot reach a Dask scheduler" in one_line_error(capsys)
    assert not db.exists()


def test_report_missing_db(tmp_path, capsys):
    assert main("report", tmp_path / "none.sqlite") == 2
    assert "not found" in one_line_error(capsys)


def test_register_twice_is_harmless():
    import argparse

    sub = argparse.ArgumentParser().add_subparsers()
    batch_cli.register(sub)
    batch_cli.register(sub)
    assert {"batch", "report"} <= set(sub.choices)
    assert os.environ.get("HRM_OPT_BATCH_FAULT") is None


def test_planning_a_large_family_shows_progress(capsys):
    """Generating and checking thousands of family members takes minutes: the command
    line shows a progress line (the library reports through a callback, never prints)."""
    from hrm_opt.apps.batch.cli import PROGRESS_FROM, _planning_progress

    progress = _planning_progress(quiet=False)
    for done in range(1, 11):
        progress("generating family:cylinders?n=10", done, 10)  # small: no line
    total = PROGRESS_FROM * 5
    for done in range(1, total + 1):
        progress("generating family:plates?n=1000", done, total)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 10
    assert err[-1] == f"planning: generating family:plates?n=1000: {total}/{total} problems"
    quiet = _planning_progress(quiet=True)
    quiet("checking the problems", total, total)
    assert capsys.readouterr().err == ""


def test_a_reach_problem_is_stored_and_reported(tmp_path, capsys):
    """A reach run is stored like a scan run: its status, clearance and the per-target
    outcomes in the result; the report groups it by method."""
    db = tmp_path / "reach.sqlite"
    args = ["reach_rows", "--methods", "qp,auto", "--db", db, "--workers", "1", "--quiet"]
    assert main("batch", *args) in (0, 1)
    with ResultStore(db, readonly=True) as store:
        got = {r["method"]: r for r in store.rows()}
        assert set(got) == {"qp", "auto"}
        for row in got.values():
            assert row["status"] == "success", row["message"]
            assert row["min_clearance_m"] >= 0.005
            result = Result.from_dict(store.result(row["id"]))
            assert len(result.points) == 50 and all(p.success for p in result.points)
            assert result.q.shape == (50, 16)
    capsys.readouterr()
    assert main("report", db) == 0
    out = capsys.readouterr().out
    assert "qp" in out and "auto" in out and "100.0%" in out


def test_no_side_files_are_left_after_a_clean_finish(tmp_path, capsys):
    """SQLite's ``-wal`` and ``-shm`` files go when the batch and the report end (a
    read-only connection leaves them; the store checkpoints them away), and nothing
    stored changes."""
    db = tmp_path / "w.sqlite"
    side = [tmp_path / "w.sqlite-wal", tmp_path / "w.sqlite-shm"]
    args = ["paper_sine", "--methods", "geometric", "--db", db, "--workers", "1", "--quiet"]
    assert main("batch", *args) == 0
    assert not any(p.exists() for p in side)
    with ResultStore(db, readonly=True) as store:
        rows = store.rows()
        assert any(p.exists() for p in side)  # a reader needs them while it reads
    assert not any(p.exists() for p in side)
    assert main("report", db) == 0
    assert not any(p.exists() for p in side)
    with ResultStore(db, readonly=True) as store:
        assert store.rows() == rows
    capsys.readouterr()


def test_the_report_breaks_outcomes_down_by_status(tmp_path, capsys):
    """Each group lists its runs per status, as the batch's own summary line does, and
    ``--group-by method,status`` splits by status."""
    db = tmp_path / "o.sqlite"
    args = ["paper_cylinders", "s_slot", "--methods", "geometric,inflation", "--db", db,
            "--workers", "1", "--quiet"]  # fmt: skip
    main("batch", *args)
    capsys.readouterr()
    assert main("report", db) == 0
    out = capsys.readouterr().out
    lines = {
        ln.split()[0]: ln for ln in out.splitlines() if ln.startswith(("geometric", "inflation"))
    }
    assert lines["inflation"].endswith("collision 2")
    assert lines["geometric"].endswith("failed 1, success 1")
    assert main("report", db, "--group-by", "method,status") == 0
    out = capsys.readouterr().out
    rows = [ln.split()[:3] for ln in out.splitlines() if ln.startswith(("geometric", "inflation"))]
    assert sorted(rows) == [["geometric", "failed", "1"], ["geometric", "success", "1"],
                            ["inflation", "collision", "2"]]  # fmt: skip
