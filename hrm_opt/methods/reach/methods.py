"""The reach methods ``nlp``, ``qp`` and ``heuristic``: the scan point solvers on a
reach task (the robot's own bend limits, the targets' axes if any, the task's margin).

``nlp`` is :class:`~hrm_opt.methods.scan.nlp_ik.NlpIk` (IPOPT), ``qp``
:class:`~hrm_opt.methods.scan.qp_ik.QpIk` (differential IK through qpsolvers) and
``heuristic`` :class:`~hrm_opt.methods.scan.heuristic.HeuristicScan` (the paper's
serpentine IK, fixed base only); :func:`hrm_opt.methods.reach.runner.run_reach` runs
and certifies them.
"""

from __future__ import annotations

import dataclasses

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.reach.runner import ReachOptions, pin_platform, run_reach, solver_task
from hrm_opt.methods.registry import register_method

__all__ = ["solve_nlp_reach", "solve_qp_reach", "solve_heuristic_reach"]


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
    return HeuristicScan(problem, opts, limits=task["limits"], orientation=task["orientation"])


def solve_nlp_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with IPOPT, certified (see :func:`run_reach`)."""
    return run_reach(problem, "nlp", _nlp, options, seed)


def solve_qp_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with the differential IK, certified (see :func:`run_reach`)."""
    return run_reach(problem, "qp", _qp, options, seed)


def solve_heuristic_reach(problem, options: ReachOptions, seed: int = 0):
    """Every target with the serpentine IK, certified (see :func:`run_reach`)."""
    return run_reach(problem, "heuristic", _heuristic, options, seed)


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
    color="#ff7f0e",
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
