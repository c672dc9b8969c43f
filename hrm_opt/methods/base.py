"""What every traverse method shares: options parsing, the plan, certification.

A traverse method turns a :class:`~hrm_opt.problem.problem.Problem` into a :class:`PathPlan`
(node path or a failure with its reason); :func:`finish_traverse` replays the plan
through the independent certifier and builds the :class:`~hrm_opt.result.Result`, so
``success`` always means "the certifier passed".
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from hrm_opt.certify.certifier import Certificate, certify_trajectory
from hrm_opt.exceptions import BadInputError, TimeLimitReached
from hrm_opt.geometry.tracking import NodePath, SlidingWindow
from hrm_opt.methods.deadline import current_deadline
from hrm_opt.result import Result, Status

__all__ = ["PathPlan", "finish_traverse", "replay_path", "certify_path"]

log = logging.getLogger(__name__)


@dataclass
class PathPlan:
    """A method's node path before certification, or why there is none.

    Attributes
    ----------
    path : NodePath or None
    status : Status
        ``SUCCESS`` when a path was produced (the certifier decides the rest),
        otherwise ``INFEASIBLE`` / ``FAILED`` / ``ERROR``.
    message : str
    solve_time_s : float
        Method time excluding reference planning [s].
    reference : (m, 3) array or None
        The reference curve used [m].
    timings, stats, metrics : dict
    """

    path: NodePath | None
    status: Status = Status.SUCCESS
    message: str = ""
    solve_time_s: float = 0.0
    reference: np.ndarray | None = None
    timings: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)


def replay_path(problem, path: NodePath, step: float | None = None):
    """The follow-the-leader motion of a node path, sampled densely.

    Parameters
    ----------
    problem : Problem
    path : NodePath
    step : float, optional
        Largest base-travel step between samples [m] (default ``L_D / 50``).

    Returns
    -------
    d : (M,) array
        Base travels of the samples [m].
    qs : (M, nq) array
        Configurations [rad, m].
    polyline : (n, 3) array
        The polyline the links follow: the straight arm behind ``T_0``, then the nodes.

    Raises
    ------
    BadInputError
        The path cannot be tracked (its start leaves the base's line of travel).
    """
    window = SlidingWindow(problem.robot, path)
    window.check_base_line()
    d = window.samples(step)
    qs = window.configurations(d)
    poly = np.vstack([problem.robot.nodes(window.q0)[:-1], path.nodes])
    return d, qs, poly


def certify_path(
    problem, path: NodePath, margin: float = 0.0, step: float | None = None
) -> tuple[Certificate, np.ndarray, np.ndarray]:
    """Replay a node path (:func:`replay_path`) and certify the motion.

    Returns
    -------
    certificate : Certificate
    d : (M,) array
        Base travels of the samples [m].
    qs : (M, nq) array
        The replayed configurations.
    """
    d, qs, poly = replay_path(problem, path, step)
    return certify_trajectory(problem, d, qs, nodes_poly=poly, margin=margin), d, qs


def finish_traverse(problem, method: str, plan: PathPlan, seed: int = 0) -> Result:
    """Certify a plan and build the result (the only place ``success`` is decided).

    Inside a time budget (:mod:`hrm_opt.methods.deadline`) a run already over its limit
    is not certified, and one that goes over it while certifying ends ``FAILED`` as well;
    the path (and the certificate, if made) stay in the result."""
    result = Result(
        problem=problem.name,
        method=method,
        status=plan.status,
        message=plan.message,
        solve_time_s=plan.solve_time_s,
        timings=dict(plan.timings),
        stats=dict(plan.stats),
        metrics=dict(plan.metrics),
        seed=seed,
        reference=plan.reference,
    )
    result.timings.setdefault("solve_s", plan.solve_time_s)
    if plan.path is None:
        return result
    path = plan.path
    result.nodes = path.nodes
    result.goal_fraction = path.goal_fraction
    result.path_length_m = path.length
    deadline = current_deadline()
    if deadline.expired:
        return _over_time(result, deadline, "finishing the plan, before certification")
    t0 = time.perf_counter()
    try:
        cert, d, qs = certify_path(problem, path)
    except BadInputError as exc:
        result.status = Status.INFEASIBLE
        result.message = f"{plan.message}; cannot be tracked: {exc.reason}".lstrip("; ")
        result.timings["certify_s"] = time.perf_counter() - t0
        return result
    result.timings["certify_s"] = time.perf_counter() - t0
    result.d, result.q = d, qs
    result.certificate = cert.to_dict()
    result.min_clearance_m = cert.min_clearance_m
    result.max_bend_deg = cert.max_bend_deg
    if cert.passed:
        result.status = Status.SUCCESS
        result.message = plan.message or "certified"
    else:
        result.status = cert.status
        note = "; ".join(cert.failures)
        result.message = f"{plan.message}; certifier: {note}" if plan.message else note
    if deadline.expired:
        return _over_time(result, deadline, "certifying the path")
    return result


def _over_time(result: Result, deadline, phase: str) -> Result:
    """``result`` as ``FAILED`` because the time limit was reached in ``phase``."""
    exc = TimeLimitReached(phase, deadline.limit_s, deadline.elapsed())
    result.status = Status.FAILED
    result.message = f"{exc}; {result.message}" if result.message else str(exc)
    result.stats.update(time_limit_s=exc.limit_s, time_limit_phase=exc.phase)
    return result
