"""Discretisation (eq. 12) and the sliding window (eq. 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.tracking import (
    NodePath,
    SlidingWindow,
    deflection_angles,
    discretize,
    march_nodes,
    march_nodes_batch,
)


def _sine(start, length=0.95, amplitude=0.0833, wavelength=1.2, n=600):
    s = np.linspace(0, length, n)
    return np.column_stack(
        [start[0] + s, amplitude * np.sin(2 * np.pi * s / wavelength), np.zeros(n)]
    )


def _point_polyline_distance(p, poly):
    a, b = poly[:-1], poly[1:]
    e = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, e) / np.einsum("ij,ij->i", e, e), 0, 1)
    return np.min(np.linalg.norm(p - (a + t[:, None] * e), axis=1))


def test_discretize_exact_spacing_on_the_curve(hrm18):
    start = hrm18.nodes(hrm18.neutral())[-1]
    curve = _sine(start)
    path = discretize(curve, hrm18.link_length)
    gaps = np.linalg.norm(np.diff(path.nodes, axis=0), axis=1)
    np.testing.assert_allclose(gaps, hrm18.link_length, atol=1e-12)
    for node in path.nodes[:-1]:
        assert _point_polyline_distance(node, curve) < 1e-12
    np.testing.assert_allclose(path.end, curve[-1], atol=1e-12)
    assert 0 < path.goal_fraction <= 1
    assert path.length == pytest.approx((path.k - 1 + path.goal_fraction) * hrm18.link_length)


#: one polyline segment: length [m] and direction (polar, azimuth angles [rad])
SEGMENT = st.tuples(st.floats(1e-3, 1.0), st.floats(0.0, math.pi), st.floats(-math.pi, math.pi))


@settings(max_examples=30, deadline=None)
@given(st.floats(0.05, 0.3), st.lists(SEGMENT, min_size=1, max_size=6))
def test_discretize_property(link_length, segments):
    """Every polyline of non-degenerate segments is discretised (never refused): links of
    exactly L_D, nodes on the curve, the curve's end on the last link."""
    steps = [
        d * np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
        for d, th, ph in segments
    ]
    curve = np.cumsum(np.vstack([[0.0, 0.0, 0.0], steps]), axis=0)
    path = discretize(curve, link_length)
    gaps = np.linalg.norm(np.diff(path.nodes, axis=0), axis=1)
    assert len(gaps) >= 1
    np.testing.assert_allclose(gaps, link_length, atol=1e-9)
    for node in path.nodes[:-1]:
        assert _point_polyline_distance(node, curve) < 1e-9
    assert 0 < path.goal_fraction <= 1
    np.testing.assert_allclose(path.end, curve[-1], atol=1e-9)


def test_discretize_refuses_what_it_cannot_discretise():
    line = np.array([[0.0, 0.0, 0.0], [0.25, 0.0, 0.0]])
    with pytest.raises(BadInputError, match="farther than one link from its last node"):
        discretize(line, 0.1, end=[0.25, 0.5, 0.0])
    with pytest.raises(BadInputError, match="at least 2 finite"):
        discretize(line[:1], 0.1)
    with pytest.raises(BadInputError, match="at least 2 finite"):
        discretize(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]), 0.1)
    with pytest.raises(BadInputError, match="link length must be positive"):
        discretize(line, 0.0)
    with pytest.raises(BadInputError, match="more than 2 nodes"):
        discretize(line, 0.01, max_nodes=2)


def test_deflection_angles():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [1 + math.cos(0.3), math.sin(0.3), 0]])
    assert deflection_angles(nodes)[0] == pytest.approx(0.3)


@pytest.fixture(scope="module")
def window(hrm18):
    start = hrm18.nodes(hrm18.neutral())[-1]
    path = discretize(_sine(start), hrm18.link_length)
    return SlidingWindow(hrm18, path)


def test_link_lengths_preserved_at_every_window_fraction(window, hrm18):
    d = np.linspace(0, window.travel_max, 997)
    nodes = window.nodes_at(d)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(nodes, axis=1), axis=2), hrm18.link_length, atol=1e-9
    )


def test_every_node_stays_on_the_polyline(window):
    d = np.linspace(0, window.travel_max, 101)
    for P in window.nodes_at(d):
        for node in P:
            assert _point_polyline_distance(node, window.track) < 1e-9


