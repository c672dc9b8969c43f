"""The ``sqp`` method's QP path: default backends, the elastic QP, backend choice."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods import solve
from hrm_opt.methods.qp_settings import prefers_dense, solver_settings, uses_warm_start
from hrm_opt.methods.traverse.sqp import (
    SqpOptions,
    _elastic_qp,
    _Rows,
    _solve_qp,
    _surely_infeasible,
    available_qp_solvers,
    resolve_qp_solvers,
    solve_sqp,
)
from hrm_opt.problem.problem import load_problem

from ..conftest import ROOT

INSTALLED = available_qp_solvers()


@pytest.fixture(scope="module")
def cylinders():
    return load_problem(ROOT / "problems" / "paper_cylinders.toml")


def _spy(monkeypatch):
    """Record ``(backend, number of variables, initvals given)`` of every QP."""
    calls = []
    real = qpsolvers.solve_problem

    def spy(problem, solver=None, **kwargs):
        calls.append((solver, len(problem.q), kwargs.get("initvals") is not None))
        return real(problem, solver=solver, **kwargs)

    monkeypatch.setattr(qpsolvers, "solve_problem", spy)
    return calls


def test_default_backends_are_daqp_and_piqp():
    assert {"daqp", "piqp"} <= set(INSTALLED)  # runtime dependencies
    assert SqpOptions().qp_solver == "auto"
    assert resolve_qp_solvers(SqpOptions()) == ("daqp", "piqp")
    # a named backend solves every QP, unless the elastic one is named apart
    assert resolve_qp_solvers(SqpOptions(qp_solver="osqp")) == ("osqp", "osqp")
    both = SqpOptions(qp_solver="osqp", elastic_qp_solver="daqp")
    assert resolve_qp_solvers(both) == ("osqp", "daqp")
    assert resolve_qp_solvers(SqpOptions(elastic_qp_solver="daqp")) == ("daqp", "daqp")


def test_default_backends_are_used(cylinders, monkeypatch):
    calls = _spy(monkeypatch)
    plan = solve_sqp(cylinders, SqpOptions(warm_start="reference"), 0)
    assert plan.status.value == "success", plan.message
    assert plan.stats["solver"] == "sqp/daqp+piqp"
    ordinary = [c for c in calls if c[0] == "daqp"]
    elastic = [c for c in calls if c[0] == "piqp"]
    assert ordinary and len(ordinary) + len(elastic) == len(calls) == plan.stats["qp_count"]
    # the reference start is infeasible: elastic QPs (more variables: the slacks) occur
    assert elastic and plan.stats["elastic_qp_count"] == len(elastic)
    assert min(c[1] for c in elastic) > max(c[1] for c in ordinary)
    # DAQP takes a primal warm start (the previous step) after the first QP; PIQP none
    assert any(c[2] for c in ordinary) and not any(c[2] for c in elastic)


def _infeasible_rows():
    """Linearised rows at d = 0 for n = 2: one equality, three inequalities - one
    violated by 0.1 m, which no step in the 0.01 m trust region can repair, and two that
    hold (one of them becomes binding on the way)."""
    ge = np.array([0.0])
    Je = np.array([[1.0, -1.0]])
    gi = np.array([-0.1, 0.05, 0.004])
    Ji = np.array([[1.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])
    return _Rows(ge, gi, Je, Ji[:0], Ji, 0)


@pytest.mark.parametrize("backend", ["piqp", "daqp", "osqp", "clarabel", "quadprog"])
def test_elastic_step_on_infeasible_linearisation(backend):
    if backend not in INSTALLED:
        pytest.skip(f"{backend} not installed")
    rows = _infeasible_rows()
    H, gf = np.eye(2), np.zeros(2)
    lb, ub = np.full(2, -0.01), np.full(2, 0.01)
    assert _surely_infeasible(rows.ge, rows.gi, rows.Je, rows.Ji, lb, ub)
    plain = _solve_qp(backend, H, gf, -rows.Ji, rows.gi, rows.Je, -rows.ge, lb, ub, None)
    assert not plain.found or np.min(rows.gi + rows.Ji @ plain.x) < -1e-3
    sol = _elastic_qp(backend, H, gf, rows, lb, ub, 10.0, None)
    assert sol.found
    z = np.asarray(sol.x)
    assert len(z) == 2 + 2 * 1 + 1  # d, s_eq+, s_eq-, a slack on the violated row only
    d, s = z[:2], z[2:]
    # the step goes as far as it can towards the violated row, on the equality, and
    # keeps the other rows (the third one binding at d_0 = 0.004)
    np.testing.assert_allclose(d, [0.004, 0.004], atol=1e-6)
    np.testing.assert_allclose(s, [0.0, 0.0, 0.1 - 0.008], atol=1e-6)
    assert np.all(rows.gi[1:] + rows.Ji[1:] @ d >= -1e-7)


def test_unknown_qp_solver_lists_installed_ones(cylinders):
    for field in ("qp_solver", "elastic_qp_solver"):
        with pytest.raises(BadInputError, match=f"methods.sqp.{field}") as info:
            solve(cylinders, "sqp", options={field: "nope"})
        message = str(info.value)
        assert "'nope'" in message
        for name in INSTALLED:
            assert name in message
    with pytest.raises(BadInputError, match="qp_solver"):
        SqpOptions(qp_solver="")


def test_every_backend_has_sane_settings():
    for name in INSTALLED:
        settings = solver_settings(name)
        assert isinstance(settings, dict)
        assert settings is not solver_settings(name)  # a fresh dict, safe to extend
        dense_only = name in qpsolvers.dense_solvers and name not in qpsolvers.sparse_solvers
        sparse_only = name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers
        if dense_only:
            assert prefers_dense(name, 0.01)
        if sparse_only:
            assert not prefers_dense(name, 1.0)
    assert solver_settings("daqp")["primal_tol"] <= 1e-7
    assert solver_settings("osqp")["eps_abs"] <= 1e-7
    assert uses_warm_start("osqp") and uses_warm_start("daqp") and not uses_warm_start("piqp")
    assert prefers_dense("piqp", 0.25) and not prefers_dense("piqp", 0.03)


BACKENDS = ["quadprog", "piqp", "clarabel", "proxqp", "osqp"]


def test_backends_agree_on_paper_cylinders(cylinders):
    """Several backends, the same solution (about 5 s: not marked slow)."""
    opts = SqpOptions(warm_start="reference")
    ref = solve_sqp(cylinders, opts, 0)
    assert ref.status.value == "success", ref.message
    for name in BACKENDS:
        if name not in INSTALLED:
            continue
        plan = solve_sqp(cylinders, SqpOptions(warm_start="reference", qp_solver=name), 0)
        assert plan.status.value == "success", (name, plan.message)
        assert plan.stats["solver"] == f"sqp/{name}"
        assert plan.stats["constraint_violation"] <= 1e-5, name
        assert plan.path.length == pytest.approx(ref.path.length, rel=1e-4), name
        np.testing.assert_allclose(plan.path.nodes, ref.path.nodes, atol=2e-3, err_msg=name)
