"""Exception hierarchy of hrm_opt.

Every error the toolbox raises on purpose derives from :class:`HrmOptError`, so a
user catches one family. Messages say what is wrong and how to fix it: the file,
the field, the valid choices.
"""

from __future__ import annotations


class HrmOptError(Exception):
    """Root of all hrm_opt errors."""


class BadInputError(HrmOptError, ValueError):
    """User input (file, field, argument) is malformed or out of range.

    Parameters
    ----------
    message : str
        What is wrong, in one line (line breaks, e.g. of a native library's report, are
        joined into one).
    source : str, optional
        The file (or other origin) the input came from.
    field : str, optional
        The dotted name of the offending field.
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        if "\n" in str(message) or "\r" in str(message):
            message = " ".join(part.strip() for part in str(message).splitlines() if part.strip())
        self.source = source
        self.field = field
        self.reason = message
        parts = []
        if source:
            parts.append(str(source))
        if field:
            parts.append(f"field '{field}'")
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class UnsupportedModelError(BadInputError):
    """A robot model (URDF) is not a chain of universal joints hrm_opt can handle."""


class SolverError(HrmOptError, RuntimeError):
    """A numerical solver failed in a way that cannot be reported as a result."""


class TimeLimitReached(HrmOptError):
    """A run used up its time limit (raised between phases and inside solver callbacks by
    :meth:`hrm_opt.methods.deadline.Deadline.check`; :func:`hrm_opt.solve` turns it into
    a ``failed`` result).

    Parameters
    ----------
    phase : str
        What the run was doing when the limit was found reached, as a verb phrase
        (``"building the path problem's rows functions"``).
    limit_s : float
        The time limit [s].
    elapsed_s : float
        Time since the run started [s].
    """

    def __init__(self, phase: str, limit_s: float, elapsed_s: float):
        self.phase = phase
        self.limit_s = float(limit_s)
        self.elapsed_s = float(elapsed_s)
        super().__init__(
            f"time limit of {self.limit_s:g} s reached while {phase} (after {self.elapsed_s:.3g} s)"
        )
