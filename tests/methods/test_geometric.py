"""Algorithm 1 (``geometric``): the vectorised rotation search against the printed,
candidate-by-candidate search."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt import family_problems, load_problem, solve
from hrm_opt.methods.traverse import geometric
from hrm_opt.methods.traverse.geometric import (
    _SideSearch,
    solve_geometric,
    solve_geometric_plus,
)
from hrm_opt.result import Status


def _printed_first(search: _SideSearch, ax):
    """The printed loop: step by step, the corner behind ``T'_m`` first, then variant by
    variant, each candidate re-discretised to the goal and tested whole."""
    m, c, margin = search.m, search.c, search.margin
    for n_step in range(1, search.options.max_rotations + 1):
        if 0 <= m - 1 < c:
            prev = search.virtual if m == 1 else search.nodes[m - 2]
            new_m = search.rotated(ax, n_step)
            v = search.checker.corner(prev, search.nodes[m - 1], new_m, threshold=margin)
            if v.value < margin:
                continue
        for v in range(len(search.variants)):
            if search._passes(search.candidate(ax, n_step, v)):
                return n_step, v
    return None


@pytest.mark.parametrize(
    "name",
    ["paper_cylinders", "s_slot", "zigzag_plates",
     pytest.param("paper_cylinders_scan", marks=pytest.mark.slow),
     pytest.param("family:cylinders?n=6&gap=1.1..1.6&seed=0", marks=pytest.mark.slow),
     pytest.param("family:plates?n=6&gap=1.1..1.6&seed=100", marks=pytest.mark.slow)],
)  # fmt: skip
def test_the_batched_search_keeps_the_printed_search_s_candidate(name, monkeypatch):
    """Every side search of every update picks the very candidate the printed loop picks
    (the same step, the same eq. (14) variant, or none): analytic obstacles, a point cloud
    (corner by corner), a failure, and generated families."""
    if name.startswith("family:"):
        problems = family_problems(name.removeprefix("family:"))
    else:
        problems = [load_problem(name)]
    compared = []
    batched = _SideSearch.first

    def both(self, ax):
        got = batched(self, ax)
        want = _printed_first(self, ax)
        compared.append((got, want))
        return got

    monkeypatch.setattr(geometric._SideSearch, "first", both)
    for problem in problems:
        solve_geometric(problem)
    assert compared, "no update was made"
    assert [g for g, _ in compared] == [w for _, w in compared]
    assert any(g is not None for g, _ in compared)


def test_paper_cylinders_is_solved_with_updates():
    plan = solve_geometric(load_problem("paper_cylinders"))
    assert plan.status is Status.SUCCESS, plan.message
    assert plan.stats["updates"] >= 1
    gaps = np.linalg.norm(np.diff(plan.path.nodes, axis=0), axis=1)
    np.testing.assert_allclose(gaps, plan.path.link_length, atol=1e-9)


# ------------------------------------------------------------------ geometric+
def _cylinders_s19():
    problem = family_problems("cylinders?n=25&gap=1.1..1.6&seed=0")[19]
    assert problem.name == "cylinders_s19_g1p22"
    return problem


def test_geometric_plus_keeps_the_printed_path_where_the_printed_rule_clears():
    problem = load_problem("paper_cylinders")
    printed = solve_geometric(problem)
    plus = solve_geometric_plus(problem)
    assert printed.status is plus.status is Status.SUCCESS
    assert np.array_equal(printed.path.nodes, plus.path.nodes)
    assert plus.stats["rule"] == "printed"


def test_backtracking_clears_a_gap_that_rotating_the_corner_node_alone_cannot():
    """cylinders_s19 of the 50-problem family: with the same reference, eq. (14) variants
    and no restarts, rotating T_c alone fails; rotating a node before it clears it."""
    problem = _cylinders_s19()
    base = {"printed_first": False, "restarts": 0}
    alone = solve_geometric_plus(problem, {**base, "backtrack": 0})
    assert alone.status is Status.FAILED and "no rotation of" in alone.message
    back = solve_geometric_plus(problem, {**base, "backtrack": 2})
    assert back.status is Status.SUCCESS, back.message
    cert = solve(problem, "geometric+", options={**base, "backtrack": 2})
    assert cert.success, cert.message  # and the certifier agrees


def test_geometric_plus_plans_the_reference_clear_of_the_links():
    problem = _cylinders_s19()
    plan = solve_geometric_plus(problem, {"printed_first": False, "restarts": 0})
    clearance = min(o.signed_distance(plan.reference).min() for o in problem.scene.obstacles)
    assert clearance >= problem.robot.link_radius + 0.005 - 1e-9
