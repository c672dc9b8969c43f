"""Method options: dataclasses built from a problem's ``[methods.<name>]`` table.

:func:`parse_options` rejects unknown keys (listing the valid ones), wrong types and
non-finite numbers; value ranges are each options class's own ``__post_init__``, whose
:class:`~hrm_opt.exceptions.BadInputError` is re-raised naming the table and field.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = ["parse_options", "as_options"]


def parse_options(cls, mapping: dict | None, where: str):
    """Build an options dataclass from a mapping, rejecting unknown keys and bad types.

    Parameters
    ----------
    cls : dataclass type
    mapping : dict or None
    where : str
        Dotted location for messages, e.g. ``"methods.geometric"``.
    """
    mapping = dict(mapping or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise BadInputError(
            f"unknown option; valid options: {', '.join(sorted(fields))}",
            field=f"{where}.{unknown[0]}",
        )
    defaults = cls()
    values = {}
    for key, value in mapping.items():
        default = getattr(defaults, key)
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int) and not isinstance(default, bool):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(default, float) or default is None:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if ok:
                value = float(value)
                ok = np.isfinite(value)
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = True
        if not ok:
            raise BadInputError(
                f"has the wrong type or value {value!r} (default {default!r})",
                field=f"{where}.{key}",
            )
        values[key] = value
    try:
        return cls(**values)
    except (ValueError, BadInputError) as exc:
        raise BadInputError(str(exc), field=where) from None


def as_options(cls, options, where: str):
    """``options`` as an instance of ``cls``: an instance is kept, ``None`` gives the
    defaults, a mapping goes through :func:`parse_options`."""
    if isinstance(options, cls):
        return options
    return parse_options(cls, options, where)
