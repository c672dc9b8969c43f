"""The time limit of one :func:`~hrm_opt.methods.solve.solve` call, checked in every phase.

A method whose options say that their ``time_limit`` bounds the whole call (the class
attribute ``time_limit_covers_call``; the path optimisers ``nlp`` and ``sqp``) runs
inside :func:`time_budget`, opened by :func:`~hrm_opt.methods.solve.solve` before the
method starts. The budget covers everything until the result is returned: the warm start
(reference planning, Algorithm 1), loading or building the functions, the solve and the
certification. Each phase that can take long asks the active :class:`Deadline`:

* reference planning: OMPL gets at most the remaining time, checked between attempts;
* Algorithm 1 (a warm start): checked at every node update;
* the functions of the path problem: checked around each bundle that is loaded or built
  (a build in progress is not interrupted; it is cached, so the time is not lost);
* IPOPT: checked in its intermediate callback at every iteration;
* the SQP: checked at every step;
* certification: checked before and after.

:meth:`Deadline.check` raises :class:`~hrm_opt.exceptions.TimeLimitReached` naming the
phase, and the run ends as a ``failed`` result with that message (``time limit of 10 s
reached while building the path problem's rows functions (after 12.3 s)``).

The active deadline lives in a :class:`contextvars.ContextVar`, so nested calls (the
geometric warm start inside ``nlp``) see the caller's budget without passing it through
every signature, and threads do not share it. Outside a budget every check passes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from hrm_opt.exceptions import TimeLimitReached

__all__ = ["Deadline", "current_deadline", "time_budget", "call_time_limit"]


class Deadline:
    """A wall-clock budget that started at a known moment.

    Parameters
    ----------
    limit_s : float or None
        The budget [s]; None: no limit (every check passes).
    start : float, optional
        ``time.perf_counter()`` of the start [s]; default now.
    """

    def __init__(self, limit_s: float | None = None, start: float | None = None):
        self.limit_s = None if limit_s is None else float(limit_s)
        self.start = time.perf_counter() if start is None else float(start)

    def elapsed(self) -> float:
        """Seconds since the start [s]."""
        return time.perf_counter() - self.start

    def remaining(self) -> float:
        """Seconds left [s] (negative once over; ``inf`` without a limit)."""
        if self.limit_s is None:
            return math.inf
        return self.limit_s - self.elapsed()

    @property
    def expired(self) -> bool:
        return self.remaining() <= 0.0

    def check(self, phase: str) -> None:
        """Raise :class:`~hrm_opt.exceptions.TimeLimitReached` naming ``phase`` (a verb
        phrase, "solving with IPOPT") if the budget is used up."""
        if self.limit_s is not None and self.expired:
            raise TimeLimitReached(phase, self.limit_s, self.elapsed())

    def cap(self, seconds: float) -> float:
        """``seconds`` [s], but no more than the time left (and not below zero)."""
        return max(0.0, min(float(seconds), self.remaining()))

    @contextmanager
    def phase(self, phase: str) -> Iterator[None]:
        """Check the budget when a phase starts and when it ends (not when it raises)."""
        self.check(phase)
        yield
        self.check(phase)

    def __repr__(self) -> str:
        return f"Deadline(limit_s={self.limit_s}, elapsed={self.elapsed():.3f})"


_UNLIMITED = Deadline(None, start=0.0)
_ACTIVE: ContextVar[Deadline | None] = ContextVar("hrm_opt_deadline", default=None)


def current_deadline() -> Deadline:
    """The active budget, or one without a limit."""
    return _ACTIVE.get() or _UNLIMITED


@contextmanager
def time_budget(limit_s: float | Deadline | None) -> Iterator[Deadline]:
    """Make a budget of ``limit_s`` [s] from now (or a given :class:`Deadline`) active
    for the block.

    Inside another budget the one that ends first stays active, so a method that opens
    its own budget (called directly, not through ``solve``) keeps the caller's tighter one.
    ``None`` opens no budget of its own.
    """
    outer = _ACTIVE.get()
    deadline = limit_s if isinstance(limit_s, Deadline) else Deadline(limit_s)
    if outer is not None and outer.remaining() <= deadline.remaining():
        deadline = outer
    token = _ACTIVE.set(deadline)
    try:
        yield deadline
    finally:
        _ACTIVE.reset(token)


def call_time_limit(options) -> float | None:
    """The limit [s] an options instance sets on the whole call: its ``time_limit`` when
    its class says ``time_limit_covers_call = True``, else None."""
    if getattr(type(options), "time_limit_covers_call", False):
        value = getattr(options, "time_limit", None)
        return None if value is None else float(value)
    return None
