"""Time limits cover the whole call: warm start, build, solve, certification
(:mod:`hrm_opt.methods.deadline`).

No test here passes or fails on a wall time: budgets that expire are either tiny (1 ms,
used up before the first phase ends) or :class:`ExpiresAfter`, which expires after a
given number of questions, so the phase that sees it is always the same."""

from __future__ import annotations

import math
import time

import pytest

from hrm_opt.exceptions import TimeLimitReached
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods import solve
from hrm_opt.methods.base import PathPlan, finish_traverse
from hrm_opt.methods.deadline import Deadline, call_time_limit, current_deadline, time_budget
from hrm_opt.methods.reference import reference_curve
from hrm_opt.methods.traverse.geometric import GeometricOptions, get_checker, update_nodes
from hrm_opt.methods.traverse.inflation import InflationOptions
from hrm_opt.methods.traverse.nlp import NlpOptions
from hrm_opt.methods.traverse.nlp import get_solver as nlp_solver
from hrm_opt.methods.traverse.path_problem import PathFormulation
from hrm_opt.methods.traverse.sqp import SqpOptions
from hrm_opt.methods.traverse.sqp import get_solver as sqp_solver
from hrm_opt.methods.warm_start import initial_path
from hrm_opt.problem.problem import load_problem
from hrm_opt.result import Status

from ..conftest import ROOT


class ExpiresAfter(Deadline):
    """A budget that is used up after ``n`` questions (``expired``, ``check``)."""

    def __init__(self, n: int):
        super().__init__(1e9)
        self.n, self.asked = n, 0

    @property
    def expired(self) -> bool:
        self.asked += 1
        return self.asked > self.n


@pytest.fixture(scope="module")
def cylinders():
    return load_problem(ROOT / "problems" / "paper_cylinders.toml")


@pytest.fixture(scope="module")
def warm(cylinders):
    initial, _, _, error = initial_path(cylinders, "geometric", 0)
    assert initial is not None, error
    return initial


# ---------------------------------------------------------------- the budget itself
def test_no_budget_never_expires():
    d = current_deadline()
    assert d.limit_s is None and d.remaining() == math.inf and not d.expired
    d.check("anything")
    assert d.cap(2.0) == 2.0


def test_a_used_up_budget_names_the_phase():
    with time_budget(0.0) as d:
        assert current_deadline() is d and d.expired and d.cap(2.0) == 0.0
        with pytest.raises(TimeLimitReached, match=r"time limit of 0 s reached while doing it"):
            d.check("doing it")
    assert current_deadline().limit_s is None  # closed with the block


def test_the_tighter_budget_stays_active():
    with time_budget(0.5) as outer:
        with time_budget(100.0) as inner:
            assert inner is outer
        with time_budget(0.1) as inner:
            assert inner is not outer and inner.limit_s == 0.1
        with time_budget(None) as inner:
            assert inner is outer
        assert current_deadline() is outer


def test_which_options_bound_the_whole_call():
    assert call_time_limit(NlpOptions(time_limit=7.0)) == 7.0
    assert call_time_limit(SqpOptions()) == SqpOptions().time_limit == 30.0
    # the baselines' time_limit is OMPL's per planning attempt, not a limit of the call
    assert call_time_limit(InflationOptions()) is None
    assert call_time_limit(GeometricOptions()) is None


# ---------------------------------------------------------------- through solve()
@pytest.mark.parametrize("method", ["nlp", "sqp"])
def test_a_tiny_time_limit_fails_naming_the_phase(cylinders, method):
    r = solve(cylinders, method, options={"time_limit": 1e-3})
    assert r.status == Status.FAILED and not r.success
    assert "time limit of 0.001 s reached while " in r.message
    phase = r.stats["time_limit_phase"]
    assert phase and phase in r.message and r.stats["time_limit_s"] == 1e-3
    # it stopped before the solver ran: no iterations, no path, nothing certified
    assert "iterations" not in r.stats and r.nodes is None and r.certificate is None
    assert r.timings["total_s"] > 0


def test_the_default_limit_lets_paper_cylinders_succeed(cylinders):
    r = solve(cylinders, "sqp")
    assert r.success, r.message
    assert "time_limit_phase" not in r.stats


# ---------------------------------------------------------------- inside each phase
def test_reference_planning_stops(cylinders):
    with time_budget(ExpiresAfter(0)), pytest.raises(TimeLimitReached) as info:
        reference_curve(cylinders)
    assert info.value.phase == "planning the reference (OMPL, seed 0)"


