"""Scan methods: the tip follows a scan path with a fixed base, one IK per scan point.

``heuristic``
    The paper's serpentine IK (eq. 15) with the regional bend limits of eq. (16)
    (:mod:`hrm_opt.methods.scan.serpentine`); each update's collision risk is assessed with the 3DSE
    of every corner against the obstacles (coal, :func:`hrm_opt.geometry.envelope_prisms.path_clearance`)
    and a colliding update is damped (see :func:`hrm_opt.methods.scan.serpentine.serpentine_ik`).
``nlp``
    IPOPT over the joint angles (:class:`hrm_opt.methods.scan.ik.NlpIk`).
``qp``
    Differential IK through qpsolvers (:class:`hrm_opt.methods.scan.ik.QpIk`).

Every scan is certified by :func:`hrm_opt.certify.certifier.certify_scan` (every configuration
and the straight joint-space moves between consecutive ones).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numpy as np

from hrm_opt.methods.base import parse_options
from hrm_opt.methods.scan.ik import IkOptions
from hrm_opt.result import Result, Status

__all__ = ["ScanOptions", "solve_scan", "SCAN_METHODS", "joint_motion"]

SCAN_METHODS = ("heuristic", "nlp", "qp")


@dataclass(frozen=True)
class ScanOptions(IkOptions):
    """Options of the scan methods: those of :class:`hrm_opt.methods.scan.ik.IkOptions` and these.

    Attributes
    ----------
    tolerance : float
        Convergence threshold ``D`` of the heuristic [m]. Default 1e-5.
    heuristic_iterations : int
        Iteration cap of the heuristic. Default 500.
    collision_check : bool
        Assess each heuristic update with the 3DSE (default True).
    """

    tolerance: float = 1e-5
    heuristic_iterations: int = 500
    collision_check: bool = True

    def ik_options(self) -> IkOptions:
        """The :class:`IkOptions` part (for ``nlp`` and ``qp``)."""
        return IkOptions(**{f.name: getattr(self, f.name) for f in fields(IkOptions)})


def joint_motion(problem, initial, qs) -> dict:
    """Total joint motion ``sum ||dq||`` [rad] from ``initial`` through the solved ``qs``,
    split into the confined and the work region (per universal joint, both axes)."""
    robot = problem.robot
    task = problem.task
    conf = np.zeros(robot.nq, dtype=bool)
    for uj in robot.joints:
        if uj.index < task.confined_joints:
            conf[list(uj.q_index)] = True
    chain = [np.asarray(initial, dtype=float)] + [q for q in qs if np.all(np.isfinite(q))]
    steps = np.diff(np.array(chain), axis=0) if len(chain) > 1 else np.zeros((0, robot.nq))
    return {
        "joint_motion_rad": float(np.linalg.norm(steps, axis=1).sum()),
        "joint_motion_confined_rad": float(np.linalg.norm(steps[:, conf], axis=1).sum()),
        "joint_motion_work_rad": float(np.linalg.norm(steps[:, ~conf], axis=1).sum()),
    }


class _Heuristic:
    def __init__(self, problem, options: ScanOptions):
        from hrm_opt.methods.scan.serpentine import SerpentineOptions

        self.problem = problem
        robot = problem.robot
        self.robot = robot
        self.limits = problem.task.bend_limits(robot)
        self.opts = SerpentineOptions(
            tolerance=options.tolerance, max_iterations=options.heuristic_iterations
        )
        self.margin = options.margin
        self.check = options.collision_check and len(problem.scene) > 0
        self.build_time_s = 0.0
        base = robot.base_placement()
        self.heading = np.asarray(base.rotation)[:, 0]

    def collides(self, nodes) -> bool:
        from hrm_opt.geometry.envelope_prisms import path_clearance

        c = path_clearance(
            nodes, self.robot.link_length, self.robot.link_radius, self.problem.scene,
            heading=self.heading,
        )  # fmt: skip
        return c.distance < self.margin

    def solve(self, target, axis, q_prev):
        from hrm_opt.methods.scan.ik import IkResult
        from hrm_opt.methods.scan.serpentine import serpentine_ik

        t0 = time.perf_counter()
        robot = self.robot
        nodes0 = robot.nodes(q_prev)
        res = serpentine_ik(
            nodes0,
            target,
            robot.link_length,
            self.limits,
            heading=self.heading,
            tip_direction=axis if self.problem.task.orientation else None,
            options=self.opts,
            collides=self.collides if self.check else None,
        )
        q = robot.q_from_nodes(res.nodes, strict=False)
        d = res.nodes[-1] - res.nodes[-2]
        e_a = math.acos(max(-1.0, min(1.0, float(d @ axis) / np.linalg.norm(d))))
        if not self.problem.task.orientation:
            e_a = 0.0
        return IkResult(
            q, bool(res.converged), float(res.error), e_a, int(res.iterations),
            time.perf_counter() - t0, f"heuristic: {res.message}",
        )  # fmt: skip


_SOLVERS: dict = {}


def _solver(problem, method: str, options: ScanOptions):
    key = (id(problem), problem.content_hash, method, options)
    if key not in _SOLVERS:
        if method == "heuristic":
            s = _Heuristic(problem, options)
        elif method == "nlp":
            from hrm_opt.methods.scan.ik import NlpIk

            s = NlpIk(problem, options.ik_options())
        else:
            from hrm_opt.methods.scan.ik import QpIk

            s = QpIk(problem, options.ik_options())
        if len(_SOLVERS) > 8:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = (s, True)
        return s, True
    return _SOLVERS[key][0], False


def solve_scan(problem, method: str, options=None, seed: int = 0) -> Result:
    """Run a scan method over every scan point and certify the whole scan."""
    from hrm_opt.certify.certifier import certify_scan

    opts = (
        options
        if isinstance(options, ScanOptions)
        else parse_options(ScanOptions, options, f"methods.{method}")
    )
    task = problem.task
    path = task.path
    try:
        solver, built = _solver(problem, method, opts)
    except ValueError as exc:  # e.g. a QP backend that is not installed
        from hrm_opt.exceptions import BadInputError

        raise BadInputError(str(exc), field=f"methods.{method}") from None
    n = len(path)
    qs = np.full((n, problem.robot.nq), np.nan)
    q_prev = np.asarray(task.initial, dtype=float)
    failed, iters, times = [], [], []
    t0 = time.perf_counter()
    stopped = None
    for k in range(n):
        r = solver.solve(path.positions[k], path.axes[k], q_prev)
        iters.append(r.iterations)
        times.append(r.time_s)
        if r.converged and np.all(np.isfinite(r.q)):
            qs[k] = r.q
            q_prev = r.q
        else:
            failed.append((k, r.message, r.position_error))
            if task.on_failure == "stop":
                stopped = k
                break
    solve_time = time.perf_counter() - t0
    result = Result(
        problem=problem.name,
        method=method,
        status=Status.SUCCESS,
        solve_time_s=solve_time,
        seed=seed,
        timings={
            "solve_s": solve_time,
            "build_s": solver.build_time_s if built else 0.0,
            "per_point_median_s": float(np.median(times)) if times else math.nan,
        },
        stats={
            "points": n,
            "solved_points": int(np.all(np.isfinite(qs), axis=1).sum()),
            "iterations_median": float(np.median(iters)) if iters else 0.0,
            "iterations_max": int(max(iters)) if iters else 0,
            "failed_points": [k for k, _, _ in failed],
        },
    )
    result.q = qs
    result.d = np.arange(n, dtype=float)
    result.nodes = np.array(path.positions)
    result.path_length_m = float(path.length())
    result.metrics = joint_motion(problem, task.initial, qs)
    t1 = time.perf_counter()
    cert = certify_scan(problem, qs, margin=0.0)
    result.timings["certify_s"] = time.perf_counter() - t1
    result.certificate = cert.to_dict()
    result.min_clearance_m = cert.min_clearance_m
    result.max_bend_deg = cert.max_bend_deg
    result.metrics.update({k: v for k, v in cert.extra.items() if not isinstance(v, list)})
    note = ""
    if failed:
        k, msg, err = failed[0]
        note = (
            f"{len(failed)} of {n} point(s) not reached "
            f"(first: point {k}, {msg}, tip error {err * 1000:.2f} mm)"
        )
        if stopped is not None:
            note += f"; stopped at point {stopped}"
    if cert.passed and not failed:
        result.message = (
            f"{n} scan points, certified; tip error max "
            f"{cert.extra['position_error_max_m'] * 1000:.3f} mm"
        )
    else:
        result.status = Status.COLLISION if cert.status == "collision" else Status.FAILED
        parts = [p for p in (note, "; ".join(cert.failures)) if p]
        result.message = "; ".join(parts)
    return result
