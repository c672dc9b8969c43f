"""Documented value ranges of options dataclasses, checked by one function.

An options field declares its range where it is defined, in the dataclass field's
metadata, with :func:`option`::

    @dataclass(frozen=True)
    class MyOptions:
        time_limit: float = option(30.0, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
        attempts: int = option(5, ge=1, le=1000)
        planner: str = option("rrtconnect", choices=PLANNERS)

        def __post_init__(self) -> None:
            check_ranges(self)

:func:`check_ranges` checks every declared field of an instance: its type (an ``int``
field takes integers, a ``float`` field finite real numbers, a ``bool`` field ``True``
or ``False``, a ``str`` field one of its choices), then its bounds. Calling it from
``__post_init__`` checks options built in Python as well as those read from a problem
file's ``[methods.<name>]`` table or from ``hrm-opt batch --param``
(:func:`hrm_opt.methods.options.parse_options`), so the three share one check. Its
message is one line naming the field and the range, e.g. ``field 'time_limit': must be
in (0, 86400] s, got -5``; callers that know the table and the file add them.

The docstring of every declared field states the same range; :meth:`Range.describe`
gives the wording (``range (0, 86400] s``), and a test checks that the docstrings say it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = [
    "Range",
    "option",
    "range_of",
    "check_ranges",
    "check_value",
    "MAX_TIME_LIMIT",
    "MAX_MARGIN",
    "SEED_MAX",
]

#: Largest time limit any option accepts [s] (one day): a limit is a bound on a run, and a
#: run unattended for longer is a mistake rather than a plan.
MAX_TIME_LIMIT = 86400.0

#: Largest clearance margin any option accepts [m]: a margin is a gap kept between the
#: arm (50 mm link radius for the shipped models) and the obstacles of a confined space.
MAX_MARGIN = 1.0

#: Largest seed [-]: seeds are 32-bit unsigned integers (OMPL's generator takes no more).
SEED_MAX = 2**32 - 1

_KEY = "hrm_opt.range"


def _num(x: float) -> str:
    """A bound as written in a message: ``0``, ``0.5``, ``1e+06``, ``4294967295``."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """The values an option takes.

    Attributes
    ----------
    kind : type
        ``bool``, ``int``, ``float`` or ``str``.
    gt, ge, lt, le : float or None
        Open (``gt``, ``lt``) and closed (``ge``, ``le``) bounds; None: unbounded.
    unit : str
        Unit of the bounds in messages (``"s"``, ``"m"``); ``""`` for none.
    choices : tuple of str or None
        The valid strings of a ``str`` option.
    optional : bool
        ``None`` is valid (it stands for a default computed elsewhere).
    off : float or None
        A value outside the bounds that is also valid (e.g. ``0`` switching a step off).
    odd : bool
        An integer option must be odd.
    """

    kind: type
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    unit: str = ""
    choices: tuple[str, ...] | None = None
    optional: bool = False
    off: float | None = None
    odd: bool = False

    def bounds_text(self) -> str:
        """The bounds: ``"(0, 86400] s"``, ``">= 1"``, ``"any"``."""
        lo = self.gt if self.gt is not None else self.ge
        hi = self.lt if self.lt is not None else self.le
        unit = f" {self.unit}" if self.unit else ""
        if lo is not None and hi is not None:
            a = "(" if self.gt is not None else "["
            b = ")" if self.lt is not None else "]"
            text = f"in {a}{_num(lo)}, {_num(hi)}{b}{unit}"
        elif lo is not None:
            text = f"{'>' if self.gt is not None else '>='} {_num(lo)}{unit}"
        elif hi is not None:
            text = f"{'<' if self.lt is not None else '<='} {_num(hi)}{unit}"
        else:
            text = "any"
        if self.odd:
            text = f"odd, {text}"
        return text

    def describe(self) -> str:
        """The wording the field's docstring uses: ``"range (0, 86400] s"``,
        ``"range 0 (off) or in [0.002, 1] m"``, ``"one of: exact, limited-memory"``."""
        if self.kind is str and self.choices:
            return f"one of: {', '.join(self.choices)}"
        if self.kind is bool:
            return "true or false"
        text = f"range {self.bounds_text().removeprefix('in ')}"
        if self.off is not None:
            text = f"range {_num(self.off)} (off) or {self.bounds_text()}"
        return text

    def problem(self, value) -> str | None:
        """What is wrong with ``value`` (None when it is valid)."""
        if value is None:
            return None if self.optional else "must be given (None is not valid here)"
        if self.kind is bool:
            return None if isinstance(value, bool | np.bool_) else "must be true or false"
        if self.kind is str:
            if not isinstance(value, str):
                return "must be a string"
            if self.choices is not None and value not in self.choices:
                return f"unknown value {_show(value)}; valid: {', '.join(self.choices)}"
            if not value:
                return "must not be empty"
            return None
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
            return "must be an integer" if self.kind is int else "must be a number"
        if self.kind is int and not isinstance(value, numbers.Integral):
            return "must be an integer"
        if not math.isfinite(value):
            return "must be a finite number"
        if self.off is not None and value == self.off:
            return None
        ok = (
            (self.gt is None or value > self.gt)
            and (self.ge is None or value >= self.ge)
            and (self.lt is None or value < self.lt)
            and (self.le is None or value <= self.le)
            and (not self.odd or value % 2 == 1)
        )
        if ok:
            return None
        head = f"must be {_num(self.off)} (off) or " if self.off is not None else "must be "
        return head + self.bounds_text()


def option(
    default,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    unit: str = "",
    choices=None,
    kind: type | None = None,
    off: float | None = None,
    odd: bool = False,
):
    """A dataclass field with a default and a declared :class:`Range`.

    Parameters
    ----------
    default
        The default value (also gives the type, unless ``kind`` is given; a ``None``
        default makes ``None`` valid).
    gt, ge, lt, le : float, optional
        Open and closed bounds.
    unit : str
        Unit of the bounds, for messages.
    choices : sequence of str, optional
        Valid values of a string option.
    kind : type, optional
        ``int``, ``float``, ``bool`` or ``str``; needed when the default is None.
    off : float, optional
        A value outside the bounds that is valid too (switches something off).
    odd : bool
        Odd integers only.
    """
    if kind is None:
        if default is None:
            raise TypeError("option(None, ...) needs kind=")
        kind = bool if isinstance(default, bool) else type(default)
    rng = Range(
        kind=kind,
        gt=gt,
        ge=ge,
        lt=lt,
        le=le,
        unit=unit,
        choices=tuple(choices) if choices is not None else None,
        optional=default is None,
        off=off,
        odd=odd,
    )
    if default is not None and rng.problem(default) is not None:  # a mistake in the code
        raise ValueError(f"default {default!r} outside its own range: {rng.problem(default)}")
    return dataclasses.field(default=default, metadata={_KEY: rng})


def range_of(field: dataclasses.Field) -> Range | None:
    """The :class:`Range` a field declares (None without one)."""
    return field.metadata.get(_KEY)


def _show(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check_value(rng: Range, value, field: str, source: str | None = None) -> None:
    """Raise :class:`BadInputError` (naming ``field``) if ``value`` is outside ``rng``."""
    problem = rng.problem(value)
    if problem is not None:
        if not problem.startswith("unknown value"):
            problem = f"{problem}, got {_show(value)}"
        raise BadInputError(problem, source=source, field=field)


def check_ranges(instance, where: str | None = None) -> None:
    """Check every field of a dataclass instance that declares a :class:`Range`.

    Parameters
    ----------
    instance : dataclass instance
    where : str, optional
        Dotted prefix of the field names in messages (``"methods.nlp"``).

    Raises
    ------
    BadInputError
        The first field outside its range, named ``where.field`` (or ``field``), with the
        range and the value, in one line.
    """
    for f in dataclasses.fields(instance):
        rng = range_of(f)
        if rng is not None:
            check_value(rng, getattr(instance, f.name), f"{where}.{f.name}" if where else f.name)
