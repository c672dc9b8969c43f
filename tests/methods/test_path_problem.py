"""The path optimisation problem: every row and its Jacobian against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.constraints.corner_clearance import SceneClearance
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods.reference import reference_curve
from hrm_opt.methods.traverse.path_problem import PathOptOptions, PathOptProblem
from hrm_opt.problem.problem import load_problem

from ..conftest import ROOT


@pytest.fixture(scope="module")
def po_x():
    problem = load_problem(ROOT / "problems" / "paper_cylinders.toml")
    ref = reference_curve(problem)
    path = discretize(ref.curve, problem.robot.link_length, end=problem.task.goal)
    po = PathOptProblem(problem, path, PathOptOptions(envelope_samples=9, link_samples=7))
    x = po.x_from_path(path)
    rng = np.random.default_rng(0)
    x = x + rng.normal(scale=0.01, size=x.shape)
    x[-1] = 0.6
    return problem, po, x, po.parameters(x, path)


def _fd(fn, x, eps=1e-6):
    cols = []
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((np.asarray(fn(x + e)).ravel() - np.asarray(fn(x - e)).ravel()) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("name", ["g", "pieces", "f"])
def test_jacobians_against_central_differences(po_x, name):
    _, po, x, p = po_x
    fn = {"g": po.g_fn, "pieces": po.pieces_fn, "f": po.f_fn}[name]
    jac = {"g": po.jac_g_fn, "pieces": po.jac_pieces_fn, "f": None}[name]
    fd = _fd(lambda z: fn(z, p), x)
    if jac is None:
        analytic = np.asarray(po.grad_f_fn(x, p)).reshape(1, -1)
    else:
        analytic = np.asarray(jac(x, p))
    scale = max(1.0, np.abs(fd).max())
    np.testing.assert_allclose(analytic, fd, atol=2e-5 * scale)


def test_lagrangian_hessian_against_differences(po_x):
    _, po, x, p = po_x
    rng = np.random.default_rng(2)
    lam = rng.normal(size=len(po.base_rows))
    H = np.asarray(po.hess_lag_base_fn(x, p, lam))

    def grad(z):
        gf = np.asarray(po.grad_f_fn(z, p)).ravel()
        return gf - np.asarray(po.jac_base_fn(z, p)).T @ lam

    fd = _fd(grad, x, eps=1e-6)
    np.testing.assert_allclose(H, fd, atol=1e-4 * max(1.0, np.abs(fd).max()))


def test_base_rows_are_the_non_clearance_rows(po_x):
    _, po, x, p = po_x
    g = np.asarray(po.g_fn(x, p)).ravel()
    np.testing.assert_allclose(np.asarray(po.base_fn(x, p)).ravel(), g[po.base_rows])


def test_pair_by_pair_pieces_equal_the_full_function(po_x):
    _, po, x, p = po_x
    active = np.ones(po.n_g, dtype=bool)
    v, J, _, _, idx = po.active_pieces(x, p, active)
    full = np.asarray(po.pieces_fn(x, p)).ravel()
    np.testing.assert_allclose(v, full[idx], atol=1e-12)
    np.testing.assert_allclose(J.toarray(), np.asarray(po.jac_pieces_fn(x, p))[idx], atol=1e-12)
    # a band keeps only the pieces below it
    vb, _, _, _, idxb = po.active_pieces(x, p, active, band=0.05)
    assert np.all(vb < 0.05) and set(idxb) <= set(idx)


def test_soft_minimum_rows_bound_their_pieces(po_x):
    _, po, x, p = po_x
    g = np.asarray(po.g_fn(x, p)).ravel()
    v = np.asarray(po.pieces_fn(x, p)).ravel()
    for gi, grp in enumerate(po.groups):
        if grp.name != "clearance":
            continue
        pieces = v[po.piece_group == gi]
        row = g[grp.start]
        assert row <= pieces.min() + 1e-12  # never above the true minimum
        assert row >= pieces.min() - po.piece_bias[po.piece_group == gi][0] - 1e-12


def test_geometric_and_optimisers_share_the_clearance(po_x):
    """The geometric rule's corner test is the minimum of the optimisers' pieces, and
    both equal the obstacles' exact numpy signed distances at the same samples."""
    problem, po, x, p = po_x
    path = po.path_from_x(x)
    nodes = np.vstack([path.nodes[0] - po.L * problem.heading, path.nodes])
    checker = SceneClearance(problem.scene, po.L, po.d_w, envelope_samples=9, link_samples=7)
    v = np.asarray(po.pieces_fn(x, p)).ravel()
    checked = 0
    for c in range(po.prefix, po.n_corners - 1):
        per_obstacle = []
        for gi, grp in enumerate(po.groups):
            if grp.name != "clearance" or grp.corner != c:
                continue
            pieces = v[po.piece_group == gi] + po.options.margin
            Q, rho = checker.mid.sample(nodes[c], nodes[c + 1], nodes[c + 2])
            j = po.slot_obstacle(grp)
            if j < 0:
                continue
            exact = problem.scene.obstacles[j].signed_distance(Q) - po.d_w - rho[0]
            np.testing.assert_allclose(np.sort(pieces), np.sort(exact), atol=1e-9)
            per_obstacle.append(pieces.min())
        got = checker.corner(nodes[c], nodes[c + 1], nodes[c + 2])
        assert got.value == pytest.approx(min(per_obstacle), abs=1e-12)
        checked += 1
    assert checked >= 3


