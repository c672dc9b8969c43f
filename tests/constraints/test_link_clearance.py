"""The IK's link clearance rows keep the margin along the whole link, not only at their
samples: on random configurations, whatever margin the rows accept, the independent
certifier (coal on the URDF's collision geometry) measures at least that margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.certify.certifier import Certifier
from hrm_opt.constraints.ik_rows import LinkClearance, between_samples, link_points
from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Sphere
from hrm_opt.geometry.scene import Scene
from hrm_opt.problem.problem import Problem
from hrm_opt.robot.model import HRM

from ..conftest import ROOT

SAMPLES = 5
N_CONFIGURATIONS = 240


@pytest.fixture(scope="module")
def robot():
    return HRM.from_urdf(ROOT / "models" / "urdf" / "hrm16.urdf")


def _obstacle(kind: str, centre, rng):
    """An obstacle of ``kind`` centred at ``centre``, random size and orientation."""
    axis = rng.normal(size=3)
    if kind == "sphere":
        return Sphere.make("o", centre, rng.uniform(0.01, 0.05))
    if kind == "capsule":
        return Capsule.make("o", centre, axis, rng.uniform(0.01, 0.04), rng.uniform(0.05, 0.3))
    if kind == "cylinder":
        return Cylinder.make("o", centre, axis, rng.uniform(0.01, 0.04), rng.uniform(0.05, 0.4))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return Box.make("o", centre, rng.uniform(0.02, 0.12, size=3), q)


def _accepted_margin(sd_min: float, spacing: float, radius: float) -> float:
    """The largest margin ``m`` whose rows ``sd_k - between_samples(r + m, s) >= 0`` hold,
    given the smallest sample distance ``sd_min`` (bisection on the rows' own bound)."""
    if sd_min < between_samples(radius, spacing):
        return -math.inf
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if between_samples(radius + mid, spacing) <= sd_min else (lo, mid)
    return lo


@pytest.mark.parametrize("kind", ["sphere", "capsule", "cylinder", "box"])
def test_rows_keep_the_margin_by_the_certifier_on_random_configurations(robot, kind):
    """60 configurations per obstacle type (240 in all), each with an obstacle placed so
    the rows accept a margin of 0 to 8 mm."""
    rng = np.random.default_rng({"sphere": 1, "capsule": 2, "cylinder": 3, "box": 4}[kind])
    n_nodes = robot.n_joints + 1
    r = robot.link_radius
    spacing = robot.link_length / (SAMPLES - 1)
    sharp, worst = 0, math.inf
    for _ in range(N_CONFIGURATIONS // 4):
        q = robot.random_configuration(rng, scale=0.6)
        nodes = robot.nodes(q)
        pts = link_points(nodes, SAMPLES)
        # an obstacle near a random point between two samples of a random link, pushed
        # out sideways until the rows accept the drawn margin
        i = int(rng.integers(0, n_nodes - 1))
        t = (int(rng.integers(0, SAMPLES - 1)) + rng.uniform(0.3, 0.7)) / (SAMPLES - 1)
        p = (1 - t) * nodes[i] + t * nodes[i + 1]
        side = np.cross(nodes[i + 1] - nodes[i], rng.normal(size=3))
        side /= np.linalg.norm(side)
        shape = _obstacle(kind, p, rng)
        wanted = rng.uniform(0.0, 0.008)
        lo, hi = 0.0, 0.5
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            sd = _obstacle_at(shape, p + mid * side).signed_distance(pts).min()
            lo, hi = (lo, mid) if _accepted_margin(sd, spacing, r) >= wanted else (mid, hi)
        o = _obstacle_at(shape, p + hi * side)
        # the rows themselves (CasADi), at margin 0: sd_k = row_k + need_k
        row = LinkClearance(o, n_nodes, SAMPLES, r, link_lengths=robot.link_lengths)
        sd_min = float(np.min(row.evaluate(nodes) + row.need))
        accepted = _accepted_margin(sd_min, spacing, r)
        assert accepted >= 0.0
        problem = Problem(name="one", robot=robot, scene=Scene([o]), task=None)
        measured = Certifier(problem).clearances(q)[0]
        assert measured >= accepted - 1e-6, (kind, measured, accepted)
        worst = min(worst, measured - accepted)
        # the old rows (sd >= r + m at the samples) would have accepted sd_min - r
        sharp += measured < sd_min - r - 1e-4
    # the test is sharp: sample-only rows over-claim the margin on some of these cases,
    # and the bound is tight on some (within 1 mm)
    assert sharp >= 1, kind
    assert worst <= 1e-3, (kind, worst)


def _obstacle_at(o, centre):
    """``o`` moved to ``centre`` (same shape and orientation)."""
    import dataclasses

    return dataclasses.replace(o, position=np.asarray(centre, dtype=float))


def test_between_samples_is_the_point_obstacle_midway():
    """Equality case of the bound: a point midway between two samples ``s`` apart, at
    distance ``c`` from the segment, is ``sqrt(c^2 + s^2 / 4)`` from both samples."""
    c, s = 0.055, 0.032
    a, b = np.zeros(3), np.array([s, 0.0, 0.0])
    p = np.array([s / 2, c, 0.0])
    assert np.linalg.norm(p - a) == pytest.approx(between_samples(c, s), rel=1e-12)
    assert np.linalg.norm(p - b) == pytest.approx(between_samples(c, s), rel=1e-12)
    pts = link_points(np.array([a, b]), 2)
    assert pts.shape == (2, 3)


def test_rows_are_signed_inside_an_obstacle(robot):
    """Inside an obstacle the rows are negative and fall with depth (a gradient that
    pushes the link out), rather than being clamped at zero."""
    nodes = robot.nodes(robot.neutral())
    values = []
    for y in (0.06, 0.03, 0.0):
        post = Cylinder.make("post", [0.3, y, 0.0], [0.0, 0.0, 1.0], 0.03, 0.8)
        row = LinkClearance(post, len(nodes), SAMPLES, robot.link_radius + 0.005,
                            link_lengths=robot.link_lengths)  # fmt: skip
        values.append(float(row.evaluate(nodes).min()))
        jac = np.asarray(row.jacobian_function("nodes")(nodes))
        assert np.abs(jac).max() > 0.5  # unit-gradient signed distance
    assert values[0] > values[1] > values[2] and values[2] < -0.07
