"""The exact 3DSE of one corner: closed forms against brute-force sweeps, exact queries,
areas and meshes, and the deviation L_H."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry import envelope as ev
from hrm_opt.geometry.sweep import _refined_sweep_dist as refined_sweep_dist
from hrm_opt.geometry.sweep import tightness_gap

from ..sweeps import brute_dist, corner_nodes, first_hits, polyline_dist, random_rotation, sweep  # noqa: F401

DEG = math.pi / 180.0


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
    dref = refined_sweep_dist(alpha, L, loc[out, :2])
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
    gap = tightness_gap(alpha, L, r, n=60)
    assert gap < 1e-9 * L


#: Corners that stress the exact boundary: straight, the swallowtail's onset just below
#: and at a right angle, the paper's link (0.1285 m), the widest bend and the thinnest and
#: thickest links of the range above (alpha [deg], L [m], d_w [m]).
TIGHTNESS_CASES = [
    (0.0, 0.1, 0.02),
    (60.0, 0.1, 0.02),
    (89.9, 0.1, 0.05),
    (90.0, 0.1285, 0.05),
    (100.0, 0.3, 0.005),
    (100.0, 0.05, 0.08),
]


def test_report_worst_tightness_gap():
    """The worst gap over fixed corners (its own cases: no other test's data)."""
    gaps = [tightness_gap(a * DEG, L, r, n=80) / L for a, L, r in TIGHTNESS_CASES]
    worst = max(gaps)
    print(f"\nworst tightness gap of the 3DSE boundary: {worst:.2e} L")
    assert worst < 1e-9, dict(zip(TIGHTNESS_CASES, gaps, strict=True))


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
