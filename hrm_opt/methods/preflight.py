"""Checks of a problem, a method and a seed before any work starts.

:func:`preflight` is what :func:`hrm_opt.methods.solve.solve` and the batch planner run
first; each check raises :class:`~hrm_opt.exceptions.BadInputError` naming the file and
the field, in one line:

* every ``[methods.<name>]`` table of the problem names a method for its task kind and
  holds valid options (:func:`check_method_tables`; a misspelled ``[methods.teleport]``
  would otherwise be ignored together with the options in it);
* the seed is an integer in ``0 .. 2**32 - 1`` (:func:`check_seed`);
* the start configuration is collision-free and within the joint limits, for methods
  that need it (:attr:`~hrm_opt.methods.registry.Method.needs_free_start`, all the
  built-in ones: the certified motion begins there), measured by the independent
  certifier (:func:`check_start`).
"""

from __future__ import annotations

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.options import parse_options
from hrm_opt.methods.registry import KINDS, Method, available_methods, get_method
from hrm_opt.ranges import SEED_MAX

__all__ = ["preflight", "check_method_tables", "check_seed", "check_start", "start_configuration"]


def check_seed(seed, field: str = "seed", source: str | None = None) -> int:
    """``seed`` as an ``int`` in ``0 .. 2**32 - 1``.

    Raises
    ------
    BadInputError
        Not an integer, or outside that range.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise BadInputError(f"must be an integer, got {seed!r}", source=source, field=field)
    if not 0 <= int(seed) <= SEED_MAX:
        raise BadInputError(
            f"must be in 0 .. {SEED_MAX} (2**32 - 1), got {int(seed)}", source=source, field=field
        )
    return int(seed)


def check_method_tables(problem) -> dict:
    """Check every ``[methods.<name>]`` table of a problem; returns the parsed options.

    Returns
    -------
    dict
        ``{name: options instance}`` for every table.

    Raises
    ------
    BadInputError
        A table naming no method of the problem's task kind (the message lists the
        methods), or an invalid option in a table, naming the problem file.
    """
    kind = problem.task.kind
    valid = available_methods(kind)
    out = {}
    for name, table in problem.methods.items():
        if name not in valid:
            other = [k for k in KINDS if k != kind and name in available_methods(k)]
            hint = f" ({name!r} is a {other[0]} method)" if other else ""
            raise BadInputError(
                f"no {kind} method of this name{hint}; valid: {', '.join(valid)}",
                source=problem.source,
                field=f"methods.{name}",
            )
        cls = get_method(name, kind).options
        out[name] = parse_options(cls, table, f"methods.{name}", problem.source)
    return out


def start_configuration(problem) -> tuple[np.ndarray, str]:
    """The configuration a motion starts from, and the field that sets it.

    Returns
    -------
    q : (nq,) array
        Traverse: the straight arm at the base pose (``robot.neutral()``); scan: the
        task's ``initial`` configuration; reach: the task's ``start``.
    field : str
        ``"base.position"``, ``"task.initial"`` or ``"task.start"``.
    """
    if problem.task.kind == "scan":
        return np.asarray(problem.task.initial, dtype=float), "task.initial"
    if problem.task.kind == "reach":
        return np.asarray(problem.task.start, dtype=float), "task.start"
    return problem.robot.neutral(), "base.position"


def check_start(problem) -> None:
    """Refuse a start configuration in collision (or outside the joint limits).

    Measured by the independent certifier (Pinocchio kinematics, the URDF's collision
    geometry, coal distances), so the start is refused exactly when the certified motion
    would fail at its first sample.

    Raises
    ------
    BadInputError
        Naming the problem file and the field that sets the start, the link and the
        obstacle in collision and the penetration depth [mm].
    """
    from hrm_opt.certify.certifier import Certifier

    q, field = start_configuration(problem)
    if not len(problem.scene) and problem.task.kind == "traverse":
        return
    cert = Certifier(problem).check(q[None])
    d = cert.min_clearance_m
    if d <= 0.0:
        depth = f"{-d * 1000:.1f} mm deep" if d < -1e-6 else "in contact"
        raise BadInputError(
            f"the start configuration is in collision: {cert.clearance_link} and obstacle "
            f"'{cert.clearance_obstacle}' ({depth}); move the base or the obstacle",
            source=problem.source,
            field=field,
        )
    if cert.limit_violations:
        raise BadInputError(
            f"the start configuration is outside the limits: {cert.limit_violations[0]}",
            source=problem.source,
            field=field,
        )


def preflight(problem, method: str, seed=None, options=None):
    """Every check of a solve before any work; returns ``(entry, options, seed)``.

    Parameters
    ----------
    problem : Problem
    method : str
    seed : int, optional
        Default: the problem's reference seed, else 0.
    options : dict or options instance, optional
        Default: the problem's ``[methods.<method>]`` table.

    Returns
    -------
    entry : Method
        The method's registration.
    options : options dataclass instance
    seed : int
    """
    kind = problem.task.kind
    entry: Method = get_method(method, kind)
    tables = check_method_tables(problem)
    if seed is None:
        ref = getattr(problem.task, "reference", None)
        seed = int(getattr(ref, "seed", 0) or 0)
    seed = check_seed(seed)
    if options is None:
        opts = tables.get(method) or entry.options()
    elif isinstance(options, entry.options):
        opts = options
    else:
        opts = parse_options(entry.options, options, f"methods.{method}")
    if entry.needs_free_start:
        check_start(problem)
    return entry, opts, seed
