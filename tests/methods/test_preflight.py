"""Checks before any work (hrm_opt.methods.preflight): method tables, option ranges,
seeds, a start in collision - each a one-line BadInputError naming the file and field."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods import solve
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.preflight import check_seed, check_start, preflight
from hrm_opt.methods.registry import register_method, unregister_method
from hrm_opt.problem.problem import load_problem, parse_problem
from hrm_opt.problem.shipped import shipped_problem_path
from hrm_opt.ranges import SEED_MAX
from hrm_opt.result import Status

CYLINDERS = (
    shipped_problem_path("paper_cylinders").read_text().replace("models/urdf/hrm18.urdf", "hrm18")
)
SOURCE = "problems/x.toml"

#: a sphere where the straight arm of paper_cylinders lies at the start
ROCK = '[[obstacles]]\ntype = "sphere"\nname = "rock"\ncenter = [0.5, 0.0, 0.0]\nradius = 0.03\n\n'


def cylinders(extra: str = "", *, before_obstacles: str = ""):
    text = CYLINDERS.replace("[[obstacles]]", before_obstacles + "[[obstacles]]", 1) + extra
    return parse_problem(text, source=SOURCE)


def refused(problem, method: str, **kw) -> BadInputError:
    """The BadInputError of a solve, checked to come before any work and in one line."""
    import dataclasses

    import hrm_opt.methods.preflight as pf

    real = pf.get_method

    def no_solve(name, kind):  # the method's solve must never be reached
        def boom(*args, **kwargs):
            raise AssertionError("the check should come before any work")

        return dataclasses.replace(real(name, kind), solve=boom)

    with pytest.MonkeyPatch.context() as mp, pytest.raises(BadInputError) as exc:
        mp.setattr(pf, "get_method", no_solve)
        solve(problem, method, **kw)
    assert "\n" not in str(exc.value)
    return exc.value


@pytest.mark.parametrize(
    ("method", "table", "field", "reason"),
    [
        ("nlp", "time_limit = -5", "methods.nlp.time_limit", "must be in (0, 86400] s, got -5"),
        ("sqp", "time_limit = -3", "methods.sqp.time_limit", "must be in (0, 86400] s, got -3"),
        ("inflation", "margin = -1", "methods.inflation.margin", "must be in [0, 1] m, got -1"),
        ("inflation", "margin = 1e308", "methods.inflation.margin", "got 1e+308"),
        ("inflation", "attempts = 0", "methods.inflation.attempts", "must be in [1, 1000], got 0"),
        ("nlp", "max_iterations = 0", "methods.nlp.max_iterations", "must be in [1, 100000]"),
        ("nlp", "tol = nan", "methods.nlp.tol", "must be a finite number"),
        ("sqp", 'warm_start = "magic"', "methods.sqp.warm_start", "valid: geometric, reference"),
        ("pipeline", "volume_spacing = 1e-6", "methods.pipeline.volume_spacing", "0 (off) or"),
        ("geometric", "delta_theta_deg = 0", "methods.geometric.delta_theta_deg", "(0, 30] deg"),
    ],
)
def test_option_ranges_of_the_problem_file(method, table, field, reason):
    exc = refused(cylinders(f"\n[methods.{method}]\n{table}\n"), method)
    assert exc.source == SOURCE and exc.field == field
    assert reason in exc.reason


def test_every_table_is_checked_not_only_the_one_solved():
    p = cylinders("\n[methods.nlp]\ntime_limit = -5\n")
    exc = refused(p, "geometric")
    assert exc.field == "methods.nlp.time_limit"


def test_unknown_method_table_lists_the_methods():
    exc = refused(cylinders("\n[methods.teleport]\nmargin = 0.01\n"), "geometric")
    assert exc.source == SOURCE and exc.field == "methods.teleport"
    for name in ("geometric", "inflation", "nlp", "pipeline", "sqp"):
        assert name in exc.reason


def test_a_method_of_the_other_kind_is_named_so():
    exc = refused(cylinders("\n[methods.heuristic]\ntolerance = 0.001\n"), "geometric")
    assert "'heuristic' is a scan method" in exc.reason


def test_options_given_in_python_are_checked_too():
    exc = refused(cylinders(), "nlp", options={"time_limit": 0})
    assert exc.field == "methods.nlp.time_limit"


@pytest.mark.parametrize("seed", [-1, SEED_MAX + 1, 99999999999999999999999, 1.5, True])
def test_seeds_are_32_bit(seed):
    exc = refused(cylinders(), "geometric", seed=seed)
    assert exc.field == "seed"
    assert check_seed(SEED_MAX) == SEED_MAX and check_seed(0) == 0


def test_reference_seed_in_the_file_is_32_bit():
    with pytest.raises(BadInputError) as exc:
        parse_problem(CYLINDERS.replace("seed = 0", f"seed = {SEED_MAX + 1}"), source=SOURCE)
    assert exc.value.field == "task.reference.seed" and exc.value.source == SOURCE


def test_the_largest_seed_runs():
    # OMPL takes 32-bit seeds: the largest (and the attempts after it) must not overflow
    p = parse_problem(CYLINDERS.replace("seed = 0", f"seed = {SEED_MAX}"), source=SOURCE)
    r = solve(p, "inflation", options={"time_limit": 0.2, "attempts": 2})
    assert r.status != Status.ERROR and r.seed == SEED_MAX


def test_start_in_collision_is_bad_input_for_every_builtin_traverse_method():
    p = cylinders(before_obstacles=ROCK)
    for method in ("geometric", "inflation", "pipeline", "nlp", "sqp"):
        exc = refused(p, method)
        assert exc.source == SOURCE and exc.field == "base.position"
        assert "link_" in exc.reason and "'rock'" in exc.reason
        assert "80.0 mm deep" in exc.reason  # arm radius 50 mm + sphere radius 30 mm


def test_start_touching_a_mesh_or_scan_initial_in_collision():
    scan = load_problem("blade_scan_vertical")
    check_start(scan)  # the shipped scan starts clear
    path = shipped_problem_path("blade_scan_vertical")
    on_arm = scan.robot.nodes(scan.task.initial)[4].round(4).tolist()  # a joint centre
    rock = ROCK.replace("0.5, 0.0, 0.0", ", ".join(map(str, on_arm)))
    text = path.read_text().replace("[[obstacles]]", rock + "[[obstacles]]", 1)
    p = parse_problem(text, source=SOURCE, base_dir=path.parent)
    with pytest.raises(BadInputError) as exc:
        check_start(p)
    assert exc.value.field == "task.initial" and "'rock'" in exc.value.reason


@dataclass(frozen=True)
class _NoOptions:
    pass


def _backs_out(problem, options, seed):
    return PathPlan(None, Status.INFEASIBLE, "backs out of the obstacle (not really)")


def test_a_method_that_supports_a_start_in_collision_is_let_through():
    register_method(
        "backout", "traverse", _NoOptions, _backs_out, color="#123456", needs_free_start=False
    )
    try:
        p = cylinders(before_obstacles=ROCK)
        entry, _, _ = preflight(p, "backout")
        assert not entry.needs_free_start
        r = solve(p, "backout")
        assert r.status == Status.INFEASIBLE and "backs out" in r.message
    finally:
        unregister_method("backout", "traverse")
