"""What the reach methods share: options, the per-target run, certification.

:func:`run_reach` solves every target of a ``kind = "reach"`` problem with a point
solver - each from the task's ``start`` or, with ``sequence = true``, from the previous
solution (the least weighted joint change) - after the targets that no method can reach
(:attr:`hrm_opt.problem.problem.ReachTask.infeasible`) are set aside as ``INFEASIBLE``.
The independent certifier then checks every configuration against the task's margin
and tolerances (and, in sequence, the straight joint moves between them); a target is
a success only when the certifier confirms it, and the result only when every target
is.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.scan.ik import IkOptions
from hrm_opt.methods.scan.runner import ScanOptions, point_solver, solve_points
from hrm_opt.ranges import option
from hrm_opt.result import Result, Status

__all__ = ["ReachOptions", "run_reach", "solver_task"]


@dataclass(frozen=True)
class ReachOptions(ScanOptions):
    """Options of the reach methods: those of :class:`~hrm_opt.methods.scan.runner.ScanOptions`
    and ``pad``. The clearance the solvers impose is the task's ``margin`` plus ``pad``
    (the ``margin`` option is replaced by it).

    Attributes
    ----------
    pad : float
        Clearance the solvers ask for beyond the task's margin [m]. The clearance rows
        keep their margin between their sample points already (the IK's ``gap`` term),
        so none is needed for the certifier's check; a pad trades reachability in tight
        gaps for slack. Default 0; range [0, 0.05] m.
    """

    pad: float = option(0.0, ge=0.0, le=0.05, unit="m")

    def reach_ik_options(self, task) -> IkOptions:
        """The :class:`IkOptions` of a solver for ``task``: the margin from the task."""
        return dataclasses.replace(self.ik_options(), margin=float(task.margin) + self.pad)


def solver_task(problem) -> dict:
    """The task keywords of the point solvers for a reach problem: the robot's own bend
    limits, the orientation from the targets, no confined region."""
    robot = problem.robot
    return {
        "limits": np.asarray(robot.max_bend, dtype=float),
        "orientation": problem.task.orientation,
        "confined_joints": 0,
    }


def seeds_time(solver) -> float:
    """Time the point solver (or those it combines) spent drawing restart seeds [s]."""
    if hasattr(solver, "solvers"):
        return sum(seeds_time(s) for _, s in solver.solvers)
    return float(getattr(solver, "seeds_time_s", 0.0))


def pin_platform(solver, problem) -> None:
    """Keep a platform at the start: its coordinates' bounds ``lb = ub = start``."""
    robot = problem.robot
    if not robot.has_platform:
        return
    start = np.asarray(problem.task.start, dtype=float)
    for jid in robot.platform_joint_ids:
        j = robot.model.joints[jid]
        idx = slice(j.idx_q, j.idx_q + j.nq)
        solver.lb[idx] = start[idx]
        solver.ub[idx] = start[idx]


def run_reach(problem, method: str, make, options: ReachOptions, seed: int = 0) -> Result:
    """Solve and certify every target of a reach problem.

    Parameters
    ----------
    problem : Problem
        A ``kind = "reach"`` problem.
    method : str
        The method's name (for the result and the solver cache).
    make : callable
        ``make(problem, options)`` -> point solver (``solve(target, axis, q_prev) ->
        IkResult``, ``build_time_s``).
    options : ReachOptions
    seed : int

    Returns
    -------
    Result
        ``q``: one configuration per target (NaN rows for the targets not solved);
        ``points``: one :class:`~hrm_opt.result.PointOutcome` per target with the
        certifier's tip and axis errors, clearance and closest pair. ``SUCCESS`` only
        when every target is certified.
    """
    from hrm_opt.certify.certifier import certify_reach

    task = problem.task
    n = len(task.targets)
    try:
        solver, built = point_solver(problem, method, make, options)
    except BadInputError as exc:  # e.g. a QP backend that is not installed
        raise BadInputError(exc.reason, field=f"methods.{method}.{exc.field}") from None
    if task.axes is not None:
        axes = np.asarray(task.axes, dtype=float)
    else:  # not used by the solvers without orientation; a unit vector all the same
        axes = np.tile([1.0, 0.0, 0.0], (n, 1))
    seeds_before = seeds_time(solver)
    run = solve_points(
        solver, task.targets, axes, task.start, chain=task.sequence, skip=task.infeasible
    )
    seeds_s = seeds_time(solver) - seeds_before  # drawn in this run (once per solver)
    solve_time = time.perf_counter() - run.t0 - seeds_s
    qs, points = run.qs, run.points
    t1 = time.perf_counter()
    cert = certify_reach(problem, qs)
    certify_s = time.perf_counter() - t1
    ex = cert.extra
    for p in points:
        k = p.index
        p.position_error_m = float(ex["position_error_m"][k])
        p.axis_error_deg = float(ex["axis_error_deg"][k])
        p.clearance_m = float(ex["clearance_m"][k])
        p.clearance_link = ex["clearance_link"][k]
        p.clearance_obstacle = ex["clearance_obstacle"][k]
        if p.success and not ex["passed"][k]:
            why = ex["failure"][k]
            p.status = Status.COLLISION if "clearance" in why else Status.FAILED
            p.message = f"certifier: {why}"
    reached = sum(p.success for p in points)
    margin_mm = task.margin * 1000
    head = f"reached {reached} / {n} targets (margin {margin_mm:.1f} mm kept)"
    bad = [p for p in points if not p.success]
    if not bad:
        status = Status.SUCCESS
        message = f"{head}, certified"
    else:
        if any(p.status == Status.COLLISION for p in bad):
            status = Status.COLLISION
        elif all(p.status == Status.INFEASIBLE for p in bad):
            status = Status.INFEASIBLE
        else:
            status = Status.FAILED
        message = (
            f"{head}; first miss: target {bad[0].index}, {bad[0].status.value}: {bad[0].message}"
        )
    times = run.times
    chain = [q for q in qs if np.all(np.isfinite(q))]
    motion = (
        float(np.linalg.norm(np.diff(np.array(chain), axis=0), axis=1).sum())
        if len(chain) > 1
        else 0.0
    )
    result = Result(
        problem=problem.name,
        method=method,
        status=status,
        message=message,
        solve_time_s=solve_time,
        seed=seed,
        timings={
            "solve_s": solve_time,
            "build_s": solver.build_time_s if built else 0.0,
            "seeds_s": seeds_s,
            "certify_s": certify_s,
            "per_point_median_s": float(np.median(times)) if times else math.nan,
        },
        stats={
            "targets": n,
            "reached_targets": reached,
            "infeasible_targets": [p.index for p in points if p.status == Status.INFEASIBLE],
            "failed_targets": [p.index for p in bad],
            "iterations_median": float(np.median(run.iterations)) if run.iterations else 0.0,
            "iterations_max": int(max(run.iterations)) if run.iterations else 0,
            "solver_margin_m": float(task.margin) + options.pad,
        },
    )
    result.q = qs
    result.points = points
    result.d = np.arange(n, dtype=float)
    result.nodes = np.asarray(task.targets, dtype=float)
    result.metrics = {"joint_motion_rad": motion, "margin_m": float(task.margin)}
    result.certificate = cert.to_dict()
    result.min_clearance_m = cert.min_clearance_m
    result.max_bend_deg = cert.max_bend_deg
    return result
