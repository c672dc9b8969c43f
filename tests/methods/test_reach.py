"""Reach methods: every target solved, screened or refused, and certified at the margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.certify.certifier import Certifier, certify_reach
from hrm_opt.methods import available_methods, solve
from hrm_opt.methods.reach.runner import ReachOptions, run_reach
from hrm_opt.methods.scan.ik import IkResult
from hrm_opt.problem.problem import parse_problem
from hrm_opt.result import Result, Status

HEAD = """
name = "r"
[robot]
urdf = "models/urdf/hrm16.urdf"
"""

POST = """
[[obstacles]]
type = "cylinder"
name = "post"
center = [0.55, 0.22, 0.0]
axis = [0, 0, 1]
radius = 0.03
length = 0.6
"""

#: reachable from the straight arm, beside the post (the start is free)
TARGETS = "targets = [[0.85, 0.1, 0.1], [0.8, -0.2, 0.0], [0.9, 0.05, -0.15]]\n"


def _problem(task: str, obstacles: str = POST):
    return parse_problem(HEAD + obstacles + '[task]\nkind = "reach"\n' + task, source="r.toml")


def test_reach_methods_are_registered():
    assert set(available_methods("reach")) == {"nlp", "qp", "heuristic", "auto"}


@pytest.mark.parametrize("method", ["nlp", "qp", "heuristic"])
@pytest.mark.parametrize("obstacles", ["", POST], ids=["free", "post"])
def test_every_method_reaches_every_target_certified(method, obstacles):
    p = _problem(TARGETS, obstacles)
    r = solve(p, method)
    assert r.status == Status.SUCCESS, r.message
    assert r.message.startswith("reached 3 / 3 targets (margin 5.0 mm kept)")
    assert r.q.shape == (3, p.robot.nq) and np.all(np.isfinite(r.q))
    assert [pt.status for pt in r.points] == [Status.SUCCESS] * 3
    ref = Certifier(p, broad_phase=False)
    for pt, q in zip(r.points, r.q, strict=True):
        assert pt.position_error_m <= 1e-3 and pt.iterations > 0 and pt.time_s > 0
        tip = p.robot.nodes(q)[-1]
        assert np.linalg.norm(tip - p.task.targets[pt.index]) == pytest.approx(pt.position_error_m)
        if obstacles:  # the reported clearance and pair are the certifier's
            d, k, _, _ = ref.clearances(q)
            assert pt.clearance_m == pytest.approx(d, abs=1e-9) and d >= 0.005
            assert pt.clearance_obstacle == "post" and pt.clearance_link == ref.pair_names(k)[0]
        else:
            assert pt.clearance_m == math.inf
    assert r.certificate["passed"] and r.min_clearance_m == min(pt.clearance_m for pt in r.points)


def test_axes_are_held_within_the_tolerance():
    p = _problem(TARGETS + "axes = [[1, 0, 0], [1, 0, 0], [1, 0, -0.3]]\n", "")
    r = solve(p, "nlp")
    assert r.success, r.message
    for pt in r.points:
        assert pt.axis_error_deg <= p.task.axis_tolerance_deg


def test_unreachable_targets_are_infeasible_before_any_solve(monkeypatch):
    """Inside the post and beyond the arm: INFEASIBLE with the reason, no solve tried."""
    from hrm_opt.methods.scan.nlp_ik import NlpIk

    tried = []
    solve_one = NlpIk.solve
    monkeypatch.setattr(
        NlpIk, "solve", lambda self, t, a, q: tried.append(t) or solve_one(self, t, a, q)
    )
    p = _problem("targets = [[0.55, 0.22, 0.0], [0.85, 0.1, 0.1], [1.5, 0.0, 0.0]]\n")
    r = solve(p, "nlp")
    st = [pt.status for pt in r.points]
    assert st == [Status.INFEASIBLE, Status.SUCCESS, Status.INFEASIBLE]
    assert r.points[0].message.startswith("inside obstacle 'post'")
    assert r.points[2].message.startswith("out of reach")
    assert len(tried) == 1 and np.allclose(tried[0], [0.85, 0.1, 0.1])
    assert r.status == Status.INFEASIBLE and not r.success  # every miss ruled out
    assert r.message.startswith("reached 1 / 3 targets")
    assert np.all(np.isnan(r.q[[0, 2]])) and np.all(np.isfinite(r.q[1]))
    only = solve(_problem("targets = [[1.5, 0.0, 0.0]]\n"), "nlp")
    assert only.status == Status.INFEASIBLE


class _Fixed:
    """A point solver that returns given configurations (and records its starts)."""

    build_time_s = 0.0

    def __init__(self, qs):
        self.qs, self.starts = list(qs), []

    def solve(self, target, axis, q_prev):
        self.starts.append(np.array(q_prev))
        q = self.qs.pop(0)
        return IkResult(q, Status.SUCCESS, 0.0, 0.0, 1, 1e-3, "fixed")


def _tip_target_problem(qs, extra: str = "", obstacles: str = POST):
    """A problem whose targets are the tips of ``qs`` (so only clearance can fail)."""
    robot = _problem(TARGETS).robot
    tips = [robot.nodes(q)[-1].round(12).tolist() for q in qs]
    return _problem(f"targets = {tips}\n" + extra, obstacles)


def _q(robot, **angles):
    q = robot.neutral()
    for i, v in angles.items():
        q[int(i[1:])] = v
    return q


def test_no_success_without_the_margin():
    """A solver's configuration that comes closer than the margin is not a success."""
    robot = _problem(TARGETS).robot
    near = _q(robot, j0=0.24)  # the straight arm turned towards the post: ~2.5 mm
    far = _q(robot, j0=-0.4)
    p = _tip_target_problem([near, far])
    d_near = Certifier(p).clearances(near)[0]
    assert 0.0 < d_near < 0.005  # the premise: clear, but closer than the margin
    solver = _Fixed([near, far])
    r = run_reach(p, "fixed", lambda prob, o: solver, ReachOptions())
    assert [pt.status for pt in r.points] == [Status.COLLISION, Status.SUCCESS]
    assert "clearance" in r.points[0].message and "margin 5.00 mm" in r.points[0].message
    assert r.status == Status.COLLISION and r.message.startswith("reached 1 / 2 targets")


