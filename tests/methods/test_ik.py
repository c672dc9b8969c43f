"""Optimisation IK (nlp, qp) on reachable targets, and the Table III grid."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hrm_opt.geometry.obstacles import Sphere
from hrm_opt.geometry.scene import Scene
from hrm_opt.methods.scan.ik import IkOptions, link_points
from hrm_opt.methods.scan.nlp_ik import NlpIk
from hrm_opt.methods.scan.qp_ik import QpIk
from hrm_opt.methods.scan.serpentine import sample_configurations
from hrm_opt.methods.scan.table_iii import table_iii, table_row
from hrm_opt.problem.problem import Problem
from hrm_opt.robot.model import HRM

from ..conftest import ROOT


@pytest.fixture(scope="module")
def robot():
    return HRM.from_urdf(ROOT / "models" / "urdf" / "hrm16.urdf")


def _free(robot, obstacles=()):
    return Problem(name="free", robot=robot, scene=Scene(list(obstacles)), task=None)


@pytest.mark.parametrize("cls", [NlpIk, QpIk])
def test_reachable_targets_are_reached_within_regional_limits(robot, cls):
    lim = np.radians([30.0] * 4 + [45.0] * 4)
    targets = sample_configurations(30, lim, robot.link_length, rng=5)[:, -1]
    ik = cls(_free(robot), IkOptions(), limits=lim, orientation=False, confined_joints=4)
    ok = 0
    for t in targets:
        r = ik.solve(t, np.array([1.0, 0.0, 0.0]), np.zeros(robot.nq))
        if r.success:
            ok += 1
            assert np.linalg.norm(robot.nodes(r.q)[-1] - t) <= 1e-4 + 1e-9
            assert np.all(robot.bend_angles(r.q) <= lim + 1e-6)
    assert ok >= 29, f"{cls.__name__}: {ok}/30"


@pytest.mark.parametrize("cls", [NlpIk, QpIk])
def test_camera_axis_and_obstacle_clearance(robot, cls):
    """Orientation held, and a sphere put on the obstacle-free solution is avoided."""
    cfg = sample_configurations(1, np.radians([40.0] * 8), robot.link_length, rng=2)[0]
    target = cfg[-1]
    axis = (cfg[-1] - cfg[-2]) / robot.link_length
    lim = np.full(8, math.radians(60))
    free = cls(_free(robot), IkOptions(), limits=lim, orientation=True, confined_joints=0)
    r0 = free.solve(target, axis, np.zeros(robot.nq))
    assert r0.success, r0.message
    nodes = robot.nodes(r0.q)
    d = nodes[4] - nodes[3]
    side = np.cross(d, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    centre = nodes[4] + 0.07 * side  # 30 mm from the surface of the free solution's link
    sphere = Sphere.make("ball", centre, 0.04)
    pts0 = link_points(nodes, 9)
    assert np.linalg.norm(pts0 - centre, axis=1).min() - 0.04 - robot.link_radius < 0
    ik = cls(_free(robot, [sphere]), IkOptions(), limits=lim, orientation=True,
             confined_joints=0)  # fmt: skip
    r = ik.solve(target, axis, np.zeros(robot.nq))
    assert r.success, r.message
    assert r.axis_error <= 0.01 + 1e-9
    pts = link_points(robot.nodes(r.q), 17)
    gap = np.linalg.norm(pts - centre, axis=1).min() - 0.04 - robot.link_radius
    assert gap >= -1e-3  # the IK keeps 3 mm at its 5 samples per link


TABLE_III_KEYS = {"tolerance_m", "limit_deg", "success_rate", "iterations_median",
                  "iterations_p95", "time_median_ms", "time_p95_ms"}  # fmt: skip


def test_table_row_statistics_and_units():
    """Rates, medians and 95th percentiles of the outcomes; times given in s, shown in ms."""
    row = table_row(1e-3, 60, [True, True, False, True], [3, 5, 7, 40],
                    [0.001, 0.002, 0.004, 0.010])  # fmt: skip
    assert set(row) == TABLE_III_KEYS
    assert row["tolerance_m"] == 1e-3 and row["limit_deg"] == 60.0
    assert row["success_rate"] == 0.75
    assert row["iterations_median"] == 6.0
    assert row["iterations_p95"] == pytest.approx(np.percentile([3, 5, 7, 40], 95))
    assert row["time_median_ms"] == pytest.approx(3.0, rel=1e-12)
    assert row["time_p95_ms"] == pytest.approx(1e3 * np.percentile([0.001, 0.002, 0.004, 0.01], 95))


def test_table_iii_rows(robot):
    n = 5
    for method in ("heuristic", "qp", "nlp"):
        t0 = time.perf_counter()
        rows = table_iii(method, n_targets=n, tolerances=(1e-3,), limits_deg=(60,))
        wall_ms = 1e3 * (time.perf_counter() - t0)
        assert len(rows) == 1
        row = rows[0]
        assert set(row) == TABLE_III_KEYS
        assert row["tolerance_m"] == 1e-3 and row["limit_deg"] == 60.0
        assert row["success_rate"] >= 0.8
        cap = 500 if method == "heuristic" else 300  # the methods' iteration caps
        assert 1 <= row["iterations_median"] <= row["iterations_p95"] <= cap
        # per-target solve times in ms: at least half of the n targets took the median
        # or longer, and together they cannot have taken longer than the whole call
        assert 0 < row["time_median_ms"] <= row["time_p95_ms"]
        assert row["time_median_ms"] * math.ceil(n / 2) <= wall_ms, (method, row, wall_ms)
    with pytest.raises(ValueError):
        table_iii("magic", n_targets=1)
