"""Restart seeds: chains grown through free space keep the clearance, by the certifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.certify import Certifier
from hrm_opt.methods.scan.ik import IkResult
from hrm_opt.methods.scan.seeds import SeedSet, solve_with_restarts
from hrm_opt.methods.scan.serpentine import sample_configurations
from hrm_opt.problem.families import family_problems
from hrm_opt.result import Status


@pytest.fixture(scope="module")
def rows():
    return family_problems("rows?n=1&rows=3&gap=1.2..1.6&targets=10&seed=0")[0]


def test_an_accepting_keep_draws_the_same_chains():
    """``keep`` that accepts every link consumes the generator as no ``keep`` does (the
    Table III targets stay those of the paper's protocol)."""
    lim = np.full(8, math.radians(60))
    plain = sample_configurations(50, lim, 0.1285, rng=3)
    kept = sample_configurations(50, lim, 0.1285, rng=3, keep=lambda j, a, b: np.ones(len(a), bool))
    assert np.array_equal(plain, kept)
    none = sample_configurations(
        50, lim, 0.1285, rng=3, keep=lambda j, a, b: np.zeros(len(a), bool)
    )
    assert none.shape == (0, 9, 3)


def test_seeds_keep_the_margin_by_the_certifier(rows):
    """Every seed keeps the clearance it was grown with (link radius + 5 mm) by the
    independent certifier, is within the joint limits, and many grow through the rows."""
    robot = rows.robot
    margin = 0.005
    seeds = SeedSet(robot, rows.scene.obstacles, robot.link_radius + margin, robot.max_bend,
                    robot.lower_limits, robot.upper_limits, samples=2000)  # fmt: skip
    tips, Q = seeds.draw()
    assert len(Q) > 500 and seeds.time_s > 0
    assert np.allclose([robot.nodes(q)[-1] for q in Q[:50]], tips[:50], atol=1e-9)
    assert np.all(Q >= robot.lower_limits - 1e-12) and np.all(Q <= robot.upper_limits + 1e-12)
    cert = Certifier(rows, margin=margin)
    pick = np.random.default_rng(0).choice(len(Q), 200, replace=False)
    bad = [i for i in pick if not cert.check(Q[i][None]).passed]
    assert not bad, cert.check(Q[bad[0]][None]).failures
    # behind the rows (the targets' side): uniform joint draws almost never get there
    assert np.sum(tips[:, 0] > rows.task.targets[:, 0].min()) > 20


def test_nearest_seeds_come_nearest_first(rows):
    robot = rows.robot
    seeds = SeedSet(robot, rows.scene.obstacles, robot.link_radius, robot.max_bend,
                    robot.lower_limits, robot.upper_limits, samples=500)  # fmt: skip
    tips, Q = seeds.draw()
    target = rows.task.targets[0]
    near = seeds.nearest(target)
    assert near.shape == Q.shape
    d = [np.linalg.norm(robot.nodes(q)[-1] - target) for q in near[:20]]
    assert d == sorted(d) and d[0] == pytest.approx(np.min(np.linalg.norm(tips - target, axis=1)))


def _outcome(ok, q, n=3, msg="m"):
    return IkResult(q, Status.SUCCESS if ok else Status.FAILED, 0.0, 0.0, n, 0.0, msg)


def test_restarts_stop_at_the_first_success_and_say_so(rows):
    robot = rows.robot
    seeds = SeedSet(robot, rows.scene.obstacles, robot.link_radius, robot.max_bend,
                    robot.lower_limits, robot.upper_limits, samples=300)  # fmt: skip
    starts = []

    def once(target, axis, q_prev, q_start):
        starts.append(q_start)
        return _outcome(
            len(starts) == 3, q_prev if q_start is None else q_start, msg=f"try {len(starts)}"
        )

    r = solve_with_restarts(once, seeds, 8, rows.task.targets[0], np.array([1.0, 0, 0]),
                            robot.neutral())  # fmt: skip
    assert r.success and len(starts) == 3 and starts[0] is None
    assert r.iterations == 9 and "restart 2 from a seed; first: try 1" in r.message
    starts.clear()
    r = solve_with_restarts(once, seeds, 0, rows.task.targets[0], np.array([1.0, 0, 0]),
                            robot.neutral())  # fmt: skip
    assert not r.success and len(starts) == 1
    # a start check that refuses every seed: no restart, and the message says why
    starts.clear()
    r = solve_with_restarts(once, seeds, 8, rows.task.targets[0], np.array([1.0, 0, 0]),
                            robot.neutral(), accept=lambda q: False)  # fmt: skip
    assert not r.success and len(starts) == 1 and "no seed" in r.message
    # a spent time limit: no restart either
    starts.clear()
    r = solve_with_restarts(once, seeds, 8, rows.task.targets[0], np.array([1.0, 0, 0]),
                            robot.neutral(), time_limit=0.0)  # fmt: skip
    assert not r.success and len(starts) == 1 and "time limit" in r.message
