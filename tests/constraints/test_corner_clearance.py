"""The 3DSE corner clearance: both evaluation strategies against the exact 3DSE distance and
against each other; the surface refinement; the numeric twin against a whole scene."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hrm_opt.constraints.corner_clearance import SceneClearance, surface_clearance
from hrm_opt.constraints.smooth_envelope import conservative_margin
from hrm_opt.geometry.envelope import SafetyEnvelope
from hrm_opt.geometry.obstacles import Box, Cylinder, Mesh, Sphere
from hrm_opt.geometry.scene import Scene
from hrm_opt.geometry.surface import SurfaceHierarchy, cover_radius, split

from ..sweeps import random_rotation

L, R = 0.1285, 0.05


def _corner(alpha, rng):
    Rm = random_rotation(rng)
    o = rng.normal(scale=0.2, size=3)
    d1 = Rm[:, 0]
    d2 = Rm @ np.array([math.cos(alpha), math.sin(alpha), 0.0])
    return np.stack([o - L * d1, o, o + L * d2]), Rm, o


def _exact_clearance(nodes, obstacle, spacing=0.0015):
    """An upper bound of the true clearance, tight to about ``spacing``: the smaller of
    the obstacle's surface samples against the exact 3DSE distance, and the 3DSE's
    boundary samples against the obstacle's exact signed distance."""
    env = SafetyEnvelope.from_nodes(*nodes, L, R)
    a = float(env.signed_distance(obstacle.surface_points(spacing)).min())
    verts, _ = env.mesh(800)
    b = float(obstacle.signed_distance(verts).min())
    return min(a, b)


def _place(kind, nodes, Rm, rng, gap):
    """An obstacle ``gap`` [m] (about) beyond the 3DSE, on its outer or inner side."""
    o = nodes[1]
    side = Rm[:, 1] * (1.0 if rng.uniform() < 0.5 else -1.0)
    offset = Rm[:, 2] * rng.uniform(-0.3, 0.3) * R
    if kind == "sphere":
        rad = rng.uniform(0.02, 0.05)
        return Sphere.make("s", o + side * (R + gap + rad + 0.02) + offset, rad)
    if kind == "cylinder":
        rad = rng.uniform(0.02, 0.04)
        return Cylinder.make("c", o + side * (R + gap + rad + 0.02), Rm[:, 2], rad, 0.3)
    size = rng.uniform(0.03, 0.08, size=3)
    return Box.make("b", o + side * (R + gap + 0.5 * size.max() + 0.02), size, Rm)


@settings(max_examples=30, deadline=None)
@given(
    alpha=st.floats(math.radians(5.0), math.radians(80.0)),
    kind=st.sampled_from(["sphere", "cylinder", "box"]),
    gap=st.floats(0.0, 0.03),
    seed=st.integers(0, 10_000),
)
def test_sampled_strategy_is_a_tight_lower_bound(alpha, kind, gap, seed):
    rng = np.random.default_rng(seed)
    nodes, Rm, _ = _corner(alpha, rng)
    obs = _place(kind, nodes, Rm, rng, gap)
    sc = SceneClearance(Scene([obs]), L, R, reach=1.0)
    value = sc.corner(*nodes).value
    exact = _exact_clearance(nodes, obs)
    assume(exact > -0.01)
    _, rho = sc.mid.sample(*nodes)
    assert value <= exact + 1e-9  # conservative
    assert value >= exact - float(rho[0]) - 2e-3  # and not by more than the sample cover


def _as_mesh(obstacle):
    v, f = obstacle.triangles(24)
    return Mesh.make(obstacle.name + "_mesh", v, f)


@settings(max_examples=15, deadline=None)
@given(
    alpha=st.floats(math.radians(5.0), math.radians(75.0)),
    kind=st.sampled_from(["sphere", "box"]),
    gap=st.floats(0.0, 0.03),
    seed=st.integers(0, 10_000),
)
def test_smooth_strategy_is_a_tight_lower_bound_and_agrees_with_the_sampled_one(
    alpha, kind, gap, seed
):
    rng = np.random.default_rng(seed)
    nodes, Rm, _ = _corner(alpha, rng)
    obs = _place(kind, nodes, Rm, rng, gap)
    mesh = _as_mesh(obs)
    exact = _exact_clearance(nodes, mesh)
    assume(exact > 0.0)  # a surface bound is a distance, not a penetration depth
    smooth = SceneClearance(Scene([mesh]), L, R, reach=1.0)
    # refine everywhere below the exact value: the bound is then as tight as it gets
    got = smooth.surface(np.asarray(nodes), mesh, threshold=exact + 0.01)
    assert got.value <= exact + 1e-9
    mu = conservative_margin(alpha, L, R)
    slack = 2.0 * mesh.surface.finest_cover + mu + 1e-3
    assert got.value >= exact - slack
    # the sampled strategy on the analytic shape bounds the same clearance
    sampled = SceneClearance(Scene([obs]), L, R, reach=1.0).corner(*nodes).value
    exact_analytic = _exact_clearance(nodes, obs)
    _, rho = smooth.mid.sample(*nodes)
    tol = slack + float(rho[0]) + abs(exact - exact_analytic) + 2e-3
    assert abs(sampled - got.value) <= tol


