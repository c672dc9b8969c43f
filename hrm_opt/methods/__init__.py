"""Planning methods behind one interface, and :func:`solve`.

Every method takes the same :class:`~hrm_opt.problem.problem.Problem` and returns the same
:class:`~hrm_opt.result.Result`, certified by the independent certifier. A new method
is one module plus one entry in :data:`TRAVERSE_METHODS`.
"""

from __future__ import annotations

import logging
import time
import traceback

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.base import PathPlan, finish_traverse, parse_options
from hrm_opt.result import Result, Status

__all__ = ["solve", "TRAVERSE_METHODS", "available_methods", "PathPlan", "parse_options"]

log = logging.getLogger(__name__)


def _inflation(problem, options, seed):
    from hrm_opt.methods.traverse.inflation import solve_inflation

    return solve_inflation(problem, options, seed)


def _geometric(problem, options, seed):
    from hrm_opt.methods.traverse.geometric import solve_geometric

    return solve_geometric(problem, options, seed)


def _nlp(problem, options, seed):
    from hrm_opt.methods.traverse.nlp import solve_nlp

    return solve_nlp(problem, options, seed)


def _pipeline(problem, options, seed):
    from hrm_opt.methods.traverse.pipeline import solve_pipeline

    return solve_pipeline(problem, options, seed)


def _sqp(problem, options, seed):
    from hrm_opt.methods.traverse.sqp import solve_sqp

    return solve_sqp(problem, options, seed)


#: name -> callable(problem, options mapping, seed) -> PathPlan
TRAVERSE_METHODS = {
    "inflation": _inflation,
    "geometric": _geometric,
    "pipeline": _pipeline,
    "nlp": _nlp,
    "sqp": _sqp,
}


def available_methods(kind: str = "traverse") -> list[str]:
    """Names of the methods for a task kind (``"traverse"``, ``"scan"`` or ``"all"``)."""
    from hrm_opt.methods.scan.runner import SCAN_METHODS

    if kind == "scan":
        return sorted(SCAN_METHODS)
    if kind == "all":
        return sorted(set(TRAVERSE_METHODS) | set(SCAN_METHODS))
    return sorted(TRAVERSE_METHODS)


def solve(problem, method: str, *, seed: int | None = None, options: dict | None = None) -> Result:
    """Solve a problem with a method and certify the result.

    Parameters
    ----------
    problem : Problem
    method : str
        One of :func:`available_methods`.
    seed : int, optional
        Random seed (default: the problem's reference seed, else 0).
    options : dict, optional
        Method options; default the problem's ``[methods.<method>]`` table.

    Returns
    -------
    Result
        Never raises for solver trouble: failures are statuses with a message.

    Raises
    ------
    BadInputError
        Unknown method name or invalid options (user mistakes).
    """
    kind = problem.task.kind
    valid = available_methods(kind)
    if method not in valid:
        raise BadInputError(
            f"unknown method {method!r} for a {kind} problem; valid: {', '.join(valid)}",
            field="method",
        )
    if seed is None:
        ref = getattr(problem.task, "reference", None)
        seed = int(getattr(ref, "seed", 0) or 0)
    opts = problem.method_options(method) if options is None else options
    t0 = time.perf_counter()
    try:
        if kind == "scan":
            from hrm_opt.methods.scan.runner import solve_scan

            return solve_scan(problem, method, opts, seed)
        plan = TRAVERSE_METHODS[method](problem, opts, seed)
        return finish_traverse(problem, method, plan, seed)
    except BadInputError:
        raise
    except Exception as exc:  # a bug or a native failure: a result, not a crash
        log.exception("method %s failed on %s", method, problem.name)
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return Result(
            problem=problem.name,
            method=method,
            status=Status.ERROR,
            message=f"internal error: {tb}",
            solve_time_s=time.perf_counter() - t0,
            seed=seed,
        )
