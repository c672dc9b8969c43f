"""The reference's entry turn: the corner that leaves the straight arm, in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.reference import _entry_tangent, fillet_polyline

R = 0.142  # the fillet radius of hrm18's bend limit


@given(st.floats(-1.0, 3.0), st.floats(0.0, 3.0), st.floats(0.0, 2 * math.pi))
def test_entry_tangent_meets_its_definition(u, w, roll):
    """``V = P0 + c h`` with ``c = R tan(theta / 2)``, ``theta`` the turn at ``V`` towards
    ``d``, and ``d`` beyond the arc's end - or no arc of radius ``R`` reaches ``d``."""
    h = np.array([1.0, 0.0, 0.0])
    n = np.array([0.0, math.cos(roll), math.sin(roll)])
    d = u * h + w * n
    centre_gap = math.hypot(u, w - R) - R  # d's distance outside the arc's circle
    try:
        c = _entry_tangent(d, h, R)
    except BadInputError as exc:
        assert centre_gap <= 1e-6 or u < 0 or w < 1e-9, (u, w)
        assert "bend limit" in exc.reason
        return
    assert c >= 0.0
    if c == 0.0:
        assert w <= 1e-12 and u >= 0
        return
    to_d = d - c * h
    theta = math.acos(float(np.clip(to_d @ h / np.linalg.norm(to_d), -1, 1)))
    assert c == pytest.approx(R * math.tan(theta / 2), rel=1e-7, abs=1e-9)
    assert np.linalg.norm(to_d) >= c - 1e-9  # the arc ends before d


@pytest.mark.parametrize("d", [(-0.5, 0.0, 0.0), (0.0, 0.002, 0.0), (0.01, 0.1, 0.0)])
def test_no_turn_reaches_points_behind_or_beside_the_tip(d):
    with pytest.raises(BadInputError, match="cannot leave the straight arm"):
        _entry_tangent(np.array(d), np.array([1.0, 0.0, 0.0]), R)


def test_fillet_starts_along_the_heading_and_stays_within_the_bend():
    pts = np.array([[0.0, 0, 0], [0.6, 0.4, 0], [1.2, 0.4, 0]])
    curve = fillet_polyline(pts, R, 0.005, heading=[1.0, 0.0, 0.0])
    first = curve[1] - curve[0]
    assert first[0] > 0 and abs(math.atan2(first[1], first[0])) <= 0.005 / (2 * R) * 1.05
    assert np.linalg.norm(curve[-1] - pts[-1]) < 1e-9
    step = np.diff(curve, axis=0)
    turn = np.arccos(np.clip(np.sum(step[1:] * step[:-1], axis=1) / (
        np.linalg.norm(step[1:], axis=1) * np.linalg.norm(step[:-1], axis=1)), -1, 1))  # fmt: skip
    assert turn.max() <= 0.005 / R * 1.05  # curvature at most 1 / R


def test_too_close_corners_name_the_corners():
    pts = np.array([[0.0, 0, 0], [0.5, 0.0, 0], [0.5, 0.05, 0], [1.0, 0.05, 0]])
    with pytest.raises(BadInputError, match=r"are 0\.050 m apart, too close for their fillets"):
        fillet_polyline(pts, R, 0.005, heading=[1.0, 0.0, 0.0])
