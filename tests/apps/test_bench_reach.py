"""The bench's reach section and its peers (Drake, pink): optional, never required.

The peers come with the ``bench`` extra only; without them the section says how to
install them and the tests that need them skip.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hrm_opt.apps import bench, peers
from hrm_opt.exceptions import BadInputError


def test_missing_peer_is_reported_not_raised(monkeypatch):
    monkeypatch.setattr(peers.importlib.util, "find_spec", lambda name: None)
    assert peers.peer_status("drake") == peers.INSTALL_HINT
    assert peers.peer_status("pink") == "not installed (pip install 'hrm-opt[bench]')"
    # the section still runs (no reach method and no problem solved here: fast)
    monkeypatch.setattr("hrm_opt.methods.registry.available_methods", lambda kind: [])
    monkeypatch.setattr(bench, "_reach_problems", lambda quick: [])
    rows = bench.bench_reach(3, ("drake", "pink"))
    names = [m.name for m in rows]
    assert names == [
        "no reach method registered",
        f"drake: {peers.INSTALL_HINT}",
        f"pink: {peers.INSTALL_HINT}",
    ]
    text = bench.format_report(
        {
            "machine": {
                "python": "3", "machine": "x", "cpus": 2, "numpy": "2", "pinocchio": "3",
                "coal": "3", "casadi": "3", "repeats": 3, "drake": peers.INSTALL_HINT,
            },
            "measurements": [m.__dict__ | {"met": None} for m in rows],
        }
    )  # fmt: skip
    assert "drake not installed (pip install 'hrm-opt[bench]')" in text


def test_unknown_peer_is_refused():
    with pytest.raises(BadInputError, match="unknown peer 'moveit'"):
        bench.run_benchmarks(("reach",), quick=True, peers=("moveit",))


def test_reach_is_not_in_the_default_run():
    assert "reach" in bench.SECTIONS and "reach" not in bench.DEFAULT_SECTIONS


def test_cli_peer_needs_the_reach_section():
    proc = subprocess.run(
        [sys.executable, "-m", "hrm_opt.apps.cli", "bench", "--only", "kinematics", "--peer",
         "drake"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "--peer" in proc.stderr and "--only reach" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def _rows_problem():
    """A 3-target rows problem with its witnesses, whatever the state of the reach parser."""
    from hrm_opt.problem.families import rows_member
    from hrm_opt.problem.problem import parse_problem

    member = rows_member(0, rows=2, targets=3)
    try:
        return parse_problem(member.text, source="rows-test"), member
    except BadInputError:
        pytest.skip("the reach task kind is not in this tree")


def test_drake_joint_order_and_fk_agree_with_ours():
    pytest.importorskip("pydrake")
    problem, member = _rows_problem()
    peer = peers.DrakeReach(problem)
    robot = problem.robot
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.random_configuration(rng)
        assert np.allclose(peer.to_hrm(peer.to_drake(q)), q)
        assert np.allclose(peer.tip(q), robot.nodes(q)[-1], atol=1e-12)
    # from its witness, Drake's answer is certified at the margin
    from hrm_opt.certify import Certifier

    cert = Certifier(problem, margin=problem.task.margin)
    q, ok, _ = peer.solve(member.targets[0], member.witness[0])
    c = cert.check(q[None], goal=member.targets[0], goal_tolerance=problem.task.tolerance)
    assert ok and c.passed, c.message


def test_pink_reaches_table_iii_targets():
    pytest.importorskip("pink")
    (row,) = peers.pink_table_iii(n_targets=3, tolerances=(1e-3,))
    assert row["success_rate"] == 1.0 and row["iterations_median"] >= 1