def test_algorithm_1_stops_between_node_updates(cylinders):
    robot = cylinders.robot
    ref = reference_curve(cylinders)
    path = discretize(ref.curve, robot.link_length, end=cylinders.task.goal)
    args = (path, get_checker(cylinders), cylinders.heading, float(robot.max_bend.min()),
            cylinders.task.goal, GeometricOptions())  # fmt: skip
    _, info = update_nodes(*args)
    assert info["clear"] and info["updates"] >= 2  # the check below is reached
    with time_budget(ExpiresAfter(1)), pytest.raises(TimeLimitReached) as info:
        update_nodes(*args)
    assert info.value.phase == "updating nodes (Algorithm 1, update 2)"


def test_loading_functions_stops(cylinders, warm):
    solver, _ = nlp_solver(cylinders, warm, NlpOptions())
    fresh = PathFormulation(solver.po.layout)  # nothing loaded yet (memory has them)
    with time_budget(ExpiresAfter(0)), pytest.raises(TimeLimitReached) as info:
        fresh.function("f")
    assert info.value.phase == "loading the path problem's small functions"
    with time_budget(ExpiresAfter(1)), pytest.raises(TimeLimitReached) as info:
        fresh.function("g")
    assert info.value.phase.startswith("loading the path problem's rows functions (")


def test_ipopt_stops_in_its_iteration_callback(cylinders, warm):
    opts = NlpOptions()
    solver, _ = nlp_solver(cylinders, warm, opts)
    x0 = solver.po.x_from_path(warm)
    full = solver.solve(x0, warm, opts)
    assert full["iterations"] > 10
    # one question at the start of the outer iteration, then one per IPOPT iteration
    with time_budget(ExpiresAfter(5)), pytest.raises(TimeLimitReached) as info:
        solver.solve(x0, warm, opts)
    assert info.value.phase == "solving with IPOPT (outer iteration 1, 4 iterations)"
    assert solver.solver.stats()["return_status"] == "User_Requested_Stop"


def test_sqp_stops_between_steps(cylinders, warm):
    opts = SqpOptions()
    solver, _ = sqp_solver(cylinders, warm, opts)
    x0 = solver.po.x_from_path(warm)
    assert solver.solve(x0, warm, opts)["iterations"] > 3
    with time_budget(ExpiresAfter(3)), pytest.raises(TimeLimitReached) as info:
        solver.solve(x0, warm, opts)
    assert info.value.phase == "solving with SQP (step 4)"


@pytest.mark.parametrize(
    ("questions", "phase"),
    [(0, "finishing the plan, before certification"), (1, "certifying the path")],
)
def test_certification_is_inside_the_limit(cylinders, warm, questions, phase):
    plan = PathPlan(warm, Status.SUCCESS, "the geometric warm start")
    with time_budget(ExpiresAfter(questions)):
        r = finish_traverse(cylinders, "test", plan)
    assert r.status == Status.FAILED and r.stats["time_limit_phase"] == phase
    assert r.message.startswith(f"time limit of 1e+09 s reached while {phase}")
    assert r.nodes is not None  # the path is kept, marked failed
    assert (r.certificate is not None) == (questions == 1)


#: The goal inside a closed box: OMPL never finds a path and plans for its whole time.
ENCLOSED = """
name = "enclosed"
[robot]
urdf = "models/urdf/hrm18.urdf"
{walls}
[task]
kind = "traverse"
goal = [1.8, 0.0, 0.0]
[task.reference]
kind = "planner"
time_limit = 20.0
"""


def test_ompl_gets_only_the_remaining_time():
    from hrm_opt.problem.problem import parse_problem

    walls = ""
    for axis in range(3):
        for side in (-1, 1):
            center, size = [1.8, 0.0, 0.0], [0.3, 0.3, 0.3]
            center[axis] += side * 0.15
            size[axis] = 0.02
            walls += (f'[[obstacles]]\ntype = "box"\nname = "wall_{axis}{side:+d}"\n'
                      f"center = {center}\nsize = {size}\n")  # fmt: skip
    problem = parse_problem(ENCLOSED.format(walls=walls), "enclosed.toml", base_dir=ROOT)
    with time_budget(0.2), pytest.raises(TimeLimitReached) as info:
        reference_curve(problem)
    assert info.value.phase == "planning the reference (OMPL, seed 0)"
    # not a timing test: without the cap OMPL plans its 20 s per attempt, 100 times this
    assert info.value.elapsed_s < 10.0


def test_a_run_stopped_while_building_reports_the_build_time(cylinders, monkeypatch):
    import hrm_opt.methods.traverse.sqp as sqp_module

    def slow_build(problem, initial, options):  # a build the time limit stops
        time.sleep(0.05)
        raise TimeLimitReached("building the test's functions", 30.0, 30.0)

    monkeypatch.setattr(sqp_module, "get_solver", slow_build)
    r = solve(cylinders, "sqp", options={"warm_start": "reference"})
    assert r.status == Status.FAILED
    assert r.stats["time_limit_phase"] == "building the test's functions"
    assert r.timings["build_s"] >= 0.05  # the time went into the build, and says so
