"""``heuristic`` scan method: the paper's serpentine IK with regional limits, per scan point.

Each scan point is solved by :func:`~hrm_opt.methods.scan.serpentine.serpentine_ik`
(eq. (15)) from the previous configuration, with the regional bend limits of eq. (16);
with ``collision_check`` each update's collision risk is assessed with the 3DSE of every
corner against the obstacles and a colliding update is damped.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hrm_opt.constraints.corner_clearance import SceneClearance
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.scan.runner import ScanOptions, run_scan
from hrm_opt.methods.scan.seeds import SeedSet, solve_with_restarts

__all__ = ["HeuristicScan", "solve_heuristic"]


class HeuristicScan:
    """Per-point solver of the ``heuristic`` scan method (see the module docstring).

    Parameters
    ----------
    problem : Problem
    options : ScanOptions
    limits : (N,) array, optional
        Per-joint bend limits [rad] (default: the scan task's regional limits).
    orientation : bool, optional
        Hold the axis (default: the task's ``orientation``).
    restarts : int
        After a failed point, up to this many more solves from collision-free seeds
        (default 0: the paper's method, each point from the previous configuration; the
        reach method passes its ``restarts`` option, so a colliding start works).
    """

    def __init__(self, problem, options: ScanOptions, *, limits=None, orientation=None,
                 restarts: int = 0):  # fmt: skip
        from hrm_opt.methods.scan.serpentine import SerpentineOptions

        self.problem = problem
        robot = problem.robot
        self.robot = robot
        task = problem.task
        self.limits = np.asarray(task.bend_limits(robot) if limits is None else limits, float)
        self.orientation = bool(task.orientation if orientation is None else orientation)
        self.opts = SerpentineOptions(
            tolerance=options.tolerance, max_iterations=options.heuristic_iterations
        )
        self.margin = options.margin
        self.check = options.collision_check and len(problem.scene) > 0
        t0 = time.perf_counter()
        self.clearance = SceneClearance(problem.scene, robot.link_length, robot.link_radius).build()
        self.build_time_s = time.perf_counter() - t0
        base = robot.base_placement()
        self.heading = np.asarray(base.rotation)[:, 0]
        self.restarts = int(restarts)
        #: time spent in :meth:`collides` [s], summed over every solve (the 3DSE checks
        #: are most of a point's time on mesh scenes; the serpentine update itself is
        #: ~0.1 ms)
        self.check_time_s = 0.0
        self.point_time_limit = options.point_time_limit
        analytic = [o for o in problem.scene.obstacles if o.analytic]
        #: restart seeds (:class:`~hrm_opt.methods.scan.seeds.SeedSet`), as the IKs'
        self.seed_set = SeedSet(
            robot, analytic, robot.link_radius + self.margin, self.limits,
            robot.lower_limits, robot.upper_limits, samples=options.seed_samples,
            link_samples=options.link_samples,
        )  # fmt: skip

    @property
    def seeds_time_s(self) -> float:
        """Time spent drawing the restart seeds [s] (once per solver)."""
        return self.seed_set.time_s

    def collides(self, nodes) -> bool:
        """True when some corner's 3DSE (the straight arm behind the base along the
        heading included) comes closer than the margin to an obstacle - the constraint
        layer's 3DSE corner clearance, evaluated as numbers."""
        t0 = time.perf_counter()
        c = self.clearance.path(nodes, self.heading, threshold=self.margin)
        self.check_time_s += time.perf_counter() - t0
        return c.value < self.margin

    def solve(self, target, axis, q_prev):
        """Reach ``target`` [m] from ``q_prev`` (a colliding one included); after a failure
        up to ``restarts`` more solves from the seeds nearest the target that pass the
        3DSE check (:func:`~hrm_opt.methods.scan.seeds.solve_with_restarts`)."""

        def free(q) -> bool:  # a start the serpentine update accepts
            return not (self.check and self.collides(self.robot.nodes(q)))

        return solve_with_restarts(self.solve_once, self.seed_set, self.restarts, target,
                                   axis, q_prev, accept=free,
                                   time_limit=self.point_time_limit)  # fmt: skip

    def solve_once(self, target, axis, q_prev, q_start=None):
        """One serpentine solve from ``q_start`` (default ``q_prev``)."""
        from hrm_opt.methods.scan.ik import IkResult
        from hrm_opt.methods.scan.serpentine import serpentine_ik

        t0 = time.perf_counter()
        robot = self.robot
        nodes0 = robot.nodes(q_prev if q_start is None else q_start)
        res = serpentine_ik(
            nodes0,
            target,
            robot.link_length,
            self.limits,
            heading=self.heading,
            tip_direction=axis if self.orientation else None,
            options=self.opts,
            collides=self.collides if self.check else None,
        )
        q = robot.q_from_nodes(res.nodes, strict=False)
        d = res.nodes[-1] - res.nodes[-2]
        e_a = math.acos(max(-1.0, min(1.0, float(d @ axis) / np.linalg.norm(d))))
        if not self.orientation:
            e_a = 0.0
        return IkResult(
            q, res.status, float(res.error), e_a, int(res.iterations),
            time.perf_counter() - t0, f"heuristic: {res.message}",
        )  # fmt: skip


def solve_heuristic(problem, options: ScanOptions, seed: int = 0):
    """The whole scan with :class:`HeuristicScan`, certified (see :func:`run_scan`)."""
    return run_scan(problem, "heuristic", HeuristicScan, options, seed)


register_method(
    "heuristic",
    "scan",
    ScanOptions,
    solve_heuristic,
    color="#1f77b4",
    summary="the paper's serpentine IK (eq. 15) with regional limits (eq. 16)",
)
