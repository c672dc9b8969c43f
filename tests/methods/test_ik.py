"""Optimisation IK (nlp, qp) on reachable targets, and the Table III grid."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hrm_opt.certify.certifier import Certifier
from hrm_opt.geometry.obstacles import Cylinder, Sphere
from hrm_opt.geometry.scene import Scene
from hrm_opt.methods.scan.ik import CLEARANCE_PAD, IkOptions, link_points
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
    assert gap >= 3e-3  # the margin, between the samples too


POST_RADIUS = 0.03


def rows_of_posts(robot, n_rows: int = 2, seed: int = 0) -> Problem:
    """Rows of vertical posts (radius 30 mm, 130-160 mm gaps) 0.3, 0.5, ... m in front of
    the fixed base, the first row's middle post on the straight arm (which penetrates
    it by 80 mm)."""
    rng = np.random.default_rng(seed)
    posts = []
    for i in range(n_rows):
        y0 = 0.0 if i % 2 == 0 else 0.5 * (0.145 + 2 * POST_RADIUS)
        ys = [y0]
        for sign in (1.0, -1.0):
            y = y0
            for _ in range(2 if i % 2 == 0 else 1 + (sign > 0)):
                y += sign * (rng.uniform(0.13, 0.16) + 2 * POST_RADIUS)
                ys.append(y)
        for j, y in enumerate(sorted(ys)):
            centre = [0.3 + 0.2 * i, y, 0.0]
            posts.append(Cylinder.make(f"post_{i}{j}", centre, [0, 0, 1], POST_RADIUS, 0.8))
    return Problem(name="rows", robot=robot, scene=Scene(posts), task=None)


def targets_behind(problem, n: int, *, clearance: float = 0.008, seed: int = 1):
    """``(n, nq)`` random configurations (40 deg bend cones) whose links keep ``clearance``
    from the (vertical, tall) posts and whose tips are behind the last row: their tips
    are reachable targets by construction."""
    robot = problem.robot
    rng = np.random.default_rng(seed)
    posts = problem.scene.obstacles
    last = max(o.position[0] for o in posts)
    out = []
    while len(out) < n:
        cfg = sample_configurations(20000, np.full(robot.n_joints, math.radians(40.0)),
                                    robot.link_length, rng=rng)  # fmt: skip
        a, b = cfg[:, :-1, :2], cfg[:, 1:, :2]
        ab = b - a
        gap = np.full(len(cfg), np.inf)
        for o in posts:
            p = o.position[:2]
            t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
            d = np.linalg.norm(a + t[..., None] * ab - p, axis=-1).min(axis=1)
            gap = np.minimum(gap, d - o.radius - robot.link_radius)
        ok = (gap >= clearance) & (cfg[:, -1, 0] > last + 0.05)
        ok &= np.abs(cfg[:, :, 2]).max(axis=1) < 0.3
        out += [robot.q_from_nodes(c) for c in cfg[ok]]
    return np.array(out[:n])


@pytest.fixture(scope="module")
def posts(robot):
    problem = rows_of_posts(robot, 2)
    return problem, targets_behind(problem, 10)


#: From the straight (colliding) arm: targets of :func:`targets_behind` reached at the
#: margin, measured - without restarts the others end in a local minimum against the
#: posts; with the default restarts from collision-free seeds all are reached
FROM_STRAIGHT = {("NlpIk", 0): 5, ("QpIk", 0): 5, ("NlpIk", 16): 10, ("QpIk", 16): 10}


@pytest.mark.parametrize(
    ("cls", "restarts"),
    [
        (NlpIk, 0),
        pytest.param(NlpIk, IkOptions().restarts, marks=pytest.mark.slow),  # 6 s
        (QpIk, 0),
        (QpIk, IkOptions().restarts),
    ],
)
def test_from_the_straight_colliding_arm_through_posts_at_the_margin(robot, posts, cls,
                                                                     restarts):  # fmt: skip
    problem, configurations = posts
    margin = 0.005
    cert = Certifier(problem)
    assert cert.clearances(robot.neutral())[0] < -0.07  # the straight arm cuts a post
    lim = np.full(robot.n_joints, robot.max_bend)
    options = IkOptions(margin=margin, position_tolerance=1e-3, restarts=restarts)
    ik = cls(problem, options, limits=lim, orientation=False, confined_joints=0)
    reached = 0
    for q in configurations:
        target = robot.nodes(q)[-1]
        r = ik.solve(target, np.array([1.0, 0.0, 0.0]), robot.neutral())
        assert "failed at step" not in r.message
        if r.success:
            reached += 1
            assert r.position_error <= 1e-3 and r.clearance >= -0.5 * CLEARANCE_PAD
            # the margin by the independent certifier, not only at the rows' samples
            assert cert.clearances(r.q)[0] >= margin, r.message
        else:
            assert r.message
    assert reached == FROM_STRAIGHT[cls.__name__, restarts], f"{cls.__name__}: {reached}/10"


TABLE_III_KEYS = {"tolerance_m", "limit_deg", "success_rate", "iterations_median",
                  "iterations_p95", "time_median_ms", "time_p95_ms", "protocol",
                  "limit_shape"}  # fmt: skip


def test_table_row_statistics_and_units():
    """Rates over every target; medians and 95th percentiles over the converged ones (a
    failed solve's iterations are its cap); times given in s, shown in ms."""
    row = table_row(1e-3, 60, [True, True, False, True], [3, 5, 300, 40],
                    [0.001, 0.002, 0.090, 0.010])  # fmt: skip
    assert set(row) == TABLE_III_KEYS - {"protocol", "limit_shape"}
    assert row["tolerance_m"] == 1e-3 and row["limit_deg"] == 60.0
    assert row["success_rate"] == 0.75
    assert row["iterations_median"] == 5.0
    assert row["iterations_p95"] == pytest.approx(np.percentile([3, 5, 40], 95))
    assert row["time_median_ms"] == pytest.approx(2.0, rel=1e-12)
    assert row["time_p95_ms"] == pytest.approx(1e3 * np.percentile([0.001, 0.002, 0.01], 95))
    none = table_row(1e-3, 20, [False, False], [300, 300], [0.1, 0.1])
    assert none["success_rate"] == 0.0 and np.isnan(none["iterations_median"])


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


def test_qp_takes_full_steps_without_obstacles():
    """Without obstacles nothing limits the tip step (only the joint step limit and the
    cones): Gauss-Newton converges in a handful of QP steps, as pink does (4-5 on these
    targets); with the 20 mm cap of every step it took 19-20."""
    rows = table_iii("qp", n_targets=20, tolerances=(1e-3, 1e-6), limits_deg=(60,))
    for row in rows:
        assert row["success_rate"] == 1.0
        assert row["iterations_median"] <= 8, row
