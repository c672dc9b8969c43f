"""Obstacles: numpy vs coal vs CasADi signed distances, gradients, broad phase."""

from __future__ import annotations

import casadi as ca
import coal
import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Mesh, Sphere
from hrm_opt.geometry.scene import Scene


def _shapes():
    box = Box.make("box", [0.0, 0.0, 0.5], [0.1, 0.2, 0.3])
    v, f = Box.make("cube", [0, 0, 0], [0.2, 0.2, 0.2]).triangles()
    return [
        Sphere.make("sphere", [0.3, 0.0, 0.0], 0.05),
        Cylinder.make("cylinder", [0.0, 0.3, 0.0], [0.2, 0.1, 1.0], 0.04, 0.5),
        box,
        Capsule.make("capsule", [0.5, 0.5, 0.0], [1, 1, 0], 0.03, 0.2),
        Mesh.make("mesh", v, f, position=[-0.5, 0.0, 0.0]),
        Mesh.make("convex", v, f, position=[-0.5, 0.5, 0.0], convex=True),
    ]


SHAPES = _shapes()
RNG = np.random.default_rng(0)
POINTS = RNG.uniform(-0.8, 0.8, (300, 3))


def _coal_distance(obstacle, p):
    res = coal.DistanceResult()
    probe = coal.Sphere(1e-12)
    return coal.distance(
        obstacle.coal_geometry,
        obstacle.transform,
        probe,
        coal.Transform3s(np.eye(3), p),
        coal.DistanceRequest(),
        res,
    )


@pytest.mark.parametrize("obstacle", SHAPES, ids=lambda o: o.name)
def test_signed_distance_matches_coal_outside(obstacle):
    sd = obstacle.signed_distance(POINTS)
    cd = np.array([_coal_distance(obstacle, p) for p in POINTS])
    outside = sd > 1e-6
    assert outside.sum() > 100
    np.testing.assert_allclose(sd[outside], cd[outside], atol=1e-9)


@pytest.mark.parametrize("obstacle", SHAPES, ids=lambda o: o.name)
def test_inside_points_are_negative(obstacle):
    assert obstacle.signed_distance(obstacle.position[None])[0] < 0


@pytest.mark.parametrize("obstacle", SHAPES, ids=lambda o: o.name)
def test_surface_points_lie_on_the_surface(obstacle):
    pts = obstacle.surface_points(0.01)
    assert len(pts) > 50
    assert np.abs(obstacle.signed_distance(pts)).max() < 1e-9


@pytest.mark.parametrize("obstacle", [o for o in SHAPES if o.analytic], ids=lambda o: o.name)
def test_casadi_signed_distance_and_gradient(obstacle):
    x = ca.SX.sym("x", 3)
    expr = obstacle.signed_distance_casadi(x)
    f = ca.Function("f", [x], [expr, ca.gradient(expr, x)])
    sd = obstacle.signed_distance(POINTS)
    eps = 1e-6
    for p, expected in zip(POINTS[:60], sd[:60], strict=True):
        value, grad = f(p)
        assert float(value) == pytest.approx(expected, abs=2e-9)
        fd = [
            (
                obstacle.signed_distance([p + eps * e])[0]
                - obstacle.signed_distance([p - eps * e])[0]
            )
            / (2 * eps)
            for e in np.eye(3)
        ]
        # away from the medial axis the signed distance is differentiable
        if abs(np.linalg.norm(fd) - 1.0) < 1e-3:
            np.testing.assert_allclose(np.asarray(grad).ravel(), fd, atol=1e-5)


def test_broad_phase_matches_bruteforce_aabb():
    scene = Scene(SHAPES)
    rng = np.random.default_rng(1)
    for _ in range(100):
        lo = rng.uniform(-1, 1, 3)
        hi = lo + rng.uniform(0.01, 0.5, 3)
        fast = set(scene.nearby(lo, hi, 0.02).tolist())
        ref = set(scene.nearby_aabb(lo, hi, 0.02).tolist())
        # coal's tree prunes by AABB, the probe box's narrow phase then drops far AABB corners
        assert fast <= ref
        for i in ref - fast:
            # dropped ones really are farther than the margin from the box
            probe = coal.Box(*(hi - lo + 0.04))
            res = coal.DistanceResult()
            d = coal.distance(
                probe,
                coal.Transform3s(np.eye(3), (lo + hi) / 2),
                SHAPES[i].coal_geometry,
                SHAPES[i].transform,
                coal.DistanceRequest(),
                res,
            )
            assert d > 0


def test_scene_distance_and_names():
    scene = Scene(SHAPES)
    q = scene.distance(coal.Sphere(0.01), coal.Transform3s(np.eye(3), np.array([0.3, 0.0, 0.1])))
    assert scene.obstacles[q.obstacle].name == "sphere"
    assert q.distance == pytest.approx(0.1 - 0.05 - 0.01, abs=1e-9)
    assert scene.index("box") == 2
    with pytest.raises(BadInputError, match="unique"):
        Scene([SHAPES[0], SHAPES[0]])


def test_mesh_from_file(tmp_path):
    v, f = Box.make("cube", [0, 0, 0], [0.2, 0.2, 0.2]).triangles()
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path = tmp_path / "cube.obj"
    path.write_text("\n".join(lines) + "\n")
    mesh = Mesh.from_file("cube", path, position=[1.0, 0.0, 0.0])
    assert mesh.signed_distance([[1.2, 0.0, 0.0]])[0] == pytest.approx(0.1)
    assert mesh.signed_distance([[1.0, 0.0, 0.0]])[0] == pytest.approx(-0.1)
    with pytest.raises(BadInputError, match="not found"):
        Mesh.from_file("x", tmp_path / "missing.stl")


def test_invalid_shapes():
    with pytest.raises(BadInputError, match="radius"):
        Sphere.make("s", [0, 0, 0], -1.0)
    with pytest.raises(BadInputError, match="axis"):
        Cylinder.make("c", [0, 0, 0], [0, 0, 0], 0.1, 0.1)
    with pytest.raises(BadInputError, match="center"):
        Sphere.make("s", [0, np.nan, 0], 0.1)
    with pytest.raises(BadInputError, match="size"):
        Box.make("b", [0, 0, 0], [0.1, -0.1, 0.1])
