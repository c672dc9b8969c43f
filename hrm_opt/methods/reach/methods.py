"""The reach methods ``nlp``, ``qp``, ``heuristic`` and ``auto``: the scan point solvers
on a reach task (the robot's own bend limits, the targets' axes if any, the task's
margin).

``nlp`` is :class:`~hrm_opt.methods.scan.nlp_ik.NlpIk` (IPOPT), ``qp``
:class:`~hrm_opt.methods.scan.qp_ik.QpIk` (differential IK through qpsolvers) and
``heuristic`` :class:`~hrm_opt.methods.scan.heuristic.HeuristicScan` (the paper's
serpentine IK, fixed base only); ``auto`` tries ``qp`` (the fastest where it converges)
warm-started from the collision-free seed nearest each target (``seed_first``; from the
previous solution in sequence), then from the start, and, on a target it misses,
``nlp`` from the start (:class:`FirstSuccess`).
:func:`hrm_opt.methods.reach.runner.run_reach` runs and certifies them.
"""

from __future__ import annotations

import dataclasses
import time

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.reach.runner import ReachOptions, pin_platform, run_reach, solver_task
from hrm_opt.methods.registry import register_method

__all__ = [
    "FirstSuccess",
    "solve_nlp_reach",
    "solve_qp_reach",
    "solve_heuristic_reach",
    "solve_auto_reach",
]


def _nlp(problem, options: ReachOptions):
    from hrm_opt.methods.scan.nlp_ik import NlpIk

    solver = NlpIk(problem, options.reach_ik_options(problem.task), **solver_task(problem))
    pin_platform(solver, problem)
    return solver


def _qp(problem, options: ReachOptions):
    from hrm_opt.methods.scan.qp_ik import QpIk

    solver = QpIk(problem, options.reach_ik_options(problem.task), **solver_task(problem))
    pin_platform(solver, problem)
    return solver


def _heuristic(problem, options: ReachOptions):
    from hrm_opt.methods.scan.heuristic import HeuristicScan

    if problem.robot.has_platform:
        raise BadInputError("the reach heuristic needs a fixed-base model (e.g. hrm16.urdf)",
                            field="robot")  # fmt: skip
    task = solver_task(problem)
    opts = dataclasses.replace(options, margin=options.reach_ik_options(problem.task).margin)
    return HeuristicScan(problem, opts, limits=task["limits"], orientation=task["orientation"],
                         restarts=options.restarts)  # fmt: skip


class FirstSuccess:
    """A point solver that tries several in turn from the same start and returns the
    first success (else the last outcome); iterations and time are those of all tries.

    Parameters
    ----------
    solvers : sequence of (str, point solver)
        Names (for the message) and solvers, in the order tried.
    """

    def __init__(self, solvers):
        self.solvers = list(solvers)
        self.build_time_s = sum(s.build_time_s for _, s in self.solvers)

    def solve(self, target, axis, q_prev):
        t0 = time.perf_counter()
        iterations, notes, r = 0, [], None
        for name, solver in self.solvers:
            r = solver.solve(target, axis, q_prev)
            iterations += r.iterations
            if r.success:
                break
            notes.append(f"{name} missed ({r.message})")
        r.message = "; ".join([*notes, r.message]) if notes else r.message
        r.iterations = iterations
        r.time_s = time.perf_counter() - t0
        return r


def _auto(problem, options: ReachOptions):
    # a warm start from the nearest collision-free seed, unless in sequence (where each
    # target starts from the previous solution)
    warm = dataclasses.replace(options, seed_first=not problem.task.sequence)
    return FirstSuccess([("qp", _qp(problem, warm)), ("nlp", _nlp(problem, options))])


def solve_nlp_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with IPOPT, certified (see :func:`run_reach`)."""
    return run_reach(problem, "nlp", _nlp, options, seed)


def solve_qp_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with the differential IK, certified (see :func:`run_reach`)."""
    return run_reach(problem, "qp", _qp, options, seed)


def solve_heuristic_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with the serpentine IK, certified (see :func:`run_reach`)."""
    return run_reach(problem, "heuristic", _heuristic, options, seed)


def solve_auto_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with ``qp``, then ``nlp`` where it missed, certified (see
    :func:`run_reach`)."""
    return run_reach(problem, "auto", _auto, options, seed)


register_method(
    "nlp",
    "reach",
    ReachOptions,
    solve_nlp_reach,
    color="#2ca02c",
    summary="collision-free IK per target: least joint change, IPOPT through CasADi",
    needs_free_start=False,
)
register_method(
    "qp",
    "reach",
    ReachOptions,
    solve_qp_reach,
    color="#e377c2",
    summary="collision-free differential IK per target, QPs through qpsolvers",
    needs_free_start=False,
)
register_method(
    "heuristic",
    "reach",
    ReachOptions,
    solve_heuristic_reach,
    color="#1f77b4",
    summary="the paper's serpentine IK per target (fixed base)",
    needs_free_start=False,
)
register_method(
    "auto",
    "reach",
    ReachOptions,
    solve_auto_reach,
    color="#8c564b",
    summary="qp per target, then nlp where it misses",
    needs_free_start=False,
)