def test_sequence_starts_from_the_previous_solution_and_certifies_the_moves():
    robot = _problem(TARGETS).robot
    a, b = _q(robot, j0=-0.4), _q(robot, j0=0.8)  # the move a -> b sweeps through the post
    for q in (a, b):
        assert Certifier(_problem(TARGETS)).clearances(q)[0] > 0.005
    independent = _tip_target_problem([a, b])
    s1 = _Fixed([a, b])
    r1 = run_reach(independent, "fixed", lambda prob, o: s1, ReachOptions())
    assert r1.success, r1.message
    assert all(np.array_equal(s, robot.neutral()) for s in s1.starts)
    chained = _tip_target_problem([a, b], "sequence = true\n")
    s2 = _Fixed([a, b])
    r2 = run_reach(chained, "fixed", lambda prob, o: s2, ReachOptions())
    assert np.array_equal(s2.starts[1], a)
    assert [pt.status for pt in r2.points] == [Status.SUCCESS, Status.COLLISION]
    assert "the move from target 0" in r2.points[1].message
    cert = certify_reach(chained, np.array([a, b]))
    assert not cert.passed and cert.extra["move_clearance_m"][1] < 0.005
    assert cert.clearance_at == 0.5


def test_sequence_with_nlp_changes_the_joints_least():
    p = _problem(TARGETS + "sequence = true\n")
    r = solve(p, "nlp")
    assert r.success, r.message
    apart = solve(_problem(TARGETS), "nlp")
    assert r.metrics["joint_motion_rad"] <= apart.metrics["joint_motion_rad"] + 1e-9


def test_a_colliding_start_is_accepted():
    """The straight arm through the post: no bad-input refusal; each target's outcome is
    a status (nlp pushes the links out of the post)."""
    post = POST.replace("[0.55, 0.22, 0.0]", "[0.55, 0.0, 0.0]")
    p = _problem("targets = [[0.85, 0.15, 0.1]]\n", post)
    assert Certifier(p).clearances(p.task.start)[0] < 0
    for method in ("nlp", "qp", "heuristic"):
        r = solve(p, method)
        assert r.status != Status.ERROR and len(r.points) == 1, r.message
    assert solve(p, "nlp").success