def test_assembled_derivatives_equal_casadi_ad(po_x):
    """The Jacobian and the Lagrangian's Hessian assembled from the rows' own derivatives
    equal CasADi's AD of the whole graph (and so the finite differences above)."""
    import casadi as ca

    _, po, x, p = po_x
    m = po.form.mx
    X, P, g = m["X"], m["P"], m["g"]
    ad_jac = ca.Function("j", [X, P], [ca.jacobian(g, X)])
    np.testing.assert_allclose(
        np.asarray(po.jac_g_fn(x, p)), np.asarray(ad_jac(x, p)), rtol=1e-10, atol=1e-10
    )
    lam_f, lam_g = m["lam_f"], m["lam_g"]
    lag = lam_f * m["obj"] + ca.dot(lam_g, g)
    ad_hess = ca.Function("h", [X, P, lam_f, lam_g], [ca.triu(ca.hessian(lag, X)[0])])
    rng = np.random.default_rng(3)
    lg = rng.normal(size=po.n_g)
    mine = np.asarray(po.form.function("hess_lag")(x, p, 0.7, lg))
    ref = np.asarray(ad_hess(x, p, 0.7, lg))
    np.testing.assert_allclose(mine, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_one_formulation_serves_every_problem_of_a_layout(po_x):
    """Obstacles, goal and weights are parameters: two problems on one robot with the same
    node count and slot counts share the functions, and each gets its own values."""
    from hrm_opt.methods.traverse.path_problem import formulation

    problem, po, x, p = po_x
    moved = problem.scene.obstacles[0]
    p2 = p.copy()
    j = po.slot_obstacle(next(g for g in po.groups if g.name == "clearance"))
    assert formulation(po.layout) is po.form
    # the same functions with the obstacle of one slot moved far away: its rows rise
    grp = next(g for g in po.groups if g.name == "clearance" and po.slot_obstacle(g) == j)
    sl = po.form.slices[("theta", grp.corner, grp.kind)]
    n = type(moved).N_PARAMS
    p2[sl.start + grp.slot * n : sl.start + (grp.slot + 1) * n] = type(moved).far_params()
    g1, g2 = np.asarray(po.g_fn(x, p)).ravel(), np.asarray(po.g_fn(x, p2)).ravel()
    assert g2[grp.start] > g1[grp.start] + 1.0
    others = np.ones(po.n_g, bool)
    others[grp.start] = False
    np.testing.assert_array_equal(g1[others], g2[others])


def test_slots_hold_the_nearest_obstacles(po_x):
    """With fewer slots than obstacles, each corner's slots hold its nearest obstacles of
    the type (AABB distance from its samples), and a corner with more nearby obstacles
    than slots is flagged (the solve is then repeated with a slot for every obstacle)."""
    problem, _, x, _ = po_x
    ref = reference_curve(problem)
    path = discretize(ref.curve, problem.robot.link_length, end=problem.task.goal)
    po = PathOptProblem(problem, path, PathOptOptions(envelope_samples=9, link_samples=7, slots=1))
    assert dict(po.layout.slots)["Cylinder"] == 1
    xx = po.x_from_path(path)
    po.parameters(xx, path)
    pts = np.asarray(po.points_fn(xx))
    sc = problem.scene
    for c in range(po.prefix, po.n_corners):
        q = pts[po._corner_offsets[c] : po._corner_offsets[c + 1]]
        gap = np.maximum(np.maximum(sc.aabb_lower - q.max(0), q.min(0) - sc.aabb_upper), 0)
        nearest = int(np.argmin(np.linalg.norm(gap, axis=1)))
        grp = next(g for g in po.groups if g.name == "clearance" and g.corner == c)
        assert po.slot_obstacle(grp) == nearest
    po.active_rows(xx)
    assert po.slot_overflow  # paper_cylinders has corners near two posts


@pytest.mark.parametrize("n_active", [1, 3])
def test_few_active_pairs_equal_the_full_function(po_x, n_active):
    """One or a few active pairs (mapped calls padded to a power of two) give the same
    pieces and Jacobian rows as the full function."""
    _, po, x, p = po_x
    active = np.zeros(po.n_g, dtype=bool)
    active[po.base_rows] = True
    clear = [g for g in po.groups if g.name == "clearance"]
    for g in clear[:: max(1, len(clear) // n_active)][:n_active]:
        active[g.start] = True
    v, J, grp, _, idx = po.active_pieces(x, p, active)
    assert len(set(grp)) == n_active
    np.testing.assert_allclose(v, np.asarray(po.pieces_fn(x, p)).ravel()[idx], atol=1e-12)
    np.testing.assert_allclose(J.toarray(), np.asarray(po.jac_pieces_fn(x, p))[idx], atol=1e-12)
