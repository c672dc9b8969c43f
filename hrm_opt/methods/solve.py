""":func:`solve`: one problem, one method, a certified :class:`~hrm_opt.result.Result`."""

from __future__ import annotations

import logging
import os
import time
import traceback

from hrm_opt.exceptions import BadInputError, TimeLimitReached
from hrm_opt.methods.base import finish_traverse
from hrm_opt.methods.deadline import call_time_limit, time_budget
from hrm_opt.methods.preflight import preflight
from hrm_opt.result import Result, Status

__all__ = ["solve", "DEBUG_ENV", "debugging"]

log = logging.getLogger(__name__)

#: Environment variable: when set to ``1``, :func:`solve` re-raises an internal error
#: instead of returning it as a ``Status.ERROR`` result (the test suite sets it).
DEBUG_ENV = "HRM_OPT_DEBUG"


def debugging() -> bool:
    """True when ``HRM_OPT_DEBUG`` is set to anything but ``""`` or ``"0"``."""
    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def solve(problem, method: str, *, seed: int | None = None, options: dict | None = None) -> Result:
    """Solve a problem with a registered method and certify the result.

    Parameters
    ----------
    problem : Problem
    method : str
        A name of :func:`hrm_opt.methods.registry.available_methods` for the problem's
        task kind.
    seed : int, optional
        Random seed (default: the problem's reference seed, else 0).
    options : dict, optional
        Method options; default the problem's ``[methods.<method>]`` table.

    Returns
    -------
    Result
        ``status == SUCCESS`` only when the independent certifier passed the motion.
        Never raises for solver trouble: failures are statuses with a message. A run
        over the time limit its options set on the whole call (``nlp`` and ``sqp``:
        ``time_limit``, :mod:`hrm_opt.methods.deadline`) is ``FAILED``, the message
        naming the phase (``stats["time_limit_phase"]``). An internal error (a bug, a
        native failure) is ``ERROR`` with ``internal error: <exception>`` as the message
        and the formatted traceback in ``stats["traceback"]``.

    Raises
    ------
    BadInputError
        Unknown method name, invalid options or seed, a start in collision (user
        mistakes, :func:`hrm_opt.methods.preflight.preflight`), before any work.
    Exception
        An internal error is re-raised, not returned, when the environment variable
        ``HRM_OPT_DEBUG=1`` is set (for debugging and for the test suite).
    """
    kind = problem.task.kind
    entry, opts, seed = preflight(problem, method, seed, options)
    t0 = time.perf_counter()
    with time_budget(call_time_limit(opts)):
        try:
            out = entry.solve(problem, opts, seed)
            if kind == "traverse":
                out = finish_traverse(problem, method, out, seed)
            return _complete_timings(out, time.perf_counter() - t0)
        except BadInputError as exc:  # a check inside the method: name the problem's file
            if exc.source is None:
                raise BadInputError(exc.reason, source=problem.source, field=exc.field) from None
            raise
        except TimeLimitReached as exc:  # a phase the method did not report itself
            t = time.perf_counter() - t0
            stats = {"time_limit_s": exc.limit_s, "time_limit_phase": exc.phase}
            return _complete_timings(
                Result(problem.name, method, Status.FAILED, str(exc), solve_time_s=t,
                       stats=stats, seed=seed),
                t,
            )  # fmt: skip
        except Exception as exc:  # a bug or a native failure: a result, not a crash
            if debugging():
                raise
            log.exception("method %s failed on %s", method, problem.name)
            what = traceback.format_exception_only(type(exc), exc)[-1].strip()
            t = time.perf_counter() - t0
            stats = {"traceback": "".join(traceback.format_exception(exc))}
            return _complete_timings(
                Result(problem.name, method, Status.ERROR, f"internal error: {what}",
                       solve_time_s=t, stats=stats, seed=seed),
                t,
            )  # fmt: skip


def _complete_timings(result: Result, total: float) -> Result:
    """Every result carries ``build_s``, ``solve_s``, ``certify_s`` (0 when a phase did not
    run) and ``total_s``, the wall time of the whole call [s]; the phases it lists apart
    (reference planning, warm start, ...) are parts of the total."""
    t = result.timings
    t.setdefault("build_s", 0.0)
    t.setdefault("solve_s", result.solve_time_s)
    t.setdefault("certify_s", 0.0)
    t["total_s"] = total
    return result
