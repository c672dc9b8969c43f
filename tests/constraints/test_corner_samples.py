"""Boundary samples of a corner's swept region (CasADi) against the closed-form envelope."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.constraints import corner_samples as cs
from hrm_opt.geometry import envelope as ev

# --------------------------------------------------------------------------------------
# node-space parametrisation (numpy and CasADi) against the closed-form envelope curve


@pytest.mark.parametrize("alpha_deg", [0.0, 1e-4, 10.0, 30.0, 60.0, 85.0])
def test_node_space_envelope_points_lie_on_the_envelope(alpha_deg):
    import casadi as ca

    alpha = math.radians(alpha_deg)
    L = 0.1285
    rot = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    origin = np.array([0.3, -0.2, 0.5])
    d1, d2 = np.array([1.0, 0, 0]), np.array([math.cos(alpha), math.sin(alpha), 0.0])
    tp, tc, tn = (origin + rot @ v for v in (-L * d1, np.zeros(3), L * d2))
    fr = np.linspace(0, 1, 41)
    x = [ca.SX.sym(n, 3) for n in ("a", "b", "c")]
    f = ca.Function("f", x, [ca.horzcat(*cs.envelope_points(*x, L, fr)).T])
    pts = np.asarray(f(tp, tc, tn))
    local = (pts - origin) @ rot
    assert np.abs(local[:, 2]).max() < 1e-12
    # ends: the link on the outgoing segment (a = 0) and on the incoming one (a = L)
    np.testing.assert_allclose(local[0, :2], L * d2[:2], atol=1e-12)
    np.testing.assert_allclose(local[-1, :2], -L * d1[:2], atol=1e-12)
    if alpha_deg >= 10:
        curve = ev.envelope_curve(alpha, L, 4001)
        dist = np.min(np.linalg.norm(local[:, None, :2] - curve[None], axis=2), axis=1)
        spacing = np.max(np.linalg.norm(np.diff(curve, axis=0), axis=1))
        assert dist.max() < spacing


def test_corner_rear_range_matches_law_of_cosines():
    L, alpha = 0.2, math.radians(40)
    for f in (0.2, 0.5, 1.0):
        a = cs.corner_rear_range(math.cos(alpha), L, f * L)
        b = f * L
        assert a**2 + b**2 + 2 * a * b * math.cos(alpha) == pytest.approx(L**2)
    assert cs.corner_rear_range(math.cos(alpha), L) == 0.0
