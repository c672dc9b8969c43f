"""Method options: dataclasses built from a problem's ``[methods.<name>]`` table.

:func:`parse_options` rejects unknown keys (listing the valid ones) and converts
integers given for real-valued options; every value is then checked against the range
its options class declares (:mod:`hrm_opt.ranges`, by the class's ``__post_init__``), the
same check for an options table of a problem file, for ``hrm-opt batch --param`` and for
options built in Python. A :class:`~hrm_opt.exceptions.BadInputError` names the table
and the field (``methods.nlp.time_limit``).
"""

from __future__ import annotations

import dataclasses

from hrm_opt.exceptions import BadInputError
from hrm_opt.ranges import check_value, range_of

__all__ = ["parse_options", "as_options"]


def parse_options(cls, mapping: dict | None, where: str, source: str | None = None):
    """Build an options dataclass from a mapping, rejecting unknown keys and bad values.

    Parameters
    ----------
    cls : dataclass type
    mapping : dict or None
    where : str
        Dotted location for messages, e.g. ``"methods.geometric"``.
    source : str, optional
        The file the mapping came from, for messages.

    Raises
    ------
    BadInputError
        An unknown key, a value of the wrong type or outside its declared range, naming
        ``source`` and ``where.key``.
    """
    if mapping is not None and not isinstance(mapping, dict):
        raise BadInputError("must be a table of options", source=source, field=where)
    mapping = dict(mapping or {})
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise BadInputError(
            f"unknown option; valid options: {', '.join(sorted(fields))}",
            source=source,
            field=f"{where}.{unknown[0]}",
        )
    defaults = cls()
    values = {}
    for key, value in mapping.items():
        rng = range_of(fields[key])
        default = getattr(defaults, key)
        if rng is not None:
            if rng.kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            check_value(rng, value, f"{where}.{key}", source)
        elif not _same_kind(value, default):
            raise BadInputError(
                f"has the wrong type or value {value!r} (default {default!r})",
                source=source,
                field=f"{where}.{key}",
            )
        values[key] = value
    try:
        return cls(**values)
    except BadInputError as exc:  # a check across fields (__post_init__)
        field = f"{where}.{exc.field}" if exc.field else where
        raise BadInputError(exc.reason, source=source, field=field) from None
    except (TypeError, ValueError) as exc:
        raise BadInputError(str(exc), source=source, field=where) from None


def _same_kind(value, default) -> bool:
    """A value for an option without a declared range: of its default's kind."""
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int | float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, tuple):
        return isinstance(value, list | tuple) and len(value) == len(default)
    return True


def as_options(cls, options, where: str):
    """``options`` as an instance of ``cls``: an instance is kept, ``None`` gives the
    defaults, a mapping goes through :func:`parse_options`."""
    if isinstance(options, cls):
        return options
    return parse_options(cls, options, where)