def test_a_penetrating_obstacle_gives_a_negative_clearance_in_both_strategies():
    rng = np.random.default_rng(1)
    nodes, Rm, o = _corner(math.radians(40.0), rng)
    ball = Sphere.make("s", o + Rm[:, 1] * 0.03, 0.03)
    assert SceneClearance(Scene([ball]), L, R).corner(*nodes).value < 0
    mesh = _as_mesh(ball)
    assert SceneClearance(Scene([mesh]), L, R).corner(*nodes, threshold=0.0).value < 0


# --------------------------------------------------------------------------- surfaces
@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_cover_radius_bounds_the_distance_to_the_nearest_vertex(seed):
    rng = np.random.default_rng(seed)
    tri = rng.normal(size=(1, 3, 3)) * rng.uniform(0.01, 1.0, size=3)[None, :, None]
    c = cover_radius(tri)[0]
    A, B, C = tri[0]
    w = rng.dirichlet(np.ones(3), size=2000)
    edges = np.linspace(0.0, 1.0, 2001)[:, None]
    pts = np.vstack([w @ tri[0], A + edges * (B - A), B + edges * (C - B), C + edges * (A - C)])
    # the circumcentre, where it lies in the triangle (it attains the radius then)
    ab, ac = B - A, C - A
    n = np.cross(ab, ac)
    cc = A + np.cross(np.dot(ab, ab) * ac - np.dot(ac, ac) * ab, n) / (2.0 * np.dot(n, n))
    M = np.column_stack([ab, ac])
    uv = np.linalg.lstsq(M, cc - A, rcond=None)[0]
    if uv.min() >= 0 and uv.sum() <= 1:
        pts = np.vstack([pts, cc])
    nearest = np.linalg.norm(pts[:, None, :] - tri[0][None], axis=2).min(axis=1)
    assert nearest.max() <= c * (1 + 1e-9)
    # it is attained (up to the edge sampling): the bound is not loose
    assert nearest.max() >= c * (1 - 1e-3)
    kids = split(tri)
    np.testing.assert_allclose(cover_radius(kids), 0.5 * c, rtol=1e-9)


def test_surface_clearance_proves_far_surfaces_cheaply_and_refines_near_ones():
    box = Box.make("b", [0.0, 0.0, 0.0], [0.2, 0.2, 0.2])
    v, f = box.triangles()
    h = SurfaceHierarchy(v, f, finest_cover=0.002)
    centre = np.array([0.3, 0.0, 0.0])

    def g_of(p):  # distance to a ball of radius 0.15 around centre
        return np.linalg.norm(p - centre, axis=1) - 0.15

    far = surface_clearance(h, g_of, centre, 0.15, threshold=-0.5)
    assert far.value >= -0.5 and far.evaluations <= 3 * len(f)
    near = surface_clearance(h, g_of, centre, 0.15, threshold=0.049, band=0.01)
    # the box face at x = 0.1 is 0.05 from the ball: proven up to the finest cover
    assert 0.05 - 2 * 0.002 - 1e-9 <= near.value <= 0.05 + 1e-9
    # critical: points whose bound is within the band, near the face facing the ball
    assert np.any(np.isclose(near.critical[:, 0], 0.1))
    assert (near.g - near.cover).min() < 0.049 + 0.01
    assert np.all(near.critical[:, 0] > 0.05)
    inside = surface_clearance(h, g_of, centre, 0.15, threshold=0.06)
    assert inside.value < 0.06 and inside.point is not None


