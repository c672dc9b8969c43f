"""The certifier catches collisions, limit violations and missed goals, independently."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.certify.certifier import Certifier
from hrm_opt.geometry.tracking import NodePath, discretize
from hrm_opt.methods.base import certify_path
from hrm_opt.problem.problem import parse_problem

SCENE = """
name = "cert"
[robot]
urdf = "models/urdf/hrm18.urdf"
[[obstacles]]
type = "sphere"
name = "ball"
center = [1.6, 0.0, 0.0]
radius = 0.05
[[obstacles]]
type = "sphere"
name = "ball2"
center = [1.3, 0.25, 0.1]
radius = 0.04
[task]
kind = "traverse"
goal = [2.0, 0.2, 0.0]
[task.reference]
kind = "waypoints"
points = [[1.5, 0.2, 0.0]]
"""


@pytest.fixture(scope="module")
def problem():
    return parse_problem(SCENE, "cert.toml")


def _segment_distance(p, a, b):
    e = b - a
    t = np.clip((p - a) @ e / (e @ e), 0, 1)
    return np.linalg.norm(p - (a + t * e))


def test_clearance_matches_capsule_sphere_geometry(problem):
    """Links are capsules of radius d_w: distance to a sphere is analytic."""
    robot = problem.robot
    cert = Certifier(problem)
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(120):
        q = robot.random_configuration(rng)
        q[0] = rng.uniform(0, 0.8)
        nodes = robot.nodes(q)
        expected = min(
            _segment_distance(o.position, a, b) - o.radius - robot.link_radius
            for o in problem.scene
            for a, b in zip(nodes[:-1], nodes[1:], strict=True)
        )
        got = cert.clearances(q)[0]
        # every link is a cylinder plus end spheres, i.e. a capsule; the platform box
        # sits more than 0.5 m behind the balls, so it is not the closest when this is
        if expected < 0.45:
            assert got == pytest.approx(expected, abs=1e-7)
            checked += 1
    assert checked > 10


def test_straight_path_through_the_ball_is_a_collision(problem):
    robot = problem.robot
    start = robot.nodes(robot.neutral())[-1]
    path = discretize(np.array([start, [2.0, 0.0, 0.0]]), robot.link_length)
    cert, d, qs = certify_path(problem, path)
    assert not cert.passed and cert.status == "collision"
    assert cert.clearance_obstacle == "ball"
    assert cert.min_clearance_m < -0.05
    assert any("collision" in f for f in cert.failures)
    assert cert.step_m <= robot.link_length / 50 + 1e-12


def test_goal_missed_is_reported(problem):
    robot = problem.robot
    start = robot.nodes(robot.neutral())[-1]
    path = discretize(np.array([start, [1.45, -0.3, -0.2]]), robot.link_length)
    cert, _, _ = certify_path(problem, path)
    assert not cert.passed
    assert any("goal missed" in f for f in cert.failures)


def test_bend_violation_is_reported(problem):
    robot = problem.robot
    start = robot.nodes(robot.neutral())[-1]
    L = robot.link_length
    ang = np.radians(75)
    nodes = np.array([start, start + [L, 0, 0], start + [L + L * np.cos(ang), -L * np.sin(ang), 0]])
    cert, _, _ = certify_path(problem, NodePath(nodes, L))
    assert not cert.passed and cert.status == "infeasible"
    assert cert.max_bend_deg > 70
    assert cert.limit_violations and "bend" in " ".join(cert.limit_violations)


def test_nan_trajectory(problem):
    qs = np.full((3, problem.robot.nq), np.nan)
    cert = Certifier(problem).check(qs)
    assert not cert.passed and "NaN" in cert.failures[0]


def test_robot_inside_a_closed_mesh_is_caught(tmp_path):
    from hrm_opt.geometry.obstacles import Box

    v, f = Box.make("hall", [0, 0, 0], [4.0, 3.0, 3.0]).triangles()
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    (tmp_path / "hall.obj").write_text("\n".join(lines) + "\n")
    from hrm_opt.geometry.obstacles import Mesh
    from hrm_opt.geometry.scene import Scene

    problem = parse_problem(SCENE, "hall.toml")
    # the goal check would reject this scene; build it by hand
    problem.scene = Scene([Mesh.from_file("hall", tmp_path / "hall.obj", position=[0.5, 0, 0])])
    cert = Certifier(problem).check(np.zeros((2, problem.robot.nq)))
    # coal's BVH distance is unsigned: every geometry is ~1 m from the walls
    assert Certifier(problem).clearances(np.zeros(problem.robot.nq))[0] > 0.5
    assert not cert.passed and cert.status == "collision"
    assert cert.clearance_obstacle == "hall"
    assert cert.min_clearance_m < -0.5
