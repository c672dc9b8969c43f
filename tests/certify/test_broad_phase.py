"""The certifier's broad phase prunes pairs without changing a single certificate field.

Every comparison certifies the same motion twice, with the broad phase (the default)
and without it (``broad_phase=False``: coal's distance of every robot-geometry/obstacle
pair at every sample), and requires the two certificates to be identical field for
field (the clearance, its pair, place and closest points, the verdict, the failures,
bends, limits, tip and deviation figures, scan errors), except the time taken.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import hrm_opt
from hrm_opt.certify.certifier import Certifier, certify_reach, certify_scan, certify_trajectory
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods.base import replay_path
from hrm_opt.methods.reference import reference_curve
from hrm_opt.methods.traverse.geometric import solve_geometric
from hrm_opt.problem.problem import parse_problem

#: 10 + 10 generated problems (member i of a family comes from seed i alone)
FAMILIES = ("cylinders?n=10&gap=1.1..1.6&seed=0", "plates?n=10&gap=1.1..1.6&seed=100")

SCENE = """
name = "broad"
[robot]
urdf = "models/urdf/hrm18.urdf"
[[obstacles]]
type = "sphere"
name = "ball"
center = [1.6, 0.0, 0.0]
radius = 0.05
[[obstacles]]
type = "box"
name = "crate"
center = [1.3, 0.3, 0.1]
size = [0.1, 0.2, 0.3]
rpy_deg = [10.0, 20.0, 30.0]
[[obstacles]]
type = "cylinder"
name = "post"
center = [1.2, -0.25, 0.0]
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


def _fields(cert) -> str:
    """Every field but the time, exactly (``repr`` round-trips floats; NaN equals NaN)."""
    d = cert.to_dict()
    d.pop("time_s")
    return repr(d)


def _assert_same(pruned, full, what: str) -> None:
    assert _fields(pruned) == _fields(full), what


def _same_trajectory(problem, d, qs, poly, what: str) -> None:
    """The whole motion, then a part of it: up to its first collision (a near miss),
    or its first half when it has none."""
    full = certify_trajectory(problem, d, qs, nodes_poly=poly, broad_phase=False)
    pruned = certify_trajectory(problem, d, qs, nodes_poly=poly)
    _assert_same(pruned, full, what)
    reference = Certifier(problem, broad_phase=False)
    if full.min_clearance_m < 0.0:
        clear = np.array([reference.clearances(q)[0] for q in qs])
        end = int(np.argmax(clear < 0.0))
    else:
        end = len(qs) // 2
    if end >= 2:
        part = {"at": d[:end], "nodes_poly": poly}
        full = reference.check(qs[:end], **part)
        _assert_same(Certifier(problem).check(qs[:end], **part), full, f"{what}, [:{end}]")


def _straight(problem):
    robot = problem.robot
    start = robot.nodes(robot.neutral())[-1]
    return discretize(np.array([start, problem.task.goal]), robot.link_length)


def _paths(problem, geometric: bool, straight: bool = True):
    """(label, node path): the geometric plan or the reference, and the straight line."""
    out = []
    plan = solve_geometric(problem, None, 0) if geometric else None
    if plan is not None and plan.path is not None:
        out.append(("geometric", plan.path))
    else:
        ref = reference_curve(problem)
        if ref.ok:
            out.append(("reference", discretize(ref.curve, problem.robot.link_length)))
    if straight or not out:
        out.append(("straight", _straight(problem)))
    return out


class _CountDistances:
    """Counts coal distance queries made through Pinocchio (pairs measured)."""

    def __init__(self, monkeypatch, pairs: int):
        self.n = 0
        one, every = pin.computeDistance, pin.computeDistances

        def count_one(*args):
            self.n += 1
            return one(*args)

        def count_every(*args):
            self.n += pairs
            return every(*args)

        monkeypatch.setattr(pin, "computeDistance", count_one)
        monkeypatch.setattr(pin, "computeDistances", count_every)


