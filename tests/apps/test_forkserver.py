"""The fork server of batch runs: a forked run gives what a new interpreter gives, takes the
caller's current environment and folder, and nothing outlives the server."""

from __future__ import annotations

import os
import shutil
import signal
import time

import pytest

from hrm_opt.apps.batch import executors
from hrm_opt.apps.batch.forkserver import START_ENV, ForkServer
from hrm_opt.apps.batch.plan import collect_problems, plan_batch

from ..conftest import ROOT

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")

SINE = str(ROOT / "problems" / "paper_sine.toml")


def spec(method="geometric", seed=0) -> dict:
    plan = plan_batch(collect_problems([SINE]), [method], [seed], [])
    return plan.runs[0].to_worker()


def comparable(outcome: dict) -> dict:
    r = dict(outcome["result"])
    for key in ("timings", "solve_time_s", "stats"):
        r.pop(key, None)
    r["certificate"] = {k: v for k, v in r["certificate"].items() if k != "time_s"}
    return r


def test_forked_run_equals_a_new_interpreter(monkeypatch):
    s = spec()
    forked = executors.run_in_subprocess(s, timeout=120)
    monkeypatch.setenv(START_ENV, "exec")
    assert executors.fork_server() is None
    fresh = executors.run_in_subprocess(s, timeout=120)
    assert forked["result"]["status"] == "success"
    assert comparable(forked) == comparable(fresh)
    assert forked["versions"] == fresh["versions"]


def test_child_takes_the_callers_environment_and_folder(tmp_path, monkeypatch):
    server = ForkServer()
    try:
        server.start(spec()).event.wait(60)  # the server is running before the change
        monkeypatch.setenv(executors.FAULT_ENV, "exit:geometric")
        w = server.start(spec())
        assert w.event.wait(60)
        assert os.WIFEXITED(w.status) and os.WEXITSTATUS(w.status) == 3
        # a relative path in the caller's folder is found by the child
        monkeypatch.delenv(executors.FAULT_ENV)
        monkeypatch.chdir(tmp_path)
        w = server.start(spec())
        assert w.event.wait(60) and os.WEXITSTATUS(w.status) == 0
        assert os.path.exists(w.result)
    finally:
        server.close()


def test_nothing_outlives_the_server(monkeypatch):
    server = ForkServer()
    monkeypatch.setenv(executors.FAULT_ENV, "sleep:geometric")
    w = server.start(spec())
    folder = os.path.dirname(w.log)
    assert os.path.isdir(folder)
    os.kill(w.pid, 0)  # running
    server.close()  # as when the batch process ends: the server's stdin closes
    assert_gone(w.pid)
    assert not os.path.exists(folder)


def assert_gone(pid: int, within_s: float = 10.0) -> None:
    """The process ``pid`` ends within ``within_s`` (else it is killed and the test fails)."""
    t_end = time.monotonic() + within_s
    while time.monotonic() < t_end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    pytest.fail(f"the run (pid {pid}) outlived its fork server")


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_a_dead_server_is_a_lost_run_then_a_new_server(monkeypatch):
    server = ForkServer()
    try:
        monkeypatch.setenv(executors.FAULT_ENV, "sleep:geometric")
        w = server.start(spec())
        server._proc.kill()  # at once: the child may not have armed its death signal yet
        assert w.event.wait(30) and w.status is None and "died" in w.error
        assert_gone(w.pid)
        shutil.rmtree(os.path.dirname(w.log), ignore_errors=True)  # a killed server's folder
        monkeypatch.delenv(executors.FAULT_ENV)
        w = server.start(spec())  # a new server starts
        assert w.event.wait(60) and os.WEXITSTATUS(w.status) == 0
    finally:
        server.close()