def test_fk_of_q_puts_joint_centres_on_the_polyline(window, hrm18):
    d = np.linspace(0, window.travel_max, 61)
    qs = window.configurations(d)
    for q, expected in zip(qs, window.nodes_at(d), strict=True):
        fk = hrm18.nodes(q)
        np.testing.assert_allclose(fk, expected, atol=1e-9)
        for node in fk:
            assert _point_polyline_distance(node, window.track) < 1e-9
    np.testing.assert_allclose(qs[:, 0], d, atol=1e-12)  # the base travel is d_B


def test_q_is_continuous(window):
    d = np.linspace(0, window.travel_max, 4001)
    qs = window.configurations(d)
    step = np.abs(np.diff(qs, axis=0)).max()
    assert step < 5 * (d[1] - d[0]) / window.L  # a fraction of a radian per link length


def test_tip_reaches_the_end(window):
    tip = window.nodes_at([window.travel_max])[0, -1]
    np.testing.assert_allclose(tip, window.path.end, atol=1e-9)


def test_base_line_violation_is_reported(hrm18):
    start = hrm18.nodes(hrm18.neutral())[-1]
    path = discretize(_sine(start, length=1.4), hrm18.link_length)
    assert path.k > hrm18.n_joints
    with pytest.raises(BadInputError, match="line of travel"):
        SlidingWindow(hrm18, path).check_base_line()


def test_window_needs_a_platform(hrm16):
    path = NodePath(hrm16.nodes(hrm16.neutral())[-2:], hrm16.link_length)
    with pytest.raises(BadInputError, match="platform"):
        SlidingWindow(hrm16, path)


def test_a_base_stopping_on_a_vertex_needs_no_segment_beyond(hrm18):
    """k = N + 1 links ending at T_k (f = 1): the base stops exactly on T_1, so T_1 must
    be on its line of travel and T_2 need not be."""
    L, n = hrm18.link_length, hrm18.n_joints
    start = hrm18.nodes(hrm18.neutral())[-1]
    nodes = [start, start + [L, 0.0, 0.0]]
    turn = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    for _ in range(n):
        nodes.append(nodes[-1] + L * turn)
    path = NodePath(np.array(nodes), L, 1.0)
    window = SlidingWindow(hrm18, path)
    assert window.travel_max == pytest.approx((n + 1) * L)
    window.check_base_line()  # T_2 is off the line: fine, the base never leaves T_1
    bent = np.array(nodes)
    bent[1] += [0.0, 0.01, 0.0]  # T_1 off the line: the base would have to leave it
    bent[2:] += [0.0, 0.01, 0.0]
    with pytest.raises(BadInputError, match="T_1 is 0.01 m off the line"):
        SlidingWindow(hrm18, NodePath(bent, L, 1.0)).check_base_line()


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.05, 0.3),
    st.lists(st.lists(SEGMENT, min_size=3, max_size=3), min_size=1, max_size=6),
    st.integers(2, 6),
)
def test_the_batched_march_finds_the_nodes_of_the_march(link_length, polylines, limit):
    """march_nodes_batch (the geometric method's vectorised candidates) against
    march_nodes (what discretize uses), polyline by polyline: the same number of nodes and
    the same nodes."""
    curves = []
    for segments in polylines:
        steps = [
            d * np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
            for d, th, ph in segments
        ]
        curves.append(np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]))
    nodes, count = march_nodes_batch(np.array(curves), link_length, limit)
    for i, curve in enumerate(curves):
        ref, _ = march_nodes(curve, link_length, limit)
        assert count[i] == len(ref)
        np.testing.assert_allclose(nodes[i, : count[i]], np.array(ref), rtol=0, atol=1e-12)
        assert np.all(np.isnan(nodes[i, count[i] :]))


def test_deflection_angles_of_a_stack_are_those_of_each_polyline():
    rng = np.random.default_rng(3)
    stack = rng.normal(size=(4, 3, 6, 3))
    got = deflection_angles(stack)
    assert got.shape == (4, 3, 4)
    for i in range(4):
        for j in range(3):
            assert np.array_equal(got[i, j], deflection_angles(stack[i, j]))
