"""Every method on the same problems, through the same certifier."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods import available_methods, solve
from hrm_opt.methods.base import PathPlan, finish_traverse
from hrm_opt.problem.problem import load_problem, parse_problem
from hrm_opt.result import Result, Status

from ..conftest import ROOT


@pytest.fixture(scope="module")
def cylinders():
    return load_problem(ROOT / "problems" / "paper_cylinders.toml")


@pytest.fixture(scope="module")
def results(cylinders):
    return {m: solve(cylinders, m) for m in available_methods()}


def test_every_result_is_certified(results):
    for method, r in results.items():
        assert isinstance(r, Result)
        if r.nodes is not None:
            assert r.certificate is not None, method
        if r.success:
            cert = r.certificate
            assert cert["passed"] and cert["min_clearance_m"] >= 0, method
            assert r.min_clearance_m == cert["min_clearance_m"]
            assert cert["tip_error_m"] <= 0.005


def test_paper_claims_on_paper_cylinders(results):
    assert not results["inflation"].success
    assert results["inflation"].message  # it says why
    assert not results["pipeline"].success
    geo = results["geometric"]
    assert geo.success and geo.min_clearance_m >= 0
    for m in ("nlp", "sqp"):
        assert results[m].success, results[m].message
        # optimised paths are no longer than the geometric rules' path
        assert results[m].path_length_m <= geo.path_length_m + 1e-6


def test_solver_statistics_reported(results):
    nlp, sqp = results["nlp"].stats, results["sqp"].stats
    assert nlp["solver"] == "ipopt" and nlp["iterations"] > 0 and "solver_status" in nlp
    assert sqp["qp_count"] > 0 and sqp["solver"] == "sqp/daqp+piqp"  # the measured defaults
    for s in (nlp, sqp):
        assert s["constraint_violation"] <= 1e-5
        assert s["solver_time_s"] >= 0 and s["python_time_s"] >= 0


def test_injected_colliding_path_is_caught(cylinders):
    robot = cylinders.robot
    start = robot.nodes(robot.neutral())[-1]
    # straight through post_a0
    path = discretize(np.array([start, cylinders.task.goal]), robot.link_length)
    result = finish_traverse(cylinders, "fake", PathPlan(path, Status.SUCCESS, "trust me"))
    assert result.status == Status.COLLISION
    assert not result.success
    assert "post_a0" in result.message


INFEASIBLE = """
name = "walled"
[robot]
urdf = "models/urdf/hrm18.urdf"
[[obstacles]]
type = "box"
name = "wall"
center = [1.5, 0.0, 0.0]
size = [0.05, 1.2, 1.2]
[[obstacles]]
type = "box"
name = "slot_top"
center = [1.5, 0.0, 0.67]
size = [0.05, 1.2, 0.1]
[task]
kind = "traverse"
goal = [1.85, 0.0, 0.0]
[task.reference]
kind = "waypoints"
points = [[1.45, 0.0, 0.0], [1.55, 0.0, 0.0]]
"""


@pytest.mark.parametrize("method", ["geometric", "nlp", "sqp"])
def test_walled_goal_fails_cleanly(method):
    problem = parse_problem(INFEASIBLE, "walled.toml")
    r = solve(problem, method, options={"max_iterations": 60} if method != "geometric" else None)
    assert not r.success
    assert r.status in (Status.INFEASIBLE, Status.FAILED, Status.COLLISION)
    assert r.message
    if method in ("nlp", "sqp") and r.status != Status.COLLISION:
        assert "wall" in r.message  # the binding constraint is named


def test_bad_options_are_rejected(cylinders):
    with pytest.raises(BadInputError, match="methods.nlp.bogus"):
        solve(cylinders, "nlp", options={"bogus": 1})
    with pytest.raises(BadInputError, match="qp_solver"):
        solve(cylinders, "sqp", options={"qp_solver": "nope"})
    with pytest.raises(BadInputError, match="unknown method"):
        solve(cylinders, "magic")


def test_nan_iterate_is_reported():
    from hrm_opt.methods.traverse.path_problem import plan_from_solution

    class _Po:
        pass

    plan = plan_from_solution(
        None,
        _Po(),
        {"x": np.full(3, np.nan), "p": None, "active": np.zeros(0, bool), "nan": True,
         "statuses": ["ok", "NaN in the iterate"]},
        None, None, {}, {}, "IPOPT", 0.0,
    )  # fmt: skip
    assert plan.status == Status.FAILED and "NaN" in plan.message


@pytest.mark.parametrize("solver", ["proxqp", "clarabel"])
def test_other_qp_backends(cylinders, solver):
    import qpsolvers

    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"{solver} not installed")
    r = solve(cylinders, "sqp", options={"qp_solver": solver})
    assert r.success, r.message


SHIPPED = sorted(p.stem for p in (ROOT / "problems").glob("*.toml"))


# paper_cylinders and blade_scan_vertical have their own tests (test_methods, test_scan)
@pytest.mark.slow
@pytest.mark.parametrize(
    "name", [n for n in SHIPPED if n not in ("paper_cylinders", "blade_scan_vertical")]
)
def test_every_method_on_every_shipped_problem_is_certified(name):
    """No method claims success that the certifier does not confirm, on any problem."""
    problem = load_problem(ROOT / "problems" / f"{name}.toml")
    traverse = problem.task.kind == "traverse"
    for method in available_methods(problem.task.kind):
        limit = traverse and method in ("nlp", "sqp")
        r = solve(problem, method, options={"time_limit": 20.0} if limit else None)
        assert r.status in set(Status), (name, method)
        assert r.message, (name, method)
        if r.nodes is not None:
            assert r.certificate is not None, (name, method)
        if r.success:
            assert r.certificate["passed"], (name, method)
            assert r.min_clearance_m >= 0, (name, method)
        elif r.certificate is not None and r.status == Status.COLLISION:
            assert r.certificate["min_clearance_m"] < 0, (name, method)


# ---------------------------------------------------------------- internal errors
@pytest.fixture
def crash():
    """The plugin method ``crash`` (always raises), registered for one test."""
    from hrm_opt.methods.registry import available_methods, register_method, unregister_method

    from ..plugins import crash_method

    m = crash_method.CRASH
    if "crash" not in available_methods("traverse"):  # imported before, since unregistered
        register_method(m.name, m.kind, m.options, m.solve, color=m.color, summary=m.summary)
    yield crash_method
    unregister_method("crash", "traverse")


def test_internal_error_is_an_error_result_with_its_traceback(crash, monkeypatch):
    monkeypatch.delenv("HRM_OPT_DEBUG", raising=False)
    problem = load_problem(ROOT / "problems" / "paper_sine.toml")
    r = solve(problem, "crash")
    assert r.status == Status.ERROR and not r.success
    assert r.message == f"internal error: RuntimeError: {crash.MESSAGE}"
    tb = r.stats["traceback"]
    assert tb.startswith("Traceback (most recent call last)")
    assert "in solve_crash" in tb and tb.rstrip().endswith(f"RuntimeError: {crash.MESSAGE}")
    assert r.to_dict()["stats"]["traceback"] == tb  # stored with the result
    assert r.timings["total_s"] >= 0


@pytest.mark.parametrize("value", ["1", "yes"])
def test_internal_error_is_raised_under_hrm_opt_debug(crash, monkeypatch, value):
    monkeypatch.setenv("HRM_OPT_DEBUG", value)
    problem = load_problem(ROOT / "problems" / "paper_sine.toml")
    with pytest.raises(RuntimeError, match=crash.MESSAGE):
        solve(problem, "crash")


def test_the_suite_runs_with_hrm_opt_debug():
    import os

    from hrm_opt.methods.solve import debugging

    assert os.environ.get("HRM_OPT_DEBUG") == "1" and debugging()
