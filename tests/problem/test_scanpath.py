"""Scan paths: serpentine raster and surround loop over meshes (plate, sphere, a blade)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.obstacles import Mesh
from hrm_opt.problem.scanpath import (
    ScanPath,
    closest_points,
    ray_first_hits,
    scan_from_spec,
    surround_scan,
    vertical_scan,
)

from ..conftest import ROOT

BLADE = trimesh.load(ROOT / "problems" / "meshes" / "blade_row_0.stl")
BV, BF = np.asarray(BLADE.vertices), np.asarray(BLADE.faces)
BLADE_OBSTACLE = Mesh.make("blade_0", BV, BF)  # coal distances: an independent check


def _plate(extents=(0.4, 0.02, 0.3), center=(0.0, 0.0, 0.0)):
    """A closed box (outward faces); its face ``y = center_y - extents_y / 2`` is flat."""
    box = trimesh.creation.box(extents=extents)
    return np.asarray(box.vertices) + np.asarray(center), np.asarray(box.faces)


def _blade_frame():
    """Centre, thin (normal-ish), chord and span directions of the blade, from its vertices."""
    c = BV.mean(axis=0)
    _, _, vt = np.linalg.svd(BV - c, full_matrices=False)
    span, chord, thin = vt
    return c, thin, chord, span


def _extent(axis):
    proj = (BV - BV.mean(axis=0)) @ axis
    return float(proj.max() - proj.min())


def _blade_scan(side=1.0, **kw):
    c, thin, chord, span = _blade_frame()
    args = dict(
        view_direction=side * thin,
        center=c,
        width=0.5 * _extent(chord),
        height=0.6 * _extent(span),
        row_spacing=0.01,
        point_spacing=0.01,
        standoff=0.07,
        up=span,
    )
    args.update(kw)
    return vertical_scan(BV, BF, **args), args


# ----------------------------------------------------------------- flat plate, exact
@pytest.mark.parametrize("normals", ["smooth", "face"])
def test_plate_vertical_scan_is_exact(normals):
    v, f = _plate()
    s = 0.05
    scan = vertical_scan(
        v,
        f,
        view_direction=[0, 2, 0],  # normalised inside
        center=[0.0, 0.3, 0.0],  # the plane of the grid may lie anywhere along the rays
        width=0.2,
        height=0.1,
        row_spacing=0.05,
        point_spacing=0.025,
        standoff=s,
        normals=normals,
    )
    scan.validate()
    assert scan.mode == "vertical" and not scan.closed and len(scan) == 25
    # e_v = z, e_h = view x e_v = y x z = x: columns left to right, the first going up
    xs = np.repeat([-0.1, -0.05, 0.0, 0.05, 0.1], 5)
    z = np.array([-0.05, -0.025, 0.0, 0.025, 0.05])
    zs = np.concatenate([z, z[::-1], z, z[::-1], z])
    want_q = np.column_stack([xs, np.full(25, -0.01), zs])
    np.testing.assert_allclose(scan.surface_points, want_q, atol=1e-12)
    np.testing.assert_allclose(scan.positions, want_q + [0.0, -s, 0.0], atol=1e-12)
    np.testing.assert_allclose(scan.axes, np.tile([0.0, 1.0, 0.0], (25, 1)), atol=1e-12)
    np.testing.assert_allclose(scan.standoffs(), s, atol=1e-12)
    # serpentine: 4 column moves of row_spacing, 20 moves of point_spacing
    assert scan.length() == pytest.approx(4 * 0.05 + 20 * 0.025, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    tilt=st.floats(-0.6, 0.6),
    yaw=st.floats(-0.6, 0.6),
    standoff=st.floats(0.01, 0.2),
    spacing=st.floats(0.01, 0.05),
)
def test_plate_cameras_stand_off_along_the_face_normal(tilt, yaw, standoff, spacing):
    # oblique views: the hits move on the plate but the cameras stay on its normal
    v, f = _plate()
    d = np.array([math.sin(yaw), math.cos(yaw) * math.cos(tilt), math.sin(tilt)])
    scan = vertical_scan(
        v,
        f,
        view_direction=d,
        center=[0.0, 0.0, 0.0],
        width=0.1,
        height=0.1,
        row_spacing=spacing,
        point_spacing=spacing,
        standoff=standoff,
    )
    assert len(scan) >= 4
    np.testing.assert_allclose(scan.surface_points[:, 1], -0.01, atol=1e-12)
    np.testing.assert_allclose(scan.positions[:, 1], -0.01 - standoff, atol=1e-12)
    np.testing.assert_allclose(scan.positions[:, [0, 2]], scan.surface_points[:, [0, 2]])


def test_plate_surround_is_exact():
    v, f = _plate()
    s, r, n = 0.06, 0.02, 12
    scan = surround_scan(v, f, damage_point=[0.02, -0.03, 0.01], radius=r, standoff=s, n_points=n)
    scan.validate()
    assert scan.mode == "surround" and scan.closed and len(scan) == n + 1
    q = np.array([0.02, -0.01, 0.01])  # projected onto the face y = -0.01 (outward -y)
    np.testing.assert_allclose(scan.surface_points, np.tile(q, (n + 1, 1)), atol=1e-12)
    # n = -y, u = z, v = n x u = -x
    t = 2 * math.pi * np.r_[np.arange(n), 0] / n
    want = q + [0.0, -s, 0.0] + r * np.column_stack([-np.sin(t), np.zeros(n + 1), np.cos(t)])
    np.testing.assert_allclose(scan.positions, want, atol=1e-12)
    np.testing.assert_array_equal(scan.positions[0], scan.positions[-1])
    assert scan.length() == pytest.approx(n * 2 * r * math.sin(math.pi / n), rel=1e-12)


def test_surround_normal_orientation():
    v, f = _plate()
    kw = dict(damage_point=[0.0, -0.01, 0.0], radius=0.01, standoff=0.05, n_points=6)
    outward = surround_scan(v, f, **kw)
    np.testing.assert_allclose(outward.positions[:, 1], -0.06, atol=1e-12)
    # a view direction picks the side: looking along -y puts the cameras behind the face
    flipped = surround_scan(v, f, view_direction=[0, -1, 0], **kw)
    np.testing.assert_allclose(flipped.positions[:, 1], 0.04, atol=1e-12)
    # an open sheet (no outside) faces the origin, whatever its winding
    sheet = np.array([[1.0, -0.1, -0.1], [1.0, 0.1, -0.1], [1.0, 0.1, 0.1], [1.0, -0.1, 0.1]])
    for faces in ([[0, 1, 2], [0, 2, 3]], [[0, 2, 1], [0, 3, 2]]):
        scan = surround_scan(sheet, faces, damage_point=[1, 0, 0], radius=0.01, standoff=0.1)
        np.testing.assert_allclose(scan.positions[:, 0], 0.9, atol=1e-12)


def test_misses_are_dropped_in_order():
    v, f = _plate()  # x in [-0.2, 0.2]
    scan = vertical_scan(
        v,
        f,
        view_direction=[0, 1, 0],
        center=[0.21, 0, 0],  # columns at x = 0.11, 0.16 | 0.21, 0.26, 0.31 beside it
        width=0.2,
        height=0.04,
        row_spacing=0.05,
        point_spacing=0.02,
        standoff=0.03,
    )
    xs = scan.surface_points[:, 0]
    np.testing.assert_allclose(xs, np.repeat([0.11, 0.16], 3), atol=1e-12)
    np.testing.assert_allclose(
        scan.surface_points[:, 2], [-0.02, 0, 0.02, 0.02, 0, -0.02], atol=1e-12
    )


def test_rays_that_miss_raise():
    v, f = _plate()
    kw = dict(width=0.1, height=0.1, row_spacing=0.02, point_spacing=0.02, standoff=0.05)
    with pytest.raises(ValueError, match=r"^center: only 0 of 36 grid rays"):
        vertical_scan(v, f, view_direction=[0, 1, 0], center=[5, 0, 0], **kw)
    with pytest.raises(ValueError, match=r"^center: only 0 of"):
        vertical_scan(v, f, view_direction=[0, -1, 0], center=[0, 3, 1], **kw)
    # one hit is not a path: a thin strip seen by a single column of three points
    strip_v, strip_f = _plate(extents=(0.4, 0.02, 0.01))
    with pytest.raises(ValueError, match=r"only 1 of 3 .*at least 2"):
        vertical_scan(
            strip_v,
            strip_f,
            view_direction=[0, 1, 0],
            center=[0, 0, 0],
            width=0.01,
            height=0.1,
            row_spacing=0.05,
            point_spacing=0.05,
            standoff=0.05,
        )


# ----------------------------------------------------------------- curved surfaces
def test_smooth_normals_follow_a_sphere_better_than_facets():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    kw = dict(
        view_direction=[1, 0, 0],
        center=[0, 0, 0],
        width=0.12,
        height=0.12,
        row_spacing=0.01,
        point_spacing=0.01,
        standoff=0.05,
    )
    err = {}
    for normals in ("smooth", "face"):
        scan = vertical_scan(v, f, normals=normals, **kw)
        radial = scan.surface_points / np.linalg.norm(scan.surface_points, axis=1)[:, None]
        err[normals] = np.degrees(np.arccos(np.clip(-(scan.axes * radial).sum(1), -1, 1)))
    assert err["smooth"].mean() < 0.5 * err["face"].mean()
    assert err["smooth"].max() < 1.0


@pytest.mark.parametrize("side", [1.0, -1.0], ids=["suction", "pressure"])
@pytest.mark.parametrize("normals", ["smooth", "face"])
def test_blade_vertical_scan(side, normals):
    scan, args = _blade_scan(side, normals=normals)
    scan.validate("blade_row_0")
    s, d = args["standoff"], args["view_direction"]
    n_cols = int(args["width"] / 0.01 + 1e-9) + 1
    n_rows = int(args["height"] / 0.01 + 1e-9) + 1
    assert len(scan) == n_cols * n_rows  # the rectangle lies on the blade face: no misses
    # unit axes towards the blade, cameras on the viewing side, standoff from the point
    np.testing.assert_allclose(np.linalg.norm(scan.axes, axis=1), 1.0, atol=1e-12)
    assert np.all(scan.axes @ d > 0.5)
    np.testing.assert_allclose(scan.standoffs(), s, atol=1e-12)
    # the cameras are the standoff from the surface (coal); curved facets: a few um
    dist = BLADE_OBSTACLE.signed_distance(scan.positions)
    assert np.all(dist > 0)
    np.testing.assert_allclose(dist, s, atol=1e-4)
    _, own, _, _ = closest_points(BV, BF, scan.positions)
    np.testing.assert_allclose(own, dist, atol=1e-9)
    # the viewed points are on the surface and the sight line is free up to them
    np.testing.assert_allclose(BLADE_OBSTACLE.signed_distance(scan.surface_points), 0, atol=1e-9)
    for frac in (0.25, 0.5, 0.75, 0.98):
        assert np.all(BLADE_OBSTACLE.signed_distance(scan.positions + frac * s * scan.axes) > 0)
    t, tri, hit, _ = ray_first_hits(BV, BF, scan.positions, scan.axes)
    assert np.all(tri >= 0)
    np.testing.assert_allclose(t, s, atol=1e-9)
    np.testing.assert_allclose(hit, scan.surface_points, atol=1e-9)


def test_blade_scan_is_a_serpentine():
    scan, args = _blade_scan()
    _, _, chord, span = _blade_frame()
    step = np.linalg.norm(np.diff(scan.surface_points, axis=0), axis=1)
    limit = 1.5 * max(args["row_spacing"], args["point_spacing"])
    assert np.mean(step < limit) > 0.95
    n_rows = int(args["height"] / args["point_spacing"] + 1e-9) + 1
    cols = (scan.surface_points @ span).reshape(-1, n_rows)
    steps = np.sign(np.diff(cols, axis=1))
    assert np.all(steps[0::2] > 0) and np.all(steps[1::2] < 0)  # up, down, up...
    across = (scan.surface_points @ chord).reshape(-1, n_rows).mean(axis=1)
    assert np.all(np.abs(np.diff(across)) > 0.5 * args["row_spacing"])
    assert np.all(np.sign(np.diff(across)) == np.sign(across[-1] - across[0]))


def test_blade_smooth_axes_turn_gradually():
    # facet normals jump at every facet edge; the smooth ones change slowly along a column
    second = {}
    for normals in ("smooth", "face"):
        scan, args = _blade_scan(normals=normals)
        n_rows = int(args["height"] / args["point_spacing"] + 1e-9) + 1
        a = scan.axes.reshape(-1, n_rows, 3)
        second[normals] = np.linalg.norm(a[:, 2:] - 2 * a[:, 1:-1] + a[:, :-2], axis=2).max()
    assert second["smooth"] < 0.1 * second["face"]


def test_blade_surround_scan():
    c, thin, _, _ = _blade_frame()
    _, _, tri, _ = closest_points(BV, BF, c + 0.05 * thin)
    q0 = BV[BF[tri[0]]].mean(axis=0) + [0.001, 0.0, 0.0]  # near, not on, the surface
    s, r, n = 0.07, 0.03, 24
    scan = surround_scan(BV, BF, damage_point=q0, radius=r, standoff=s, n_points=n)
    scan.validate()
    assert len(scan) == n + 1
    q = scan.surface_points[0]
    np.testing.assert_allclose(scan.surface_points, np.tile(q, (n + 1, 1)))
    np.testing.assert_allclose(BLADE_OBSTACLE.signed_distance(q[None]), 0.0, atol=1e-9)
    assert np.linalg.norm(q - q0) < 0.002
    # every camera at the same distance, looking straight at the damage point
    dist = np.linalg.norm(scan.positions - q, axis=1)
    np.testing.assert_allclose(dist, math.hypot(s, r), rtol=1e-12)
    np.testing.assert_allclose(scan.positions + dist[:, None] * scan.axes, scan.surface_points)
    # on a circle in a plane over the (outward) surface: cameras outside the blade
    centre = scan.positions[:-1].mean(axis=0)
    normal = (centre - q) / np.linalg.norm(centre - q)
    np.testing.assert_allclose((scan.positions - q) @ normal, s, atol=1e-12)
    assert np.all(BLADE_OBSTACLE.signed_distance(scan.positions) > 0.5 * s)
    np.testing.assert_array_equal(scan.positions[0], scan.positions[-1])
    assert scan.length() == pytest.approx(n * 2 * r * math.sin(math.pi / n), rel=1e-12)


def test_closest_points_match_coal():
    rng = np.random.default_rng(3)
    lo, hi = BV.min(axis=0) - 0.05, BV.max(axis=0) + 0.05
    pts = rng.uniform(lo, hi, (200, 3))
    cp, dist, tri, bary = closest_points(BV, BF, pts)
    sd = BLADE_OBSTACLE.signed_distance(pts)
    np.testing.assert_allclose(dist, np.abs(sd), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(cp - pts, axis=1), dist, atol=1e-12)
    np.testing.assert_allclose(np.einsum("mj,mjk->mk", bary, BV[BF[tri]]), cp, atol=1e-12)


# ----------------------------------------------------------------- specs and errors
def test_scan_from_spec_builds_both_modes():
    c, thin, chord, span = _blade_frame()
    _, args = _blade_scan()
    spec = {"mode": "vertical", **{k: np.asarray(x).tolist() for k, x in args.items()}}
    a = scan_from_spec(spec, BV, BF)
    b = vertical_scan(BV, BF, **args)
    np.testing.assert_array_equal(a.positions, b.positions)
    spec = {"mode": "surround", "damage_point": c.tolist(), "radius": 0.02, "standoff": 0.05}
    s = scan_from_spec(spec, BV, BF)
    assert s.mode == "surround" and len(s) == 25  # n_points defaults to 24
    s = scan_from_spec({**spec, "kind": "scan"}, BV, BF, ignore=["kind"])
    assert len(s) == 25


V_SPEC = {
    "mode": "vertical",
    "view_direction": [0, 1, 0],
    "center": [0, 0, 0],
    "width": 0.1,
    "height": 0.1,
    "row_spacing": 0.02,
    "point_spacing": 0.02,
    "standoff": 0.05,
}
S_SPEC = {"mode": "surround", "damage_point": [0, -0.01, 0], "radius": 0.02, "standoff": 0.05}


@pytest.mark.parametrize(
    "base, change, message",
    [
        (V_SPEC, {"standoff": -0.01}, "standoff: must be positive, got -0.01"),
        (V_SPEC, {"standoff": "far"}, "standoff: must be a number"),
        (V_SPEC, {"width": 0}, "width: must be positive"),
        (V_SPEC, {"height": float("nan")}, "height: must be finite"),
        (V_SPEC, {"row_spacing": True}, "row_spacing: must be a number"),
        (V_SPEC, {"point_spacing": 1e-6}, "point_spacing: the grid has"),
        (V_SPEC, {"center": [0, 0]}, "center: must be a list of 3 numbers"),
        (V_SPEC, {"view_direction": [0, 0, 0]}, "view_direction: must not be the zero vector"),
        (V_SPEC, {"up": [0, -3, 0]}, "up: is parallel to view_direction"),
        (V_SPEC, {"normals": "vertex"}, "normals: unknown value 'vertex'"),
        (V_SPEC, {"widht": 0.1}, "widht: unknown field for mode 'vertical'"),
        (V_SPEC, {"radius": 0.1}, "radius: unknown field for mode 'vertical'"),
        (V_SPEC, {"mode": "spiral"}, "mode: unknown value 'spiral'"),
        (V_SPEC, {"mode": None}, "mode: is required but missing"),
        (V_SPEC, {"width": None}, "width: is required for mode 'vertical' but missing"),
        (S_SPEC, {"radius": -1}, "radius: must be positive, got -1"),
        (S_SPEC, {"damage_point": None}, "damage_point: is required"),
        (S_SPEC, {"damage_point": [0, "a", 0]}, "damage_point: must be a list of 3 numbers"),
        (S_SPEC, {"n_points": 2}, "n_points: must be >= 3, got 2"),
        (S_SPEC, {"n_points": 24.0}, "n_points: must be an integer"),
        (S_SPEC, {"view_direction": [0, 0, 0]}, "view_direction: must not be the zero vector"),
        (S_SPEC, {"up": [0, 0, 1]}, "up: unknown field for mode 'surround'"),
    ],
)
def test_bad_specs_name_the_field(base, change, message):
    v, f = _plate()
    spec = {**base, **change}
    spec = {k: x for k, x in spec.items() if x is not None}
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(")) as info:
        scan_from_spec(spec, v, f)
    assert isinstance(info.value, BadInputError)
    assert str(info.value).startswith(info.value.field + ": ")


def test_bad_meshes_and_spec_type():
    v, f = _plate()
    with pytest.raises(ValueError, match="^<spec>: must be a table"):
        scan_from_spec([("mode", "vertical")], v, f)
    with pytest.raises(ValueError, match="^vertices: "):
        scan_from_spec(S_SPEC, v[:, :2], f)
    with pytest.raises(ValueError, match="^faces: vertex indices"):
        scan_from_spec(S_SPEC, v, f + 100)


# ----------------------------------------------------------------- ScanPath
def test_scan_path_validate_and_length():
    p = np.array([[0.0, 0, 0], [3, 0, 0], [3, 4, 0]])
    a = np.tile([0.0, 0, 1], (3, 1))
    path = ScanPath(p, a, p + a, "vertical")
    path.validate()
    assert len(path) == 3 and path.length() == pytest.approx(7.0)
    assert ScanPath(p[:1], a[:1], p[:1], "vertical").length() == 0.0
    with pytest.raises(ValueError):
        path.positions[0, 0] = 1.0  # read-only
    bad = [
        (ScanPath(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), "vertical"), "no poses"),
        (ScanPath(p, a * 2, p, "vertical"), "field 'axes': row 0 is not a unit vector"),
        (ScanPath(p, a, p, "spiral"), "unknown mode"),
        (ScanPath(p, a[:2], p, "vertical"), "field 'axes': has 2 rows"),
        (ScanPath(p[:, :2], a, p, "vertical"), r"must be an \(M, 3\) array"),
        (ScanPath(np.where(p == 4, np.nan, p), a, p, "vertical"), "row 2 is not finite"),
    ]
    for scan, message in bad:
        with pytest.raises(ValueError, match=message) as info:
            scan.validate("task.scan")
        assert str(info.value).startswith("task.scan: ")
