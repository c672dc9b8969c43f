"""Every constraint of the registry: its AD Jacobian and Hessian against central finite
differences, its numbers through the evaluator equal to the CasADi call, and no
constraint class missing from the registry."""

from __future__ import annotations

import importlib
import pkgutil

import numpy as np
import pytest

import hrm_opt.constraints as constraints_pkg
from hrm_opt.constraints import registry
from hrm_opt.constraints.base import Constraint
from hrm_opt.constraints.numeric import Evaluator

ROWS = registry()


def _id(c):
    extra = getattr(getattr(c, "obstacle", None), "kind", "")
    last = "_last" if getattr(getattr(c, "corner", None), "last", False) else ""
    return f"{type(c).__name__}{('_' + extra) if extra else ''}{last}"


def _subclasses(cls):
    out = set()
    for s in cls.__subclasses__():
        out |= {s} | _subclasses(s)
    return out


def test_every_constraint_class_is_in_the_registry():
    for m in pkgutil.iter_modules(constraints_pkg.__path__):
        importlib.import_module(f"hrm_opt.constraints.{m.name}")
    classes = {c for c in _subclasses(Constraint) if c.__module__.startswith("hrm_opt.")}
    listed = {type(c) for c in ROWS}
    assert classes - listed == set(), "constraints without a finite-difference check"


def _fd_jacobian(c, args, k, eps=1e-6):
    base = [np.array(a, dtype=float) for a in args]
    x0 = base[k].reshape(-1, order="F") if base[k].ndim == 2 else base[k].reshape(-1)
    cols = []
    for i in range(len(x0)):
        vals = []
        for s in (1.0, -1.0):
            x = x0.copy()
            x[i] += s * eps
            a = list(base)
            a[k] = x.reshape(base[k].shape, order="F") if base[k].ndim == 2 else x
            vals.append(c.evaluate(*a))
        cols.append((vals[0] - vals[1]) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("c", ROWS, ids=_id)
def test_jacobian_matches_central_differences(c):
    rng = np.random.default_rng(7)
    args = c.example(rng)
    for k, arg in enumerate(c.inputs):
        J = np.asarray(c.jacobian_function(arg.name)(*args), dtype=float)
        fd = _fd_jacobian(c, args, k)
        scale = max(1.0, float(np.abs(fd).max()))
        np.testing.assert_allclose(J, fd, atol=1e-6 * scale, err_msg=f"{_id(c)} d/d{arg.name}")


@pytest.mark.parametrize("c", ROWS, ids=_id)
def test_hessian_matches_differences_of_the_jacobian(c):
    rng = np.random.default_rng(11)
    args = c.example(rng)
    w = rng.normal(size=c.n_rows)
    name = c.inputs[0].name
    H = np.asarray(c.hessian_function(name)(*args, w), dtype=float)
    jac = c.jacobian_function(name)

    def grad(x):
        a = list(args)
        a[0] = x
        return np.asarray(jac(*a), dtype=float).T @ w

    x0 = np.asarray(args[0], dtype=float)
    flat = x0.reshape(-1, order="F") if x0.ndim == 2 else x0.reshape(-1)
    cols = []
    for i in range(len(flat)):
        gs = []
        for s in (1.0, -1.0):
            x = flat.copy()
            x[i] += s * 1e-6
            gs.append(grad(x.reshape(x0.shape, order="F") if x0.ndim == 2 else x))
        cols.append((gs[0] - gs[1]) / 2e-6)
    fd = np.column_stack(cols)
    scale = max(1.0, float(np.abs(fd).max()))
    np.testing.assert_allclose(H, fd, atol=1e-4 * scale, err_msg=_id(c))


@pytest.mark.parametrize("c", ROWS, ids=_id)
def test_evaluator_gives_the_casadi_numbers(c):
    args = c.example(np.random.default_rng(3))
    direct = np.asarray(c.function(*args), dtype=float)
    got = Evaluator(c.function)(*args)[0]
    np.testing.assert_array_equal(got.reshape(direct.shape, order="F"), direct)


def test_bounds_have_the_row_shape():
    for c in ROWS:
        lb, ub = c.bounds()
        assert lb.shape == ub.shape == (c.n_rows,)
        assert np.all(lb <= ub)


def test_a_wrong_jacobian_would_be_caught(monkeypatch):
    """The check can fail: a Bend whose Jacobian is derived from a different row."""
    from hrm_opt.constraints.path_rows import Bend

    c = Bend(0.1285, 0.5)
    wrong = Bend(0.2, 0.5)  # another L: the rows differ by a factor
    monkeypatch.setattr(c, "jacobian_function", wrong.jacobian_function)
    with pytest.raises(AssertionError):
        test_jacobian_matches_central_differences(c)
