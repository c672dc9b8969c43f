"""Every method on the same problems, through the same certifier."""

from __future__ import annotations

import functools
import math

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

S, C, F, I = Status.SUCCESS, Status.COLLISION, Status.FAILED, Status.INFEASIBLE
INF = math.inf

#: The expected outcome of every shipped problem x method: status, the certified smallest
#: clearance [m] (None: nothing to certify; inf: no obstacles) and a fragment of the
#: message. Recorded with these options on the runs that tests/data/golden.json (made by
#: scripts/golden.py) holds as well - the same statuses; clearances moved by a few um
#: since that file was recorded. A change here is a change of behaviour: say why.
EXPECTED = {
    "blade_row/geometric": (S, 0.028102496759066647, "Algorithm 1: 0 node update(s)"),
    "blade_row/inflation": (S, 0.028102496759066647, "planned among obstacles inflated by 50.0 mm"),
    "blade_row/nlp": (S, 0.029185765715235998, "IPOPT: Solve_Succeeded"),
    "blade_row/pipeline": (S, 0.028102496759066647, "pipeline of radius 62.5 mm is clear"),
    "blade_row/sqp": (S, 0.029185099836033457, "SQP: converged"),
    "blade_row/receding": (S, 0.029185099835814604, "38 windows re-optimised"),
    # the blades as point clouds seen from the entry side (issue 17): the known hub binds
    "blade_row_pointcloud/geometric": (S, 0.028102496759066647, "Algorithm 1: 0 node update(s)"),
    "blade_row_pointcloud/inflation": (S, 0.028102496759066647, "planned among obstacles inflated"),
    "blade_row_pointcloud/nlp": (S, 0.029185114469502893, "IPOPT: Solve_Succeeded"),
    "blade_row_pointcloud/pipeline": (S, 0.028102496759066647, "radius 62.5 mm is clear"),
    "blade_row_pointcloud/sqp": (S, 0.02918507164376287, "SQP: converged"),
    "blade_row_pointcloud/receding": (S, 0.029185119738034573, "38 windows re-optimised"),
    # the stall window restarts when the wrist cones come to overlap (issue 18): all 25
    "blade_scan_surround/heuristic": (S, 0.01312510056949058, "25 scan points, certified"),
    "blade_scan_surround/nlp": (S, 0.012529703470962189, "25 scan points, certified"),
    "blade_scan_surround/qp": (S, 0.012034542416219637, "25 scan points, certified"),
    "blade_scan_vertical/heuristic": (S, 0.019878833244354563, "65 scan points, certified"),
    "blade_scan_vertical/nlp": (S, 0.019943660478540154, "65 scan points, certified"),
    "blade_scan_vertical/qp": (S, 0.0199459387993485, "65 scan points, certified"),
    "paper_cylinders/geometric": (S, 0.008740594721118176, "Algorithm 1: 3 node update(s)"),
    "paper_cylinders/inflation": (C, -0.016486375786984277, "link_4_0 vs obstacle 'post_a0'"),
    "paper_cylinders/nlp": (S, 0.007483233918763066, "IPOPT: Solve_Succeeded"),
    "paper_cylinders/pipeline": (I, None, "obstacles stay inside the pipeline (radius 73.3 mm)"),
    "paper_cylinders/sqp": (S, 0.00863764122664487, "SQP: converged"),
    "paper_cylinders/receding": (S, 0.008637641226642933, "102 windows re-optimised"),
    # post_b0 30 mm off, revealed at d_B = 0.40 m (issue 17): every plan made once on the
    # nominal scene collides with the post where it really is (each with full knowledge
    # of it is certified: 8.3, 7.5, 8.6 mm)
    "moved_post/geometric": (C, -0.020617694277313185, "link_6_0 vs obstacle 'post_b0'"),
    "moved_post/inflation": (C, -0.032486148809390956, "vs obstacle 'post_b0'"),
    "moved_post/nlp": (C, -0.02127758471803254, "link_8_0 vs obstacle 'post_b0'"),
    "moved_post/pipeline": (I, None, "inside the pipeline (radius 73.3 mm)"),
    "moved_post/sqp": (C, -0.02007784162549432, "link_8_0 vs obstacle 'post_b0'"),
    # re-optimised when post_b0 is found where it is: certified against the true scene
    "moved_post/receding": (S, 0.008532608901499247, "102 windows re-optimised"),
    # the posts as a sensed point cloud (issue 17); nlp within a trust region per outer
    # iteration (a cloud's rows hold only its critical points near the path)
    "paper_cylinders_scan/geometric": (S, 0.013133570795693146, "Algorithm 1: 6 node update(s)"),
    "paper_cylinders_scan/inflation": (C, -0.0040176753912536875, "vs obstacle 'posts_scan'"),
    "paper_cylinders_scan/nlp": (S, 0.013289508991625296, "IPOPT: Solve_Succeeded"),
    "paper_cylinders_scan/pipeline": (I, None, "inside the pipeline (radius 74.9 mm)"),
    "paper_cylinders_scan/sqp": (S, 0.007531215247141824, "SQP: iteration limit"),
    "paper_cylinders_scan/receding": (S, 0.00753121604762669, "8 windows re-optimised"),
    "paper_sine/geometric": (S, INF, "Algorithm 1: 0 node update(s)"),
    "paper_sine/inflation": (S, INF, "planned among obstacles inflated by 50.0 mm"),
    "paper_sine/nlp": (S, INF, "IPOPT: Solve_Succeeded"),
    "paper_sine/pipeline": (S, INF, "pipeline of radius 62.4 mm is clear"),
    "paper_sine/sqp": (S, INF, "SQP: converged"),
    "paper_sine/receding": (S, INF, "89 windows re-optimised"),
    "reach_rows/auto": (S, 0.0061797174379204555, "reached 50 / 50 targets (margin 5.0 mm kept)"),
    "reach_rows/heuristic": (F, 0.00985358416357952, "reached 26 / 50 targets (margin 5.0 mm"),
    "reach_rows/nlp": (S, 0.005692765920993848, "reached 50 / 50 targets (margin 5.0 mm kept)"),
    "reach_rows/qp": (S, 0.005803922192523231, "reached 50 / 50 targets (margin 5.0 mm kept)"),
    "s_slot/geometric": (F, None, "3DSE at T_2 collides with 'wall_a_ym'"),
    "s_slot/inflation": (C, -0.017180558583128846, "link_4_0 vs obstacle 'wall_a_ym'"),
    "s_slot/nlp": (S, 0.0074448723752317154, "IPOPT: Solve_Succeeded"),
    "s_slot/pipeline": (I, None, "the pipeline of radius 64.7 mm closes every passage"),
    "s_slot/sqp": (S, 0.008625106384591776, "SQP: converged"),
    "s_slot/receding": (S, 0.008624266459760006, "102 windows re-optimised"),
    "zigzag_plates/geometric": (S, 0.007089947946771356, "Algorithm 1: 1 node update(s)"),
    # geometric+ (issue 18): the printed rule's path wherever it clears; on s_slot, where
    # it fails, the plus rules on the second reference
    "blade_row/geometric+": (S, 0.028102496759066647, "Algorithm 1: 0 node update(s)"),
    "blade_row_pointcloud/geometric+": (S, 0.028102496759066647, "Algorithm 1: 0 node update"),
    "moved_post/geometric+": (C, -0.020617694277313185, "link_6_0 vs obstacle 'post_b0'"),
    "paper_cylinders/geometric+": (S, 0.008740594721118176, "Algorithm 1: 3 node update(s)"),
    "paper_cylinders_scan/geometric+": (S, 0.013133570795693146, "Algorithm 1: 6 node update"),
    "paper_sine/geometric+": (S, INF, "Algorithm 1: 0 node update(s)"),
    "s_slot/geometric+": (S, 0.006907073493869522, "(geometric+ rules, reference 2): 4 node"),
    "zigzag_plates/geometric+": (S, 0.007089947946771356, "Algorithm 1: 1 node update(s)"),
    "zigzag_plates/inflation": (C, -0.0005318745284256735, "link_8_0 vs obstacle 'plate_b_ym'"),
    "zigzag_plates/nlp": (S, 0.007409192975442999, "IPOPT: Solve_Succeeded"),
    "zigzag_plates/pipeline": (S, 0.001943463374026557, "pipeline of radius 53.6 mm is clear"),
    "zigzag_plates/sqp": (S, 0.008542249636226632, "SQP: converged"),
    "zigzag_plates/receding": (S, 0.008542249636226292, "102 windows re-optimised"),
}  # fmt: skip

