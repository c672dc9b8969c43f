"""What the scan methods share: options, the point-by-point loop, certification.

A scan method (``heuristic``, ``nlp``, ``qp``: :mod:`.heuristic`, :mod:`.nlp_ik`,
:mod:`.qp_ik`) provides a point solver; :func:`run_scan` solves every scan point from the
previous configuration and certifies the whole scan with
:func:`hrm_opt.certify.certify_scan` (every configuration and the straight joint-space
moves between consecutive ones).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numpy as np

from hrm_opt.exceptions import BadInputError, SolverError
from hrm_opt.methods.scan.ik import IkOptions, IkResult
from hrm_opt.ranges import option
from hrm_opt.result import PointOutcome, Result, Status

__all__ = ["ScanOptions", "run_scan", "point_solver", "joint_motion"]


@dataclass(frozen=True)
class ScanOptions(IkOptions):
    """Options of the scan methods: those of :class:`hrm_opt.methods.scan.ik.IkOptions` and these.

    Attributes
    ----------
    tolerance : float
        Convergence threshold ``D`` of the heuristic [m]. Default 1e-5; range (0, 0.1] m.
    heuristic_iterations : int
        Iteration cap of the heuristic. Default 500; range [1, 1000000].
    collision_check : bool
        Assess each heuristic update with the 3DSE (default True).
    """

    tolerance: float = option(1e-5, gt=0.0, le=0.1, unit="m")
    heuristic_iterations: int = option(500, ge=1, le=1000000)
    collision_check: bool = option(True)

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


_SOLVERS: dict = {}


def point_solver(problem, method: str, make, options: ScanOptions):
    """The cached per-point solver ``make(problem, options)`` of a scan method; returns
    ``(solver, built)``. Every point solver has ``solve(target, axis, q_prev) ->
    IkResult`` and ``build_time_s``."""
    key = (id(problem), problem.content_hash, method, options)
    if key not in _SOLVERS:
        if len(_SOLVERS) > 8:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = make(problem, options)
        return _SOLVERS[key], True
    return _SOLVERS[key], False


def run_scan(problem, method: str, make, options: ScanOptions, seed: int = 0) -> Result:
    """Solve every scan point with the method's point solver and certify the whole scan.

    Parameters
    ----------
    problem : Problem
        A ``kind = "scan"`` problem.
    method : str
        The method's name (for the result and the solver cache).
    make : callable
        ``make(problem, options)`` -> point solver (see :func:`point_solver`).
    options : ScanOptions
    seed : int
    """
    from hrm_opt.certify.certifier import certify_scan

    opts = options
    task = problem.task
    path = task.path
    try:
        solver, built = point_solver(problem, method, make, opts)
    except BadInputError as exc:  # e.g. a QP backend that is not installed
        raise BadInputError(exc.reason, field=f"methods.{method}.{exc.field}") from None
    n = len(path)
    qs = np.full((n, problem.robot.nq), np.nan)
    q_prev = np.asarray(task.initial, dtype=float)
    failed, iters, times, points = [], [], [], []
    t0 = time.perf_counter()
    stopped = None
    for k in range(n):
        try:
            r = solver.solve(path.positions[k], path.axes[k], q_prev)
        except SolverError as exc:  # the point fails, the scan goes on (or stops)
            r = IkResult(q_prev, Status.ERROR, math.nan, math.nan, 0, 0.0, f"solver: {exc}")
        iters.append(r.iterations)
        times.append(r.time_s)
        ok = r.success and np.all(np.isfinite(r.q))
        points.append(
            PointOutcome(k, Status.SUCCESS if ok else r.status, r.message,
                         iterations=int(r.iterations), time_s=float(r.time_s))
        )  # fmt: skip
        if ok:
            qs[k] = r.q
            q_prev = r.q
        else:
            failed.append((k, r.message, r.position_error))
            if task.on_failure == "stop":
                stopped = k
                break
    for k in range(len(points), n):
        points.append(PointOutcome(k, Status.FAILED, f"not attempted: stopped at point {stopped}"))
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
    result.points = points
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
    # the certifier's own per-point errors (Pinocchio FK), and its verdict per point
    e_pos, e_ax = cert.extra["position_error_m"], cert.extra["axis_error_deg"]
    for p in points:
        p.position_error_m, p.axis_error_deg = float(e_pos[p.index]), float(e_ax[p.index])
        if p.success and not (p.position_error_m <= task.position_tolerance):
            p.status = Status.FAILED
            p.message = f"certifier: tip error {p.position_error_m * 1000:.3f} mm"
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
        result.status = Status.COLLISION if cert.status == Status.COLLISION else Status.FAILED
        parts = [p for p in (note, "; ".join(cert.failures)) if p]
        result.message = "; ".join(parts)
    return result
