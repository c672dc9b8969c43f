"""3DSE clearance with coal vs a brute-force reference on random scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.geometry.envelope import SafetyEnvelope
from hrm_opt.geometry.envelope_prisms import (
    brute_force_clearance,
    corner_clearance,
    envelope_pieces,
    path_clearance,
)
from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Mesh, Sphere
from hrm_opt.geometry.scene import Scene

L, R = 0.1285, 0.05


def _corner(alpha):
    tp = np.array([-L, 0.0, 0.0])
    tn = L * np.array([math.cos(alpha), math.sin(alpha), 0.0])
    return SafetyEnvelope.from_nodes(tp, np.zeros(3), tn, L, R)


def _random_scene(rng, n=3):
    obs = []
    for j in range(n):
        c = rng.uniform([-0.2, -0.15, -0.15], [0.2, 0.25, 0.15])
        kind = j % 5
        if kind == 0:
            obs.append(Sphere.make(f"s{j}", c, rng.uniform(0.01, 0.05)))
        elif kind == 1:
            obs.append(Cylinder.make(f"c{j}", c, rng.normal(size=3), rng.uniform(0.01, 0.04), 0.2))
        elif kind == 2:
            obs.append(Capsule.make(f"k{j}", c, rng.normal(size=3), rng.uniform(0.01, 0.03), 0.1))
        elif kind == 3:
            obs.append(Box.make(f"b{j}", c, rng.uniform(0.02, 0.1, 3)))
        else:
            v, f = Box.make("m", [0, 0, 0], rng.uniform(0.03, 0.08, 3)).triangles()
            obs.append(Mesh.make(f"m{j}", v, f, position=c, convex=True))
    return Scene(obs)


def test_coal_clearance_matches_brute_force_and_is_conservative():
    rng = np.random.default_rng(7)
    compared, worst = 0, 0.0
    for _ in range(40):
        env = _corner(rng.uniform(0.0, math.radians(80)))
        scene = _random_scene(rng, n=3)
        fast = corner_clearance(envelope_pieces(env), scene, reach=1.0).distance
        brute = brute_force_clearance(env, scene, spacing=0.001)
        # never less conservative (brute force over-estimates by at most its sampling)
        assert fast <= brute + 1e-9
        if brute > 0:
            compared += 1
            worst = max(worst, brute - fast)
        else:
            assert fast < 0.001  # the brute force sees a penetration: so does coal
    assert compared >= 8
    assert worst < 0.001, f"coal vs brute force differ by {worst * 1000:.2f} mm"


def test_pieces_contain_the_region():
    env = _corner(math.radians(55))
    pieces = envelope_pieces(env)
    rng = np.random.default_rng(1)
    pts = env.to_world(
        np.column_stack([rng.uniform(-0.2, 0.2, (20000, 2)), rng.uniform(-R, R, 20000)])
    )
    inside = env.contains(pts)
    local = env.to_local(pts[inside])
    covered = np.zeros(len(local), dtype=bool)
    for poly in pieces.polygons:
        # inside a convex ccw polygon: left of every edge
        e = np.roll(poly, -1, axis=0) - poly
        rel = local[:, None, :2] - poly[None]
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        covered |= np.all(cross >= -1e-12, axis=1)
    assert covered.all()


def test_path_clearance_and_broad_phase_cost():
    rng = np.random.default_rng(3)
    nodes = np.cumsum(np.vstack([[0, 0, 0], np.tile([L, 0, 0], (6, 1))]), axis=0)
    nodes[3:] += [0, 0.0, 0.0]
    posts = [
        Cylinder.make(f"p{i}", [rng.uniform(-1, 2), rng.uniform(0.3, 1), 0], [0, 0, 1], 0.04, 0.5)
        for i in range(50)
    ]
    near = Cylinder.make("near", [0.4, 0.12, 0.0], [0, 0, 1], 0.04, 0.5)
    result = path_clearance(nodes, L, R, Scene([*posts, near]), heading=[1, 0, 0])
    assert result.distance == pytest.approx(0.12 - 0.04 - R, abs=5e-4)
    assert Scene([*posts, near]).obstacles[result.obstacle].name == "near"


def test_pruned_path_clearance_equals_refining_every_corner():
    """The capsule lower bounds only skip corners: the result equals the exhaustive one."""
    rng = np.random.default_rng(11)
    for _ in range(15):
        nodes = [np.zeros(3)]
        d = np.array([1.0, 0.0, 0.0])
        for _ in range(8):
            nodes.append(nodes[-1] + L * d)
            d = d + np.r_[0.0, rng.uniform(-0.5, 0.5, 2)]
            d /= np.linalg.norm(d)
        nodes = np.array(nodes)
        scene = _random_scene(rng, n=6)
        for o in scene.obstacles:  # move the scene along the path
            o.transform.setTranslation(o.transform.getTranslation() + nodes[rng.integers(9)])
        scene = Scene(scene.obstacles)
        fast = path_clearance(nodes, L, R, scene, reach=1.0)
        exhaustive = min(
            corner_clearance(
                envelope_pieces(SafetyEnvelope.from_nodes(*nodes[i - 1 : i + 2], L, R)),
                scene,
                reach=1.0,
            ).distance
            for i in range(1, len(nodes) - 1)
        )
        ends = path_clearance(nodes[:2], L, R, scene, reach=1.0).distance
        ends = min(ends, path_clearance(nodes[-2:], L, R, scene, reach=1.0).distance)
        assert fast.distance == pytest.approx(min(exhaustive, ends), abs=1e-12)