def test_path_clearance_is_the_smallest_corner_clearance():
    posts = [Cylinder.make(f"p{i}", [0.2 + 0.1 * i, 0.12, 0.0], [0, 0, 1], 0.03, 0.4)
             for i in range(3)]  # fmt: skip
    sc = SceneClearance(Scene(posts), L, R)
    nodes = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0], [2 * L, 0.02, 0.0], [3 * L, 0.0, 0.0]])
    h = np.array([1.0, 0.0, 0.0])
    whole = sc.path(nodes, h)
    P = np.vstack([nodes[0] - L * h, nodes])
    each = [sc.corner(P[i - 1], P[i], P[i + 1], last=i == len(P) - 2).value
            for i in range(1, len(P) - 1)]  # fmt: skip
    assert whole.value == pytest.approx(min(each), abs=0)


def test_a_corner_buried_inside_a_closed_mesh_is_not_clear():
    big = Box.make("hall", [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    mesh = _as_mesh(big)
    nodes = np.array([[-L, 0.0, 0.0], [0.0, 0.0, 0.0], [L * 0.8, L * 0.6, 0.0]])
    sc = SceneClearance(Scene([mesh]), L, R)
    got = sc.corner(*nodes, threshold=0.003)
    assert got.value < -0.4  # about the depth of the corner node, minus d_w
    # the same box analytically agrees on the sign
    assert SceneClearance(Scene([big]), L, R).corner(*nodes).value < -0.4


def test_the_last_corner_samples_its_final_link_position():
    """The tip stops early on the last link: the final link position closes the swept
    region, and an obstacle next to it must show in the clearance."""
    alpha, f = math.radians(60.0), 0.3
    tp, tc = np.array([-L, 0.0, 0.0]), np.zeros(3)
    tn = L * np.array([math.cos(alpha), math.sin(alpha), 0.0])
    sc = SceneClearance(Scene([]), L, R)
    cc = sc.end
    Q, _ = cc.sample(tp, tc, tn, f)
    # the final link runs from its rear joint a_min behind T_i to the tip
    tip = tc + f * (tn - tc)
    b = f * L
    a_min = -b * math.cos(alpha) + math.sqrt(L**2 - (b * math.sin(alpha)) ** 2)
    rear = tc - a_min * np.array([1.0, 0.0, 0.0])
    mid = 0.5 * (rear + tip)
    assert np.linalg.norm(Q - mid, axis=1).min() < 1e-3 * L
    # a ball 5 mm beyond the final link's capsule, on its free side
    normal = np.array([-(tip - rear)[1], (tip - rear)[0], 0.0])
    normal /= np.linalg.norm(normal)
    ball = Sphere.make("b", mid - normal * (R + 0.005 + 0.01), 0.01)
    _, rho = cc.sample(tp, tc, tn, f)
    pieces = np.asarray(cc.pieces(ball)(Q, float(rho[0]), R, ball.params()), dtype=float).ravel()
    assert pieces.min() <= 0.005 + 1e-9  # the row sees the 5 mm (up to rho below it)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), cutoff=st.sampled_from([0.0, 0.002, 0.05]), mesh=st.booleans())
def test_the_broad_phase_keeps_every_clearance_below_the_cutoff(seed, cutoff, mesh):
    """corner(cutoff=) and corners() (the geometric method's fast paths) against corner()
    evaluating every obstacle: the same value wherever it is below the cutoff, a lower
    bound of at least the cutoff elsewhere."""
    rng = np.random.default_rng(seed)
    obstacles = [
        Cylinder.make(f"c{i}", rng.uniform(-0.3, 0.3, 3), [0, 0, 1], 0.03, 0.3) for i in range(5)
    ]
    obstacles += [Sphere.make("s", rng.uniform(-0.3, 0.3, 3), 0.05)]
    obstacles += [Box.make("b", rng.uniform(-0.3, 0.3, 3), [0.1, 0.05, 0.08])]
    if mesh:
        obstacles.append(_as_mesh(Sphere.make("m", rng.uniform(-0.3, 0.3, 3), 0.05)))
    sc = SceneClearance(Scene(obstacles), L, R)
    corners = [_corner(rng.uniform(0.1, 1.2), rng)[0] for _ in range(20)]
    T = np.array(corners)  # (20, 3, 3)
    batch = sc.corners(T[:, 0], T[:, 1], T[:, 2], cutoff)
    for i, nodes in enumerate(corners):
        full = sc.corner(*nodes, threshold=cutoff).value
        fast = sc.corner(*nodes, threshold=cutoff, cutoff=cutoff).value
        for got in (fast, batch[i]):
            if full < cutoff:
                assert got == full
            else:  # (a box's own bounding box bounds it to rounding)
                assert cutoff <= got <= full + 1e-12
