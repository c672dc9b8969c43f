"""Scan problems: loading, the three IK methods, the scan certifier."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.certify.certifier import certify_scan
from hrm_opt.exceptions import BadInputError
from hrm_opt.methods import available_methods, solve
from hrm_opt.problem.problem import load_problem, parse_problem
from hrm_opt.result import Status

from ..conftest import ROOT

VERTICAL = ROOT / "problems" / "blade_scan_vertical.toml"


@pytest.fixture(scope="module")
def vertical():
    return load_problem(VERTICAL)


@pytest.fixture(scope="module")
def results(vertical):
    return {m: solve(vertical, m) for m in available_methods("scan")}


def test_scan_problem_loads(vertical):
    task = vertical.task
    assert task.kind == "scan" and len(task.path) == 65
    assert task.confined_joints == 4
    lim = np.degrees(task.bend_limits(vertical.robot))
    assert np.allclose(lim[:4], 30.0) and np.allclose(lim[4:], 45.0)
    assert np.allclose(np.linalg.norm(task.path.axes, axis=1), 1.0)


@pytest.mark.slow  # 4-8 s: the full suite runs it, make test-fast does not
def test_every_scan_method_is_certified(results):
    for method, r in results.items():
        assert r.certificate is not None, method
        if r.success:
            assert r.certificate["passed"] and r.min_clearance_m >= 0, method
            assert r.metrics["position_error_max_m"] <= 1e-3, method


def test_optimised_ik_move_the_confined_joints_less(results):
    h, n, q = results["heuristic"], results["nlp"], results["qp"]
    assert n.success and q.success, (n.message, q.message)
    if h.success:
        half = 0.5 * h.metrics["joint_motion_confined_rad"]
        assert n.metrics["joint_motion_confined_rad"] <= half
        assert q.metrics["joint_motion_confined_rad"] <= half


def test_certifier_catches_a_colliding_scan(vertical, results):
    qs = np.array(results["nlp"].q, dtype=float)
    bad = qs.copy()
    bad[10, 12:] += 0.8  # swing the distal joints into the blade
    cert = certify_scan(vertical, bad)
    assert not cert.passed
    assert any("collision" in f or "tip error" in f for f in cert.failures)


@pytest.mark.slow  # 11 s
def test_unsolved_points_are_reported(vertical):
    r = solve(vertical, "qp", options={"max_iterations": 1})
    assert r.status != Status.SUCCESS
    assert "not reached" in r.message and "point" in r.message


def _scan_text(scan: str, task_extra: str = "") -> str:
    text = VERTICAL.read_text()
    head, _, _ = text.partition("[task.scan]")
    return head.replace("[task]\n", "[task]\n" + task_extra) + "[task.scan]\n" + scan


@pytest.mark.parametrize(
    ("scan", "extra", "field"),
    [
        ('mode = "vertical"\n', "", "task.scan"),
        ('mode = "sideways"\n', "", "task.scan.mode"),
        (
            'mode = "surround"\ndamage_point = [1.374, -0.002, -0.248]\nradius = 0.03\n'
            "standoff = -0.07\n",
            "",
            "task.scan.standoff",
        ),
        (
            'mode = "surround"\ndamage_point = [nan, 0.0, 0.0]\nradius = 0.03\nstandoff = 0.07\n',
            "",
            "task.scan.damage_point",
        ),
    ],
)
def test_bad_scan_specs_are_rejected(scan, extra, field):
    with pytest.raises(BadInputError) as exc:
        parse_problem(_scan_text(scan, extra), source="x.toml", base_dir=VERTICAL.parent)
    assert exc.value.field.startswith(field), exc.value.field


def test_scan_needs_a_known_mesh_target():
    text = VERTICAL.read_text().replace('target = "blade_0"', 'target = "blade_9"')
    with pytest.raises(BadInputError, match="blade_9"):
        parse_problem(text, source="x.toml", base_dir=VERTICAL.parent)


def test_traverse_methods_are_not_scan_methods(vertical):
    with pytest.raises(BadInputError, match="scan"):
        solve(vertical, "geometric")


def test_every_scan_point_has_an_outcome_that_survives_json(results):
    from hrm_opt.result import Result

    for method, r in results.items():
        assert len(r.points) == 65, method
        assert [p.index for p in r.points] == list(range(65))
        solved = np.all(np.isfinite(r.q), axis=1)
        for p, ok in zip(r.points, solved, strict=True):
            assert p.success == bool(ok), (method, p)
            if ok:  # the certifier's own tip error at that point
                assert p.position_error_m <= 1e-3
        back = Result.from_dict(r.to_dict())
        assert [(p.index, p.status, p.message) for p in back.points] == [
            (p.index, p.status, p.message) for p in r.points
        ]
        assert back.points[0].position_error_m == pytest.approx(r.points[0].position_error_m)


def test_scan_certificate_status_is_the_status_enum(vertical, results):
    from hrm_opt.certify.certifier import certify_scan

    cert = certify_scan(vertical, np.array(results["qp"].q, dtype=float))
    assert cert.status is Status.SUCCESS and cert.success and cert.message == "certified"
    assert cert.to_dict()["status"] == "success"
