"""What the scan methods share: options, the point-by-point loop, certification.

A scan method (``heuristic``, ``nlp``, ``qp``: :mod:`.heuristic`, :mod:`.nlp_ik`,
:mod:`.qp_ik`) provides a point solver; :func:`solve_points` is the point-by-point loop
(shared with the reach methods, :mod:`hrm_opt.methods.reach`), and :func:`run_scan`
solves every scan point from the previous configuration and certifies the whole scan with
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

__all__ = ["ScanOptions", "PointRun", "solve_points", "run_scan", "point_solver", "joint_motion"]


@dataclass(frozen=True)
class ScanOptions(IkOptions):
    """Options of the scan methods: those of :class:`hrm_opt.methods.scan.ik.IkOptions` and these.

    Attributes
    ----------
    tolerance : float
        Convergence threshold ``D`` of the heuristic [m]. Default 1e-5; range (0, 0.1] m.
    heuristic_iterations : int
        Iteration cap of the heuristic per scan point. Default 1000 (``blade_scan_surround``'s
        point 4 takes 589); range [1, 1000000].
    collision_check : bool
        Assess each heuristic update with the 3DSE (default True).
    """

    tolerance: float = option(1e-5, gt=0.0, le=0.1, unit="m")
    heuristic_iterations: int = option(1000, ge=1, le=1000000)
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


@dataclass
class PointRun:
    """What :func:`solve_points` did.

    Attributes
    ----------
    qs : (n, nq) array
        Solved configurations [rad]; NaN rows where a point was not solved.
    points : list of PointOutcome
        One per point, in order (status from the point solver; not certified yet).
    failed : list of (int, str, float)
        ``(index, message, tip error [m])`` of the points the solver did not solve.
    iterations : list of int
    times : list of float
        Per attempted point [s].
    stopped : int or None
        The point the loop stopped at (``stop_on_failure``).
    t0 : float
        ``time.perf_counter()`` at the start.
    """

    qs: np.ndarray
    points: list
    failed: list
    iterations: list
    times: list
    stopped: int | None
    t0: float


def solve_points(
    solver,
    targets,
    axes,
    start,
    *,
    chain: bool = True,
    skip=(),
    stop_on_failure: bool = False,
) -> PointRun:
    """Solve tip targets one after the other with a point solver (scan points, reach
    targets).

    Parameters
    ----------
    solver
        A point solver (:func:`point_solver`): ``solve(target, axis, q_prev) -> IkResult``.
    targets : (n, 3) array
        Tip targets [m].
    axes : (n, 3) array
        Unit axes (ignored by a solver without orientation).
    start : (nq,) array
        Configuration before the first point [rad].
    chain : bool
        Each point from the previous solved configuration (default), else every point
        from ``start``.
    skip : sequence of str
        Per point, a reason not to attempt it (``""``: attempt): such a point is
        ``INFEASIBLE`` with that reason as its message.
    stop_on_failure : bool
        Stop at the first point the solver does not solve; the rest are ``FAILED``,
        "not attempted".
    """
    n = len(targets)
    start = np.asarray(start, dtype=float)
    qs = np.full((n, len(start)), np.nan)
    q_prev = start
    failed, iters, times, points = [], [], [], []
    t0 = time.perf_counter()
    stopped = None
    for k in range(n):
        reason = skip[k] if k < len(skip) else ""
        if reason:
            points.append(PointOutcome(k, Status.INFEASIBLE, reason))
            continue
        try:
            r = solver.solve(targets[k], axes[k], q_prev if chain else start)
        except SolverError as exc:  # the point fails, the loop goes on (or stops)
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
            if stop_on_failure:
                stopped = k
                break
    for k in range(len(points), n):
        points.append(PointOutcome(k, Status.FAILED, f"not attempted: stopped at point {stopped}"))
    return PointRun(qs, points, failed, iters, times, stopped, t0)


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
    checks_before = getattr(solver, "check_time_s", None)
    run = solve_points(
        solver, path.positions, path.axes, task.initial, stop_on_failure=task.on_failure == "stop"
    )
    qs, points, failed, iters, times, stopped = (
        run.qs,
        run.points,
        run.failed,
        run.iterations,
        run.times,
        run.stopped,
    )
    t0 = run.t0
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
    if checks_before is not None:  # the heuristic's 3DSE checks, a part of solve_s
        result.timings["collision_checks_s"] = solver.check_time_s - checks_before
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