#: Certified clearances must repeat to this [m] (the runs are deterministic; the margin
#: is for other BLAS/CPU builds of the same solvers).
CLEARANCE_TOL_M = 1e-6

#: On top of each problem's own options: the outcome of the solvers, not of the machine's
#: speed (nlp and sqp get 600 s for the whole call, not the default 30 s), and no
#: free-volume report of the pipeline (a metric taken after the outcome; blade_row's alone
#: takes two minutes).
GATE_OPTIONS = {
    "nlp": {"time_limit": 600.0},
    "sqp": {"time_limit": 600.0},
    "pipeline": {"volume_spacing": 0.0},
    # and no per-step time cap: a hold would make the laid-down path the machine's
    "receding": {"time_limit": 600.0, "step_time_limit": 600.0, "rescue_time_limit": 600.0},
}


@functools.cache
def _shipped(name: str):
    return load_problem(ROOT / "problems" / f"{name}.toml")


def test_the_gate_covers_every_shipped_problem_and_method():
    """A new shipped problem or method is not certified until its outcome is written above."""
    from hrm_opt.methods.registry import BUILTIN_MODULES, registered_methods
    from hrm_opt.problem.shipped import shipped_problems

    rows = shipped_problems()
    assert sorted(p.name for p in rows) == SHIPPED
    # the built-in methods (plugins that other tests register are not the package's)
    builtin = {(m.kind, m.name) for m in registered_methods() if m.module in BUILTIN_MODULES}
    keys = {f"{p.name}/{m}" for p in rows for (kind, m) in builtin if kind == p.kind}
    assert keys == set(EXPECTED)


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(EXPECTED))
def test_every_method_on_every_shipped_problem_is_certified(key):
    """Every shipped problem x method ends as written in EXPECTED, with the certified
    clearance; an internal error fails it (raised under HRM_OPT_DEBUG, and never ERROR)."""
    name, method = key.split("/")
    status, clearance, fragment = EXPECTED[key]
    problem = _shipped(name)
    options = dict(problem.method_options(method))
    if problem.task.kind == "traverse":
        options.update(GATE_OPTIONS.get(method, {}))
    r = solve(problem, method, options=options)
    assert r.status != Status.ERROR, r.message
    assert r.status == status, r.message
    assert fragment in r.message, r.message
    if clearance is None:  # nothing planned, nothing certified
        assert r.certificate is None and math.isnan(r.min_clearance_m), r.message
        return
    cert = r.certificate
    assert cert is not None, r.message
    finite = math.isfinite(r.min_clearance_m)
    assert cert["min_clearance_m"] == (r.min_clearance_m if finite else None)  # JSON: inf -> null
    assert r.min_clearance_m == pytest.approx(clearance, abs=CLEARANCE_TOL_M)
    assert cert["passed"] == (status == Status.SUCCESS), cert
    if status == Status.SUCCESS:
        assert r.success and r.min_clearance_m >= 0
    elif status == Status.COLLISION:
        assert r.min_clearance_m < 0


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
