"""The pieces the certifier's broad phase stands on: its own kinematics, its bounds (never
above coal's distance), history-free distances, the meshes' boxes and the fallback."""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin
import pytest

import hrm_opt
from hrm_opt.certify import certifier as certifier_module
from hrm_opt.certify import scene as scene_module
from hrm_opt.certify.certifier import Certifier
from hrm_opt.problem.problem import parse_problem

#: every obstacle type, turned, plus a closed mesh (a tetrahedron written inline)
SCENE = """
name = "bounds"
[robot]
urdf = "models/urdf/hrm18.urdf"
[[obstacles]]
type = "sphere"
name = "ball"
center = [1.5, 0.05, 0.0]
radius = 0.06
[[obstacles]]
type = "box"
name = "crate"
center = [1.3, 0.25, 0.1]
size = [0.1, 0.2, 0.3]
rpy_deg = [10.0, 20.0, 30.0]
[[obstacles]]
type = "cylinder"
name = "post"
center = [1.2, -0.2, 0.0]
axis = [0.2, 0.1, 1.0]
radius = 0.04
length = 0.6
[[obstacles]]
type = "capsule"
name = "rod"
center = [1.8, -0.2, -0.1]
axis = [1.0, 1.0, 0.0]
radius = 0.03
length = 0.3
[task]
kind = "traverse"
goal = [2.0, 0.2, 0.0]
[task.reference]
kind = "waypoints"
points = [[1.5, 0.2, 0.0]]
"""


@pytest.fixture(scope="module")
def shapes():
    return parse_problem(SCENE, "bounds.toml")


def _motion(robot, rng, n=60, scale=1.0, travel=(0.0, 1.0)):
    a, b = robot.random_configuration(rng, scale), robot.random_configuration(rng, scale)
    if robot.has_platform:
        a[0], b[0] = rng.uniform(*travel, size=2)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


@pytest.mark.parametrize("name", ["paper_cylinders", "blade_scan_vertical"])
def test_numpy_kinematics_is_pinocchio(name):
    """Every joint placement, at random configurations of both robots (with and without
    the platform), as Pinocchio's forward kinematics places it."""
    robot = hrm_opt.load_problem(name).robot
    kin = certifier_module._ChainKinematics.build(robot.model)
    assert kin is not None
    rng = np.random.default_rng(3)
    qs = np.array([robot.random_configuration(rng, 1.3) for _ in range(40)])
    R, t = kin.placements(qs)
    data = robot.model.createData()
    for m, q in enumerate(qs):
        pin.forwardKinematics(robot.model, data, q)
        for j in range(robot.model.njoints):
            assert np.abs(R[m, j] - data.oMi[j].rotation).max() <= 1e-12
            assert np.abs(t[m, j] - data.oMi[j].translation).max() <= 1e-12


def _all_bounds(cert, qs, cap):
    """Coarse and fine lower bounds ``(M, pairs)`` of every pair (as the broad phase
    adjusts them), the fine ones with closed meshes down to their smaller boxes."""
    bp = cert._broad()
    R, t = bp.kin.placements(qs)
    c, h = bp.segments(R, t)
    raw = bp.coarse(c)
    m, n_pairs = raw.shape
    n_obs = len(cert.obstacles)
    mi = np.repeat(np.arange(m), n_pairs)
    gi, oi = np.divmod(np.tile(np.arange(n_pairs), m), n_obs)
    fine = bp.fine(c[:, mi, gi], h[:, mi, gi], gi, oi, cap).reshape(m, n_pairs)
    return cert._adjusted(raw), cert._adjusted(np.maximum(raw, fine))


def _exact(cert, qs):
    out = np.empty((len(qs), len(cert._pairs)))
    for m, q in enumerate(qs):
        for k in range(len(cert._pairs)):
            out[m, k] = cert._exact(q, k)
    return out


@pytest.mark.parametrize("name", [None, "blade_row", "s_slot", "zigzag_plates"])
def test_bounds_never_exceed_coal(shapes, name):
    """At random configurations through the obstacles: no bound of any pair is above
    coal's distance (spheres, boxes, cylinders, capsules, closed meshes)."""
    problem = shapes if name is None else hrm_opt.load_problem(name)
    cert = Certifier(problem)
    rng = np.random.default_rng(7)
    qs = np.vstack([_motion(problem.robot, rng, 25, 1.3, (0.0, 1.2)) for _ in range(4)])
    exact = _exact(cert, qs)
    coarse, fine = _all_bounds(cert, qs, cap=np.inf)
    assert np.all(coarse <= fine)
    assert np.all(fine <= exact), np.argwhere(fine > exact)[:5]
    # the bounds do prune: most pairs are bounded above the smallest distance
    assert np.mean(fine > exact.min()) > 0.5
    if name == "blade_row":  # the smaller boxes of the blades tighten their bounds
        _, shallow = _all_bounds(cert, qs, cap=None)
        assert np.all(shallow <= fine) and np.any(shallow < fine)


def test_distances_do_not_depend_on_earlier_queries(shapes):
    """Pinocchio keeps each pair's GJK guess between queries; the certifier starts every
    sample from fresh requests, so a distance depends on the configuration alone."""
    cert = Certifier(shapes, broad_phase=False)
    rng = np.random.default_rng(5)
    qs = _motion(shapes.robot, rng, 30)
    fresh = [Certifier(shapes, broad_phase=False).clearances(q) for q in qs[::7]]
    for q in qs:
        cert.clearances(q)
    again = [cert.clearances(q) for q in qs[::7]]
    for (d0, k0, a0, b0), (d1, k1, a1, b1) in zip(fresh, again, strict=True):
        assert d0 == d1 and k0 == k1
        assert np.array_equal(a0, a1) and np.array_equal(b0, b1)


