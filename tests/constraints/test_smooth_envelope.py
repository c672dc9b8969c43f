"""The smooth form of the 3DSE (CasADi, evaluated as numbers through the same function):
conservative against the exact region, gradients, degenerate corners, the margin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.constraints import smooth_envelope as sm
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry import envelope as ev

from ..sweeps import brute_dist, corner_nodes, first_hits, polyline_dist, random_rotation, sweep  # noqa: F401

DEG = math.pi / 180.0


def test_bad_inputs_raise_bad_input_error():
    with pytest.raises(BadInputError):
        sm.SmoothOptions(n_lines=12)
    with pytest.raises(BadInputError):
        sm.smooth_clearance(np.zeros((2, 3)), np.zeros((1, 3)), 0.1, 0.02)


# ---------------------------------------------------------------------------------------
# smooth conservative clearance
# ---------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    alpha=st.one_of(st.floats(0.0, 100 * DEG), st.floats(0.0, 3 * DEG)),
    L=st.floats(0.05, 0.3),
    r=st.floats(0.005, 0.08),
    seed=st.integers(0, 2**31 - 1),
)
@pytest.mark.slow  # 4-8 s: the full suite runs it, make test-fast does not
def test_smooth_clearance_is_conservative(alpha, L, r, seed):
    rng = np.random.default_rng(seed)
    nodes = corner_nodes(alpha, L, rng)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    # points near the boundary of the section (both sides) and in a box around it
    poly = env.outline(200)
    k = rng.integers(0, len(poly), 400)
    near = np.column_stack([poly[k], np.zeros(400)]) + rng.normal(scale=0.2 * r, size=(400, 3))
    am = L / math.sin(env.alpha) if env.alpha > math.pi / 2 else L
    box = rng.uniform([-am - 2 * r, -2 * r, -2 * r], [L + 2 * r, L + 2 * r, 2 * r], (400, 3))
    pts = env.to_world(np.vstack([near, box]))
    g = sm.smooth_clearance(nodes, pts, L, r, gradient=False)
    sd = env.signed_distance(pts)
    inside = env.contains(pts)
    tol = 1e-12 * L
    assert np.all(g[inside] <= tol)
    assert np.all(g[~inside] <= sd[~inside] + tol)


# 6-13 s each: the full suite runs them (make test-fast: the general case above)
SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    "alpha_deg,L,r",
    [
        pytest.param(60, 0.1, 0.02, marks=SLOW),
        pytest.param(85, 0.1285, 0.05, marks=SLOW),
        pytest.param(95, 0.1, 0.03, marks=SLOW),
        pytest.param(120, 0.1, 0.02, marks=SLOW),
    ],
)
def test_smooth_clearance_is_conservative_around_the_end_joints(alpha_deg, L, r):
    # dense points around both end joints, where the sector certificates and the
    # swallowtail gate act
    rng = np.random.default_rng(7)
    nodes = corner_nodes(alpha_deg * DEG, L, rng)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    c = env._c
    loc = []
    for end in (c.p1, c.p2):
        q = end + rng.uniform(-1.6 * r, 1.6 * r, (15000, 2))
        loc.append(np.column_stack([q, rng.uniform(-0.5 * r, 0.5 * r, 15000)]))
    pts = env.to_world(np.vstack(loc))
    g = sm.smooth_clearance(nodes, pts, L, r, gradient=False)
    sd = env.signed_distance(pts)
    inside = env.contains(pts)
    assert inside.any() and (~inside).any()
    assert np.all(g[inside] <= 1e-12 * L)
    assert np.all(g[~inside] <= sd[~inside] + 1e-12 * L)


CORNERS = [0.0, 0.3, 1.2, 10.0, 60.0, 85.0, 95.0]


@pytest.mark.parametrize("alpha_deg", CORNERS)
def test_smooth_clearance_gradients_match_finite_differences(alpha_deg):
    rng = np.random.default_rng(5)
    L, r = 0.1285, 0.05
    nodes = corner_nodes(alpha_deg * DEG, L, rng)
    # perturb the spacing a little: nodes are decision variables in an NLP
    nodes = nodes + rng.normal(scale=1e-3, size=(3, 3)) * (alpha_deg > 5)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r, length_rtol=None)
    pts = env.to_world(rng.uniform([-0.2, -0.08, -0.08], [0.15, 0.2, 0.08], (40, 3)))
    sc = sm.smooth_clearance(nodes, pts, L, r)
    h = 1e-7
    fd_n = np.zeros((40, 3, 3))
    for i in range(3):
        for k in range(3):
            nn = nodes.copy()
            nn[i, k] += h
            gp = sm.smooth_clearance(nn, pts, L, r, gradient=False)
            nn[i, k] -= 2 * h
            gm = sm.smooth_clearance(nn, pts, L, r, gradient=False)
            fd_n[:, i, k] = (gp - gm) / (2 * h)
    fd_p = np.zeros((40, 3))
    for k in range(3):
        pp = pts.copy()
        pp[:, k] += h
        gp = sm.smooth_clearance(nodes, pp, L, r, gradient=False)
        pp[:, k] -= 2 * h
        gm = sm.smooth_clearance(nodes, pp, L, r, gradient=False)
        fd_p[:, k] = (gp - gm) / (2 * h)
    scale = 1.0 + np.abs(sc.grad_nodes).max()
    assert np.abs(fd_n - sc.grad_nodes).max() < 1e-6 * scale
    assert np.abs(fd_p - sc.grad_point).max() < 1e-6
    assert np.array_equal(sc.value, sm.smooth_clearance(nodes, pts, L, r, gradient=False))


@pytest.mark.parametrize("alpha_deg", [0.0, 1.2, 60.0, 95.0])
def test_casadi_clearance_equals_numpy(alpha_deg):
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(6)
    L, r = 0.1, 0.02
    nodes = corner_nodes(alpha_deg * DEG, L, rng)
    pts = nodes[1] + rng.uniform(-0.12, 0.12, (25, 3))
    sc = sm.smooth_clearance(nodes, pts, L, r)
    t0, t1, t2 = (ca.SX.sym(n, 3) for n in ("t0", "t1", "t2"))
    P = ca.SX.sym("P", 3, 25)
    f = ca.Function("f", [t0, t1, t2, P], [sm.smooth_clearance_casadi(t0, t1, t2, P, L, r)])
    assert np.allclose(np.array(f(*nodes, pts.T)).ravel(), sc.value, atol=1e-15, rtol=0)
    F = sm.clearance_function(L, r, 25)
    g, gn, gp = (np.array(v) for v in F(*nodes, pts.T))
    assert np.allclose(g.ravel(), sc.value, atol=1e-15, rtol=0)
    assert np.allclose(gn.T.reshape(25, 3, 3), sc.grad_nodes, atol=1e-12, rtol=1e-12)
    assert np.allclose(gp.T, sc.grad_point, atol=1e-12, rtol=1e-12)
    # MX symbols work too
    m0, m1, m2 = (ca.MX.sym(n, 3) for n in ("m0", "m1", "m2"))
    mp = ca.MX.sym("mp", 3, 25)
    fm = ca.Function("fm", [m0, m1, m2, mp], [sm.smooth_clearance_casadi(m0, m1, m2, mp, L, r)])
    assert np.allclose(np.array(fm(*nodes, pts.T)).ravel(), sc.value, atol=1e-14)


def test_smooth_clearance_has_no_nan_in_degenerate_configurations():
    L, r = 0.1, 0.02
    straight = np.array([[-L, 0, 0], [0.0, 0, 0], [L, 0, 0]])
    a = 60 * DEG
    bent = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0]])
    for nodes in (straight, bent):
        pts = np.vstack([nodes, [[0, r, 0], [0, 0, r], [-L, 1e-12, 0], [0.5 * L, 0.0, 0.0]]])
        sc = sm.smooth_clearance(nodes, pts, L, r)
        assert np.all(np.isfinite(sc.value))
        assert np.all(np.isfinite(sc.grad_nodes)) and np.all(np.isfinite(sc.grad_point))


def test_smooth_clearance_is_continuous_through_the_straight_blend():
    L, r = 0.1, 0.02
    p = np.array([[0.0, 0.05, 0.01], [-0.05, -0.03, 0.0], [0.12, 0.0, 0.0]])
    vals = []
    for a in np.linspace(0.0, 3 * DEG, 301):
        nodes = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0]])
        vals.append(sm.smooth_clearance(nodes, p, L, r, gradient=False))
    jumps = np.abs(np.diff(np.array(vals), axis=0)).max()
    assert jumps < 2e-4


def test_smooth_clearance_margin_is_small_in_the_regular_regime():
    L, r = 0.1285, 0.05
    for a in (10 * DEG, 30 * DEG, 60 * DEG):
        mu = sm.conservative_margin(a, L, r)
        print(f"\nconservative margin at {a / DEG:.0f} deg: {mu * 1e3:.3f} mm")
        assert 0.0 <= mu < 3e-3 * L
    # the certificate is exact far away along the outer offset line: g == sd
    env = ev.SafetyEnvelope(60 * DEG, np.zeros(3), np.eye(3), L, r)
    nodes = np.array([[-L, 0, 0], [0, 0, 0], [L * 0.5, L * math.sqrt(0.75), 0]])
    p = np.array([[-0.05, -0.2, 0.0]])
    assert sm.smooth_clearance(nodes, p, L, r, gradient=False)[0] == pytest.approx(
        env.signed_distance(p)[0], abs=1e-12
    )