def test_the_result_round_trips_through_json():
    r = solve(_problem(TARGETS), "nlp")
    back = Result.from_dict(__import__("json").loads(r.to_json()))
    assert [pt.to_dict() for pt in back.points] == [pt.to_dict() for pt in r.points]
    assert back.points[0].clearance_obstacle == "post"
    assert np.allclose(back.q, r.q)


class _Outcome:
    """A point solver with a fixed verdict (and a count of its calls)."""

    build_time_s = 0.0

    def __init__(self, ok: bool):
        self.ok, self.calls = ok, 0

    def solve(self, target, axis, q_prev):
        self.calls += 1
        st = Status.SUCCESS if self.ok else Status.FAILED
        return IkResult(
            np.array(q_prev), st, 0.0 if self.ok else 0.1, 0.0, 7, 1e-3, f"ok={self.ok}"
        )


def test_auto_falls_back_to_the_next_solver_only_on_a_miss():
    from hrm_opt.methods.reach.methods import FirstSuccess

    first, second = _Outcome(True), _Outcome(True)
    r = FirstSuccess([("a", first), ("b", second)]).solve(np.zeros(3), np.ones(3), np.zeros(4))
    assert r.success and (first.calls, second.calls) == (1, 0) and r.iterations == 7
    miss, second = _Outcome(False), _Outcome(True)
    r = FirstSuccess([("a", miss), ("b", second)]).solve(np.zeros(3), np.ones(3), np.zeros(4))
    assert r.success and second.calls == 1 and r.iterations == 14
    assert r.message == "a missed (ok=False); ok=True"
    both = FirstSuccess([("a", _Outcome(False)), ("b", _Outcome(False))])
    assert not both.solve(np.zeros(3), np.ones(3), np.zeros(4)).success


def test_auto_reaches_every_target_certified():
    r = solve(_problem(TARGETS), "auto")
    assert r.success and r.message.startswith("reached 3 / 3 targets"), r.message
    assert all(pt.clearance_m >= 0.005 for pt in r.points)


def test_a_reach_result_is_not_timed():
    from hrm_opt.timing.parametrize import time_parametrize

    p = _problem(TARGETS)
    r = solve(p, "qp")
    assert r.success, r.message
    timed = time_parametrize(p, r)
    assert timed.status == Status.FAILED and "one configuration per target" in timed.message


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_the_point_time_limit_ends_a_target_as_a_failure(method):
    """A time limit too short for any solve: every target ends FAILED with the limit in
    its message (the QP steps, IPOPT and the restarts all stop), nothing raises."""
    p = _problem(TARGETS)
    r = solve(p, method, options={"point_time_limit": 1e-4})
    assert r.status == Status.FAILED
    assert [pt.status for pt in r.points] == [Status.FAILED] * 3
    for pt in r.points:
        assert "time limit" in pt.message.lower() or "walltime" in pt.message.lower(), pt.message


@pytest.mark.slow
def test_no_reported_success_without_the_margin_over_200_targets():
    """Four generated rows problems (50 targets each, the straight start through a post):
    every target reported a success keeps the margin by the reference certifier (every
    pair, Pinocchio at every sample), and the tip tolerance."""
    import hrm_opt

    problems = hrm_opt.family_problems("family:rows?n=4&seed=7")
    checked = 0
    for p in problems:
        r = solve(p, "qp")
        ref = Certifier(p, broad_phase=False)
        for pt, q in zip(r.points, r.q, strict=True):
            checked += 1
            if pt.success:
                assert ref.clearances(q)[0] >= p.task.margin, (p.name, pt.index)
                tip = p.robot.nodes(q)[-1]
                assert np.linalg.norm(tip - p.task.targets[pt.index]) <= p.task.tolerance
        assert r.success == all(pt.success for pt in r.points)
    assert checked >= 200