@pytest.fixture(scope="module")
def spheres():
    return parse_problem(SCENE, "broad.toml")


def test_random_motions_are_certified_alike(spheres):
    """Random joint-space moves between random configurations (some through obstacles,
    some beyond the bend limits) and paths past and through the obstacles."""
    robot = spheres.robot
    rng = np.random.default_rng(11)
    verdicts = set()
    for i in range(8):
        # every other motion beyond the bend limits
        scale = 1.0 if i % 2 else 1.4
        a, b = robot.random_configuration(rng, scale), robot.random_configuration(rng, scale)
        a[0], b[0] = rng.uniform(0.0, 1.2, size=2)  # platform travel [m]
        qs = a + np.linspace(0.0, 1.0, 40)[:, None] * (b - a)
        full = Certifier(spheres, broad_phase=False).check(qs)
        pruned = Certifier(spheres).check(qs)
        _assert_same(pruned, full, "random motion")
        verdicts.add(full.status.value)
        verdicts.add("limits" if full.limit_violations else "")
    start = robot.nodes(robot.neutral())[-1]
    through = discretize(np.array([start, [2.0, 0.0, 0.0]]), robot.link_length)
    for what, path in [*_paths(spheres, geometric=False), ("through the ball", through)]:
        d, qs, poly = replay_path(spheres, path)
        _same_trajectory(spheres, d, qs, poly, what)
        verdicts.add(certify_trajectory(spheres, d, qs, nodes_poly=poly).status.value)
    assert {"success", "collision", "limits"} <= verdicts


def test_pruning_measures_few_pairs(monkeypatch):
    """The broad phase is on by default: fewer than 5 % of the pair distances of
    paper_cylinders' geometric motion are measured."""
    problem = hrm_opt.load_problem("paper_cylinders")
    path = solve_geometric(problem, None, 0).path
    d, qs, poly = replay_path(problem, path)
    pairs = len(Certifier(problem).geom_model.collisionPairs)
    counter = _CountDistances(monkeypatch, pairs)
    cert = certify_trajectory(problem, d, qs, nodes_poly=poly)
    assert cert.passed
    assert counter.n < 0.05 * pairs * len(qs)


@pytest.mark.slow
def test_shipped_problems_are_certified_alike():
    """Every shipped problem: the geometric plan (or the reference) and a straight line
    for traverses, the ``qp`` solution through the scan route for scans."""
    problems = hrm_opt.shipped_problems()
    assert problems
    for sp in problems:
        problem = hrm_opt.load_problem(sp.name)
        if sp.kind == "scan":
            result = hrm_opt.solve(problem, "qp")
            assert result.q is not None, sp.name
            full = certify_scan(problem, result.q, broad_phase=False)
            _assert_same(certify_scan(problem, result.q), full, f"{sp.name}: scan")
            continue
        if sp.kind == "reach":
            result = hrm_opt.solve(problem, "nlp")
            full = certify_reach(problem, result.q, broad_phase=False)
            _assert_same(certify_reach(problem, result.q), full, f"{sp.name}: reach")
            continue
        for what, path in _paths(problem, geometric=True):
            d, qs, poly = replay_path(problem, path)
            _same_trajectory(problem, d, qs, poly, f"{sp.name}: {what}")


@pytest.mark.slow
def test_generated_problems_are_certified_alike():
    """20 generated problems: the reference through the posts/plates (the arm hits
    them) and its part up to the first hit; every other problem a straight line too."""
    problems = [p for spec in FAMILIES for p in hrm_opt.family_problems(spec)]
    assert len(problems) == 20
    for i, problem in enumerate(problems):
        for what, path in _paths(problem, geometric=False, straight=i % 2 == 0):
            d, qs, poly = replay_path(problem, path)
            _same_trajectory(problem, d, qs, poly, f"{problem.name}: {what}")