def test_mesh_boxes_hold_their_triangles():
    """Every triangle of a closed mesh lies in one of its boxes, and in one of the smaller
    boxes listed for a box that holds it."""
    problem = hrm_opt.load_problem("blade_row")
    for o in Certifier(problem).obstacles:
        if not o.closed_mesh:
            continue
        tri = o._triangles

        def holds(axes, boxes, tri=tri):
            y = np.einsum("fvi,kji->fkvj", tri, axes)
            lo, hi = boxes[None, :, None, 0] - 1e-12, boxes[None, :, None, 1] + 1e-12
            return np.all((y >= lo) & (y <= hi), axis=(2, 3))  # (F, K)

        big, small = holds(o.box_axes, o.boxes), holds(o.sub_axes, o.sub_boxes)
        assert big.any(axis=1).all()
        for f in range(len(tri)):
            assert any(small[f, o.sub_of[k]].any() for k in np.flatnonzero(big[f]))
        assert len(o.boxes) >= 8 and len(o.sub_boxes) > len(o.boxes)


def test_mesh_parts_are_built_once_and_read_only():
    problem = hrm_opt.load_problem("blade_row")
    first, second = Certifier(problem).obstacles, Certifier(problem).obstacles
    for a, b in zip(first, second, strict=True):
        if a.kind == "mesh":
            assert a.geometry is b.geometry and a.boxes is b.boxes
            assert not a.boxes.flags.writeable and not a._triangles.flags.writeable
    assert len(scene_module._MESHES) <= scene_module._MESHES_KEPT


def test_kinematics_mismatch_falls_back_to_every_pair(shapes, monkeypatch, caplog):
    """Wrong numpy kinematics is caught against Pinocchio: the certificate is then the one
    of every pair at every sample (and a warning says so)."""
    rng = np.random.default_rng(9)
    qs = _motion(shapes.robot, rng, 40)
    full = Certifier(shapes, broad_phase=False).check(qs)
    place = certifier_module._ChainKinematics.placements

    def shifted(self, q):
        R, t = place(self, q)
        t[-1, -1] += 1e-6  # the last joint at the last sample, 1 um off
        return R, t

    monkeypatch.setattr(certifier_module._ChainKinematics, "placements", shifted)
    with caplog.at_level(logging.WARNING, logger="hrm_opt.certify.certifier"):
        pruned = Certifier(shapes).check(qs)
    assert "disagrees with Pinocchio" in caplog.text
    a, b = pruned.to_dict(), full.to_dict()
    a.pop("time_s"), b.pop("time_s")
    assert a == b


def _segment_points(a, b, n=2001):
    s = np.linspace(0.0, 1.0, n)[:, None, None]
    return a[None] + s * (b - a)[None]  # (n, 3, m)


def test_segment_distances_against_sampling():
    """Segment-segment distance (exact) and segment-box bound (never above the distance),
    including zero-length and parallel segments, against densely sampled segments."""
    rng = np.random.default_rng(2)
    m = 400
    a1, b1 = rng.normal(size=(3, m)), rng.normal(size=(3, m))
    a2, b2 = rng.normal(size=(3, m)), rng.normal(size=(3, m))
    b1[:, :40] = a1[:, :40]  # points
    b2[:, 20:60] = a2[:, 20:60]
    b2[:, 60:100] = a2[:, 60:100] + 0.7 * (b1 - a1)[:, 60:100]  # parallel
    got = certifier_module._segment_segment_distance(a1, b1, a2, b2)
    p, q = _segment_points(a1, b1, 401), _segment_points(a2, b2, 401)
    sampled = np.full(m, np.inf)
    for i in range(len(p)):
        sampled = np.minimum(sampled, np.linalg.norm(p[i][None] - q, axis=1).min(axis=0))
    assert np.all(got <= sampled + 1e-12)
    assert np.all(sampled - got <= 0.02)  # the sampling's resolution
    lo = rng.normal(size=(3, m))
    hi = lo + rng.uniform(0.0, 1.0, size=(3, m))
    box = certifier_module._pieces_box_distance(a1, b1, lo, hi)
    pts = _segment_points(a1, b1)
    to_box = np.linalg.norm(pts - np.clip(pts, lo, hi), axis=1).min(axis=0)
    assert np.all(box <= to_box + 1e-12)


def test_cylinder_bound_against_the_cylinder():
    """The cylinder bound from a point's axial excess and distance to the axis segment is
    the point's distance to the cylinder (so a set's bounds give a bound)."""
    rng = np.random.default_rng(4)
    h, r = 0.07, 0.05
    x = rng.uniform(-0.3, 0.3, size=(3, 5000))
    axial = np.maximum(np.abs(x[2]) - h, 0.0)
    radial = np.hypot(x[0], x[1])
    dist = np.hypot(axial, radial)
    exact = np.hypot(axial, np.maximum(radial - r, 0.0))
    got = certifier_module._cylinder_bound(axial, dist, np.full(5000, r))
    assert np.allclose(got, exact, atol=1e-12)
    # weaker inputs (a set's smallest excess and distance) give no more
    assert np.all(certifier_module._cylinder_bound(0.5 * axial, 0.9 * dist, r) <= exact + 1e-12)
