"""A traverse method that always raises: an internal error on purpose.

For the tests of how an internal error surfaces: :func:`hrm_opt.solve` returns it as
``Status.ERROR`` with the traceback in ``stats["traceback"]``, or re-raises it when
``HRM_OPT_DEBUG=1``; the command line shows the traceback only then; a batch stores an
``error`` row either way. Name this module in ``HRM_OPT_METHODS=tests.plugins.crash_method``
(with the repository root on ``PYTHONPATH``) for the command line and batch workers.
"""

from __future__ import annotations

from dataclasses import dataclass

from hrm_opt.methods.registry import register_method

__all__ = ["CRASH", "CrashOptions", "solve_crash", "MESSAGE"]

#: what the crash says
MESSAGE = "deliberate crash in solve_crash"


@dataclass(frozen=True)
class CrashOptions:
    """No options."""


def solve_crash(problem, options=None, seed: int = 0):
    """Raise :class:`RuntimeError` (:data:`MESSAGE`)."""
    raise RuntimeError(MESSAGE)


CRASH = register_method(
    "crash",
    "traverse",
    CrashOptions,
    solve_crash,
    color="#123456",
    summary="test plugin: always raises an internal error",
)
