"""An internal error (a bug, a native failure) on the command line and in a batch: a
result of status ``error`` with its traceback kept, or the traceback itself under
``HRM_OPT_DEBUG=1`` (:func:`hrm_opt.solve`)."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys

import pytest

from ..conftest import ROOT

SINE = str(ROOT / "problems" / "paper_sine.toml")
#: tests.plugins.crash_method.MESSAGE (not imported: importing registers the method here)
MESSAGE = "deliberate crash in solve_crash"


def run_cli(*args: str, cwd, debug: bool) -> subprocess.CompletedProcess:
    """``python -m hrm_opt ARGS`` with the ``crash`` plugin, with or without HRM_OPT_DEBUG."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HRM_OPT_DEBUG")}
    env["PYTHONPATH"] = str(ROOT)
    env["HRM_OPT_METHODS"] = "tests.plugins.crash_method"
    if debug:
        env["HRM_OPT_DEBUG"] = "1"
    return subprocess.run(
        [sys.executable, "-m", "hrm_opt", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=env,
    )


def test_cli_solve_reports_an_internal_error_as_a_result(tmp_path):
    out = tmp_path / "r.json"
    proc = run_cli("solve", SINE, "--method", "crash", "--json", str(out), cwd=tmp_path,
                   debug=False)  # fmt: skip
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "status       error" in proc.stdout
    assert f"internal error: RuntimeError: {MESSAGE}" in proc.stdout
    assert "Traceback" not in proc.stderr + proc.stdout
    saved = json.loads(out.read_text())
    assert saved["status"] == "error" and "in solve_crash" in saved["stats"]["traceback"]


def test_cli_solve_shows_the_traceback_under_hrm_opt_debug(tmp_path):
    proc = run_cli("solve", SINE, "--method", "crash", cwd=tmp_path, debug=True)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback (most recent call last)" in proc.stderr
    assert "in solve_crash" in proc.stderr
    assert proc.stderr.rstrip().endswith(f"RuntimeError: {MESSAGE}")


@pytest.mark.parametrize("debug", [False, True])
def test_batch_stores_an_internal_error_as_an_error_row(tmp_path, debug):
    db = tmp_path / "r.sqlite"
    proc = run_cli("batch", SINE, "--methods", "crash", "--db", str(db), "--quiet",
                   cwd=tmp_path, debug=debug)  # fmt: skip
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    with sqlite3.connect(db) as c:
        rows = c.execute("SELECT status, message, stats_json FROM runs").fetchall()
    assert [r[:2] for r in rows] == [("error", f"internal error: RuntimeError: {MESSAGE}")]
    assert "in solve_crash" in json.loads(rows[0][2])["traceback"]  # kept for the post-mortem
