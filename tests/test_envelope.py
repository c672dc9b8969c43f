"""The 3DSE of one corner: closed forms against brute-force sweeps, exact queries,
the smooth conservative clearance (numpy and CasADi) and the deviation L_H."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry import envelope as ev

DEG = math.pi / 180.0
_WORST_GAP: list[float] = []


# ---------------------------------------------------------------------------------------
# independent brute force (sine rule on a beta grid; no slide-parameter formulas)
# ---------------------------------------------------------------------------------------
def sweep(alpha, L, n):
    """Link positions (rear (n,2), front (n,2)) on a uniform grid of the link angle."""
    if alpha == 0.0:
        a = np.linspace(L, 0.0, n)
        b = L - a
    else:
        beta = np.linspace(0.0, alpha, n)
        a = L * np.sin(alpha - beta) / math.sin(alpha)
        b = L * np.sin(beta) / math.sin(alpha)
    rear = np.stack([-a, np.zeros_like(a)], 1)
    front = b[:, None] * np.array([math.cos(alpha), math.sin(alpha)])
    return rear, front


def brute_dist(q, rear, front):
    d = front - rear
    ll = np.maximum(np.sum(d * d, 1), 1e-300)
    out = np.empty(len(q))
    for s in range(0, len(q), 128):
        qq = q[s : s + 128, None, :] - rear[None]
        t = np.clip(np.sum(qq * d[None], 2) / ll, 0.0, 1.0)
        out[s : s + 128] = np.min(np.linalg.norm(qq - t[..., None] * d[None], axis=2), 1)
    return out


def first_hits(pole, dirs, rear, front):
    """Distance along each ray from ``pole`` to the first swept segment it meets."""
    e = front - rear
    out = np.full(len(dirs), np.inf)
    for s in range(0, len(dirs), 64):
        d = dirs[s : s + 64, None, :]
        w = rear[None] - pole
        den = d[..., 0] * e[None, :, 1] - d[..., 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
            u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
        ok = (np.abs(den) > 1e-300) & (u >= 0.0) & (u <= 1.0) & (t > 0.0)
        out[s : s + 64] = np.min(np.where(ok, t, np.inf), axis=1)
    return out


def polyline_dist(q, poly):
    """Distance of points to a dense polyline (nearest vertex, then adjacent edges)."""
    tree = cKDTree(poly)
    _, k = tree.query(q)
    best = np.full(len(q), np.inf)
    for j in (-1, 0):
        a = poly[np.clip(k + j, 0, len(poly) - 1)]
        b = poly[np.clip(k + j + 1, 0, len(poly) - 1)]
        e = b - a
        ll = np.maximum(np.sum(e * e, 1), 1e-300)
        t = np.clip(np.sum((q - a) * e, 1) / ll, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - a - t[:, None] * e, axis=1))
    return best


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def corner_nodes(alpha, L, rng):
    R = random_rotation(rng)
    o = rng.normal(size=3)
    d1 = R[:, 0]
    d2 = R @ np.array([math.cos(alpha), math.sin(alpha), 0.0])
    return np.stack([o - L * d1, o, o + L * d2])


# ---------------------------------------------------------------------------------------
# envelope curve
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("alpha_deg", [5.0, 30.0, 60.0, 89.9, 90.0, 100.0, 120.0])
def test_envelope_curve_matches_brute_force_sweep(alpha_deg):
    alpha, L = alpha_deg * DEG, 0.1
    rear, front = sweep(alpha, L, 10_000)
    # pole on the inner side (in the convex region beyond the envelope)
    pole = 2.0 * L * np.array([-math.sin(alpha / 2), math.cos(alpha / 2)])
    p1 = rear[np.argmin(rear[:, 0])]
    p2 = front[np.argmax(np.linalg.norm(front, axis=1))]
    th1 = math.atan2(*(p1 - pole)[::-1])
    th2 = math.atan2(*(p2 - pole)[::-1])
    th = np.linspace(th1, th2, 1502)[1:-1]
    dirs = np.stack([np.cos(th), np.sin(th)], 1)
    brute = pole + first_hits(pole, dirs, rear, front)[:, None] * dirs
    curve = ev.envelope_curve(alpha, L, 200_001)
    # endpoints: rear joint extreme and front joint extreme of the sweep
    assert np.allclose(curve[0], p1, atol=1e-12) and np.allclose(curve[-1], p2, atol=1e-12)
    d_brute_to_curve = polyline_dist(brute, curve).max()
    samples = ev.envelope_curve(alpha, L, 1000)[1:-1]
    rad = samples - pole
    rn = np.linalg.norm(rad, axis=1)
    d_curve_to_brute = np.abs(first_hits(pole, rad / rn[:, None], rear, front) - rn).max()
    assert max(d_brute_to_curve, d_curve_to_brute) < 1e-6 * L


def test_envelope_is_tangent_to_the_link_at_the_tangent_offset():
    for alpha in (10 * DEG, 60 * DEG, 90 * DEG, 120 * DEG):
        L = 0.13
        um = ev.envelope_range(alpha)
        u = np.linspace(-um, um, 41)
        rear, front = ev.link_ends(alpha, L, u)
        d = (front - rear) / L
        assert np.allclose(np.linalg.norm(front - rear, axis=1), L, atol=1e-14)
        x = ev.envelope_point(alpha, L, u)
        s = ev.tangent_offset(alpha, L, u)
        assert np.allclose(rear + s[:, None] * d, x, atol=1e-14)
        assert np.all(s >= -1e-14) and np.all(s <= L + 1e-14)
        h = 1e-6
        dx = (ev.envelope_point(alpha, L, u + h) - ev.envelope_point(alpha, L, u - h)) / (2 * h)
        cross = dx[:, 0] * d[:, 1] - dx[:, 1] * d[:, 0]
        assert np.abs(cross).max() < 1e-8 * L
        beta = ev.slide_angle(alpha, u)
        assert np.allclose(np.arctan2(d[:, 1], d[:, 0]), beta, atol=1e-12)


def test_straight_and_near_straight_envelopes():
    L = 0.1
    c0 = ev.envelope_curve(0.0, L, 11)
    assert np.allclose(c0, np.column_stack([np.linspace(-L, L, 11), np.zeros(11)]))
    c1 = ev.envelope_curve(1e-7, L, 11)
    assert np.abs(c1 - c0).max() < 1e-7 * L
    assert np.allclose(ev.tangent_offset(0.0, L, np.array([-1.0, 0.0, 1.0])), [0.0, L / 2, L])
    assert np.isinf(ev.curvature_radius(0.0, L, 0.0))


def test_bend_limit_and_ray_model():
    L = 0.1
    # at 90 deg the envelope's end curvature radius vanishes
    assert ev.curvature_radius(90 * DEG, L, 1.0) == pytest.approx(0.0, abs=1e-15)
    assert ev.curvature_radius(89.9 * DEG, L, 1.0) == pytest.approx(2 * L / math.tan(89.9 * DEG))
    # beyond 90 deg the rear joint retreats to L / sin(alpha) and E meets the axis there
    a = 120 * DEG
    rear, _ = sweep(a, L, 20_001)
    assert -rear[:, 0].min() == pytest.approx(L / math.sin(a), rel=1e-8)
    curve = ev.envelope_curve(a, L, 5)
    assert np.allclose(curve[0], [-L / math.sin(a), 0.0], atol=1e-15)
    tang = ev.envelope_point(a, L, -ev.envelope_range(a) + 1e-7) - curve[0]
    assert math.atan2(tang[1], tang[0]) == pytest.approx(a - math.pi / 2, abs=1e-5)
    with pytest.raises(BadInputError):
        ev.envelope_curve(170 * DEG, L)


# ---------------------------------------------------------------------------------------
# construction and validation
# ---------------------------------------------------------------------------------------
def test_from_nodes_frame_and_angle():
    rng = np.random.default_rng(0)
    L, r = 0.12, 0.03
    nodes = corner_nodes(40 * DEG, L, rng)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    R = env.rotation
    assert env.alpha == pytest.approx(40 * DEG)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
    assert np.allclose(env.to_local(nodes[0]), [[-L, 0, 0]], atol=1e-12)
    loc2 = env.to_local(nodes[2])[0]
    assert loc2[2] == pytest.approx(0.0, abs=1e-12) and loc2[1] > 0
    assert np.allclose(env.to_world(env.to_local(nodes)), nodes)


def test_straight_corner_has_a_deterministic_frame():
    L = 0.1
    nodes = np.array([[0.0, 0, 0], [L, 0, 0], [2 * L, 0, 0]])
    e1 = ev.SafetyEnvelope.from_nodes(*nodes, L, 0.02)
    e2 = ev.SafetyEnvelope.from_nodes(*nodes, L, 0.02)
    assert e1.alpha == 0.0 and np.array_equal(e1.rotation, e2.rotation)
    assert np.allclose(e1.rotation[:, 0], [1, 0, 0])
    assert np.allclose(e1.rotation.T @ e1.rotation, np.eye(3))
    pts = np.array([[L, 0.019, 0.0], [L, 0.0, 0.019], [2.01 * L, 0, 0], [L, 0.021, 0.0]])
    assert e1.contains(pts).tolist() == [True, True, True, False]


def test_bad_inputs_raise_bad_input_error():
    L, r = 0.1, 0.02
    good = np.array([[-L, 0, 0], [0.0, 0, 0], [L, 0.0, 0]])
    with pytest.raises(BadInputError) as e:
        ev.SafetyEnvelope.from_nodes(good[0] * 0.5, good[1], good[2], L, r)
    assert e.value.field == "t_prev"
    env = ev.SafetyEnvelope.from_nodes(good[0] * 0.5, good[1], good[2], L, r, length_rtol=None)
    assert env.link_length == L
    with pytest.raises(BadInputError):
        ev.SafetyEnvelope.from_nodes(good[1], good[1], good[2], L, r)
    with pytest.raises(BadInputError) as e:
        ev.SafetyEnvelope.from_nodes(*good, L, -1.0)
    assert e.value.field == "link_radius"
    with pytest.raises(BadInputError):
        ev.SafetyEnvelope.from_nodes(good[0], good[1], [np.nan, 0, 0], L, r)
    sharp = np.array(
        [[-L, 0, 0], [0.0, 0, 0], [L * math.cos(170 * DEG), L * math.sin(170 * DEG), 0]]
    )
    with pytest.raises(BadInputError) as e:
        ev.SafetyEnvelope.from_nodes(*sharp, L, r)
    assert e.value.field == "alpha"
    with pytest.raises(BadInputError):
        env.contains(np.zeros((4, 2)))
    with pytest.raises(BadInputError):
        ev.SmoothOptions(n_lines=12)
    with pytest.raises(BadInputError):
        ev.smooth_clearance(np.zeros((2, 3)), np.zeros((1, 3)), L, r)


# ---------------------------------------------------------------------------------------
# exact membership and distance
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "alpha_deg,L,r",
    [(0, 0.1, 0.02), (30, 0.1, 0.02), (75, 0.1285, 0.05), (89.9, 0.1, 0.02), (90, 0.1285, 0.05),
     (100, 0.1, 0.03), (120, 0.05, 0.08)],
)  # fmt: skip
def test_contains_and_distance_match_brute_force(alpha_deg, L, r):
    rng = np.random.default_rng(1)
    alpha = alpha_deg * DEG
    nodes = corner_nodes(alpha, L, rng)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    am = L / math.sin(alpha) if alpha > math.pi / 2 else L
    loc = rng.uniform(
        [-am - 1.5 * r, -1.5 * r, -1.5 * r], [L + 1.5 * r, L + 1.5 * r, 1.5 * r], (4000, 3)
    )
    rear, front = sweep(alpha, L, 4001)
    db = brute_dist(loc[:, :2], rear, front)  # >= exact, by at most the grid error
    de = env.centreline_distance(env.to_world(loc))
    assert np.all(db - de >= -1e-15)
    assert np.max(db - de) < 2e-4 * L  # grid error of the 4001-position sweep
    inside = env.contains(env.to_world(loc))
    truth = (db <= r) & (np.abs(loc[:, 2]) <= r)
    clear = np.abs(db - r) > 2e-4 * L
    assert np.array_equal(inside[clear], truth[clear])
    sd = env.signed_distance(env.to_world(loc))
    assert np.array_equal(sd <= 0, inside)
    # exact outside: against the refined (continuous) brute-force distance
    out = np.nonzero(~inside)[0][:200]
    dref = ev._refined_sweep_dist(alpha, L, loc[out, :2])
    d2 = np.maximum(dref - r, 0.0)
    dz = np.maximum(np.abs(loc[out, 2]) - r, 0.0)
    assert np.allclose(sd[out], np.hypot(d2, dz), atol=1e-8 * L)


@settings(max_examples=60, deadline=None)
@given(
    alpha=st.floats(0.0, 100 * DEG),
    L=st.floats(0.05, 0.3),
    r=st.floats(0.005, 0.08),
    u=st.floats(-1.0, 1.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_points_of_every_swept_capsule_are_inside(alpha, L, r, u, seed):
    rng = np.random.default_rng(seed)
    nodes = corner_nodes(alpha, L, rng)
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    rear, front = ev.link_ends(env.alpha, L, u)  # u in [-1, 1] covers the whole slide
    rear = np.append(rear, 0.0)
    front = np.append(front, 0.0)
    t = rng.uniform(0.0, 1.0, 200)[:, None]
    v = rng.normal(size=(200, 3))
    v *= (r * rng.uniform(0.0, 1.0, (200, 1)) ** (1 / 3)) / np.linalg.norm(v, axis=1, keepdims=True)
    ends = rng.uniform(0, 1, (200, 1)) < 0.2  # some points in the end spheres
    base = np.where(ends, np.where(t < 0.5, rear, front), rear + t * (front - rear))
    pts = env.to_world(base + v * (1 - 1e-9))
    assert env.contains(pts).all()


@settings(max_examples=15, deadline=None)
@given(alpha=st.floats(0.0, 100 * DEG), L=st.floats(0.05, 0.3), r=st.floats(0.005, 0.08))
def test_boundary_of_omega_is_tight(alpha, L, r):
    gap = ev.tightness_gap(alpha, L, r, n=60)
    _WORST_GAP.append(gap / L)
    assert gap < 1e-9 * L


def test_report_worst_tightness_gap():
    cases = [(60 * DEG, 0.1, 0.02), (89.9 * DEG, 0.1, 0.05), (90 * DEG, 0.1285, 0.05)]
    gaps = [ev.tightness_gap(a, L, r, n=80) / L for a, L, r in cases]
    worst = max(gaps + _WORST_GAP)
    print(f"\nworst tightness gap of the 3DSE boundary: {worst:.2e} L")
    assert worst < 1e-9


def test_area_volume_and_centreline_area():
    L, r = 0.1, 0.02
    straight = ev.SafetyEnvelope(0.0, np.zeros(3), np.eye(3), L, r)
    assert straight.area() == pytest.approx(4 * L * r + math.pi * r * r, rel=1e-12)
    assert straight.volume() == pytest.approx(straight.area() * 2 * r)
    for a in (30 * DEG, 90 * DEG, 120 * DEG):
        env = ev.SafetyEnvelope(a, np.zeros(3), np.eye(3), L, r)
        poly = env.outline(20_000)
        x, y = poly[:, 0], poly[:, 1]
        shoelace = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        assert env.area() == pytest.approx(shoelace, rel=1e-6)
        # independent: grid count of exact membership
        xs = np.linspace(x.min(), x.max(), 700)
        ys = np.linspace(y.min(), y.max(), 700)
        gx, gy = np.meshgrid(xs, ys)
        g = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        cell = (xs[1] - xs[0]) * (ys[1] - ys[0])
        assert env.contains(g).sum() * cell == pytest.approx(env.area(), rel=5e-3)
        e = ev.envelope_curve(a, L, 20_001)
        p = np.vstack([e[::-1], [[0.0, 0.0]]])
        s_area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        assert env.centreline_area() == pytest.approx(s_area, rel=1e-6)


def test_mesh_is_closed_and_encloses_the_volume():
    rng = np.random.default_rng(3)
    L, r = 0.1285, 0.05
    env = ev.SafetyEnvelope.from_nodes(*corner_nodes(85 * DEG, L, rng), L, r)
    v, f = env.mesh(300)
    edges = {}
    for tri in f:
        for i in range(3):
            key = (int(tri[i]), int(tri[(i + 1) % 3]))
            edges[key] = edges.get(key, 0) + 1
    assert all(c == 1 for c in edges.values())
    assert all((b, a) in edges for a, b in edges)
    vol = np.sum(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]]))) / 6
    assert vol == pytest.approx(env.volume(), rel=1e-3)
    assert np.abs(env.signed_distance(v[:-2])).max() < 1e-12
    # fan triangles of the caps are positively oriented (valid triangulation)
    loc = env.to_local(v)
    t = loc[f[: len(f) // 4]]
    e1, e2 = t[:, 1, :2] - t[:, 0, :2], t[:, 2, :2] - t[:, 0, :2]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    assert np.all(area > 0)


def test_mesh_works_with_coal():
    coal = pytest.importorskip("coal")
    L, r = 0.1, 0.02
    env = ev.SafetyEnvelope(60 * DEG, np.zeros(3), np.eye(3), L, r)
    v, f = env.mesh(200)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(f), len(v))
    bvh.addVertices(v)
    bvh.addTriangles(f)
    bvh.endModel()
    p = np.array([0.0, -0.1, 0.0])
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    d = coal.distance(
        bvh, coal.Transform3s(), coal.Sphere(1e-6), coal.Transform3s(np.eye(3), p), req, res
    )
    assert d + 1e-6 == pytest.approx(env.signed_distance(p[None])[0], abs=1e-4)


def test_convex_pieces_cover_the_outline():
    env = ev.SafetyEnvelope(70 * DEG, np.zeros(3), np.eye(3), 0.1, 0.02)
    pieces = env.convex_pieces(64)
    total = 0.0
    for pc in pieces:
        q = pc[: len(pc) // 2, :2]
        assert ev._is_convex_ccw(q)
        total += 0.5 * np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1])
    poly = env.outline(64)
    ref = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    assert total == pytest.approx(ref, rel=1e-9)


# ---------------------------------------------------------------------------------------
# deviation L_H and the pipeline baseline
# ---------------------------------------------------------------------------------------
def brute_deviation(alpha, L):
    rear, front = sweep(alpha, L, 1001)
    t = np.linspace(0, 1, 801)[None, :, None]
    pts = (rear[:, None] + t * (front - rear)[:, None]).reshape(-1, 2)
    poly = np.array([[-L, 0.0], [0.0, 0.0], [L * math.cos(alpha), L * math.sin(alpha)]])
    d = np.minimum(
        ev._seg_dist(pts[:, 0], pts[:, 1], *poly[0], *poly[1]),
        ev._seg_dist(pts[:, 0], pts[:, 1], *poly[1], *poly[2]),
    )
    return d.max()


@pytest.mark.parametrize("alpha_deg", [0.0, 30.0, 60.0, 90.0, 120.0])
def test_deviation_matches_brute_force(alpha_deg):
    a, L = alpha_deg * DEG, 0.1
    lh = ev.deviation_hausdorff(a, L)
    assert lh == pytest.approx(brute_deviation(a, L), abs=1e-6 * L)
    if a <= math.pi / 2:
        assert lh == pytest.approx(0.5 * L * math.sin(a / 2), abs=1e-15)


def test_deviation_properties():
    assert ev.deviation_hausdorff(0.0, 0.1) == 0.0
    a = np.linspace(0, 90, 91) * DEG
    lh = np.array([ev.deviation_hausdorff(x, 0.1) for x in a])
    assert np.all(np.diff(lh) > 0)
    for x in (10 * DEG, 60 * DEG, 110 * DEG):
        v = [ev.deviation_hausdorff(x, L) for L in (0.08, 0.1, 0.14)]
        assert v[0] / 0.08 == pytest.approx(v[2] / 0.14, rel=1e-9)
        assert v[1] / 0.1 == pytest.approx(v[2] / 0.14, rel=1e-9)


def test_pipeline_radius_and_summary():
    L, r = 0.1, 0.02
    nodes = np.array([[0, 0, 0], [L, 0, 0], [L + L * math.cos(0.5), L * math.sin(0.5), 0]])
    nodes = np.vstack([nodes, nodes[-1] + [0, 0, L]])
    a2 = ev.deflection_angle(nodes[1], nodes[2], nodes[3])
    expect = max(ev.deviation_hausdorff(0.5, L), ev.deviation_hausdorff(a2, L)) + r
    assert ev.pipeline_radius(nodes, L, r) == pytest.approx(expect)
    assert ev.pipeline_radius(nodes[:2], L, r) == r
    s = ev.summarize(60 * DEG, L, r)
    assert s.deviation == pytest.approx(0.025)
    assert s.pipeline_radius == pytest.approx(0.045)
    assert s.pipeline_area > s.area and s.area_ratio > 1
    assert s.volume == pytest.approx(s.area * 2 * r)
    # pipeline section: closed form against the numeric union of two capsules
    a, R = 60 * DEG, 0.05
    closed = ev._pipeline_area(a, L, R)
    caps = [(np.array([-L, 0.0]), np.zeros(2)), (np.zeros(2), L * np.array([0.5, math.sqrt(0.75)]))]
    num = sum(
        ev._green_outside(
            ev._capsule_boundary(p, q, R, 20000),
            *caps[1 - k],
            R * (1 - 1e-9 if k == 0 else 1 + 1e-9),
        )
        for k, (p, q) in enumerate(caps)
    )
    assert closed == pytest.approx(num, rel=1e-4)
    # pipeline tube volume: closed form against slicing the section areas
    tt, ww = np.polynomial.legendre.leggauss(40)
    sl = 0.5 * math.pi * tt
    vol = (
        0.5
        * math.pi
        * sum(
            w * ev._pipeline_area(a, L, R * math.cos(x)) * R * math.cos(x)
            for x, w in zip(sl, ww, strict=True)
        )
    )
    assert ev._pipeline_volume(a, L, R) == pytest.approx(vol, rel=1e-6)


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
    g = ev.smooth_clearance(nodes, pts, L, r, gradient=False)
    sd = env.signed_distance(pts)
    inside = env.contains(pts)
    tol = 1e-12 * L
    assert np.all(g[inside] <= tol)
    assert np.all(g[~inside] <= sd[~inside] + tol)


@pytest.mark.parametrize(
    "alpha_deg,L,r", [(60, 0.1, 0.02), (85, 0.1285, 0.05), (95, 0.1, 0.03), (120, 0.1, 0.02)]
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
    g = ev.smooth_clearance(nodes, pts, L, r, gradient=False)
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
    sc = ev.smooth_clearance(nodes, pts, L, r)
    h = 1e-7
    fd_n = np.zeros((40, 3, 3))
    for i in range(3):
        for k in range(3):
            nn = nodes.copy()
            nn[i, k] += h
            gp = ev.smooth_clearance(nn, pts, L, r, gradient=False)
            nn[i, k] -= 2 * h
            gm = ev.smooth_clearance(nn, pts, L, r, gradient=False)
            fd_n[:, i, k] = (gp - gm) / (2 * h)
    fd_p = np.zeros((40, 3))
    for k in range(3):
        pp = pts.copy()
        pp[:, k] += h
        gp = ev.smooth_clearance(nodes, pp, L, r, gradient=False)
        pp[:, k] -= 2 * h
        gm = ev.smooth_clearance(nodes, pp, L, r, gradient=False)
        fd_p[:, k] = (gp - gm) / (2 * h)
    scale = 1.0 + np.abs(sc.grad_nodes).max()
    assert np.abs(fd_n - sc.grad_nodes).max() < 1e-6 * scale
    assert np.abs(fd_p - sc.grad_point).max() < 1e-6
    assert np.array_equal(sc.value, ev.smooth_clearance(nodes, pts, L, r, gradient=False))


@pytest.mark.parametrize("alpha_deg", [0.0, 1.2, 60.0, 95.0])
def test_casadi_clearance_equals_numpy(alpha_deg):
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(6)
    L, r = 0.1, 0.02
    nodes = corner_nodes(alpha_deg * DEG, L, rng)
    pts = nodes[1] + rng.uniform(-0.12, 0.12, (25, 3))
    sc = ev.smooth_clearance(nodes, pts, L, r)
    t0, t1, t2 = (ca.SX.sym(n, 3) for n in ("t0", "t1", "t2"))
    P = ca.SX.sym("P", 3, 25)
    f = ca.Function("f", [t0, t1, t2, P], [ev.smooth_clearance_casadi(t0, t1, t2, P, L, r)])
    assert np.allclose(np.array(f(*nodes, pts.T)).ravel(), sc.value, atol=1e-15, rtol=0)
    F = ev.clearance_function(L, r, 25)
    g, gn, gp = (np.array(v) for v in F(*nodes, pts.T))
    assert np.allclose(g.ravel(), sc.value, atol=1e-15, rtol=0)
    assert np.allclose(gn.T.reshape(25, 3, 3), sc.grad_nodes, atol=1e-12, rtol=1e-12)
    assert np.allclose(gp.T, sc.grad_point, atol=1e-12, rtol=1e-12)
    # MX symbols work too
    m0, m1, m2 = (ca.MX.sym(n, 3) for n in ("m0", "m1", "m2"))
    mp = ca.MX.sym("mp", 3, 25)
    fm = ca.Function("fm", [m0, m1, m2, mp], [ev.smooth_clearance_casadi(m0, m1, m2, mp, L, r)])
    assert np.allclose(np.array(fm(*nodes, pts.T)).ravel(), sc.value, atol=1e-14)


def test_smooth_clearance_has_no_nan_in_degenerate_configurations():
    L, r = 0.1, 0.02
    straight = np.array([[-L, 0, 0], [0.0, 0, 0], [L, 0, 0]])
    a = 60 * DEG
    bent = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0]])
    for nodes in (straight, bent):
        pts = np.vstack([nodes, [[0, r, 0], [0, 0, r], [-L, 1e-12, 0], [0.5 * L, 0.0, 0.0]]])
        sc = ev.smooth_clearance(nodes, pts, L, r)
        assert np.all(np.isfinite(sc.value))
        assert np.all(np.isfinite(sc.grad_nodes)) and np.all(np.isfinite(sc.grad_point))


def test_smooth_clearance_is_continuous_through_the_straight_blend():
    L, r = 0.1, 0.02
    p = np.array([[0.0, 0.05, 0.01], [-0.05, -0.03, 0.0], [0.12, 0.0, 0.0]])
    vals = []
    for a in np.linspace(0.0, 3 * DEG, 301):
        nodes = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0]])
        vals.append(ev.smooth_clearance(nodes, p, L, r, gradient=False))
    jumps = np.abs(np.diff(np.array(vals), axis=0)).max()
    assert jumps < 2e-4


def test_smooth_clearance_margin_is_small_in_the_regular_regime():
    L, r = 0.1285, 0.05
    for a in (10 * DEG, 30 * DEG, 60 * DEG):
        mu = ev.conservative_margin(a, L, r)
        print(f"\nconservative margin at {a / DEG:.0f} deg: {mu * 1e3:.3f} mm")
        assert 0.0 <= mu < 3e-3 * L
    # the certificate is exact far away along the outer offset line: g == sd
    env = ev.SafetyEnvelope(60 * DEG, np.zeros(3), np.eye(3), L, r)
    nodes = np.array([[-L, 0, 0], [0, 0, 0], [L * 0.5, L * math.sqrt(0.75), 0]])
    p = np.array([[-0.05, -0.2, 0.0]])
    assert ev.smooth_clearance(nodes, p, L, r, gradient=False)[0] == pytest.approx(
        env.signed_distance(p)[0], abs=1e-12
    )


# ---------------------------------------------------------------------------------------
# light import and drawing
# ---------------------------------------------------------------------------------------
def test_import_does_not_pull_heavy_modules():
    code = (
        "import sys, hrm_opt.geometry.envelope; print(','.join(m for m in ('matplotlib', 'casadi', 'scipy')"
        " if m in sys.modules))"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    )
    assert "matplotlib" not in out.stdout


def test_plot_envelope_draws():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    ax = ev.plot_envelope(60 * DEG, 0.1, 0.02, scale=1000.0, show_pipeline=True, label="60")
    assert len(ax.lines) > 5
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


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
    pts = np.array(ev.envelope_points(tp, tc, tn, L, fr))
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
    # the CasADi backend gives the same numbers
    x = [ca.SX.sym(n, 3) for n in ("a", "b", "c")]
    f = ca.Function("f", x, [ca.horzcat(*ev.envelope_points(*x, L, fr)).T])
    np.testing.assert_allclose(np.asarray(f(tp, tc, tn)), pts, atol=1e-12)


def test_corner_rear_range_matches_law_of_cosines():
    L, alpha = 0.2, math.radians(40)
    for f in (0.2, 0.5, 1.0):
        a = ev.corner_rear_range(math.cos(alpha), L, f * L)
        b = f * L
        assert a**2 + b**2 + 2 * a * b * math.cos(alpha) == pytest.approx(L**2)
    assert ev.corner_rear_range(math.cos(alpha), L) == 0.0
