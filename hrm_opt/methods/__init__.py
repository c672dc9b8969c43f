"""Planning methods behind one interface: the registry, :func:`solve`, and what they share.

``registry``
    one registration per method (name, kind, options, solve function, colour).
``solve``
    :func:`solve` - any registered method on any problem, certified.
``options``
    method options from a problem's ``[methods.<name>]`` table.
``base``
    :class:`PathPlan` and the certification of a traverse plan.
``reference``
    tip reference paths with OMPL, smoothed to the bend limit.
``warm_start``
    initial node paths for the optimisers.
``traverse/``
    ``inflation``, ``pipeline`` (the paper's baselines), ``geometric`` (Algorithm 1),
    ``nlp`` and ``sqp`` (the path problem of :mod:`.traverse.path_problem`).
``scan/``
    ``heuristic`` (the paper's serpentine IK), ``nlp`` and ``qp`` IK.

Imports: every layer below (robot, geometry, problem, constraints, certify, timing).
"""

from hrm_opt.methods.base import PathPlan, finish_traverse
from hrm_opt.methods.options import as_options, parse_options
from hrm_opt.methods.registry import (
    Method,
    available_methods,
    get_method,
    register_method,
    registered_methods,
)
from hrm_opt.methods.solve import solve

__all__ = [
    "solve",
    "Method",
    "register_method",
    "registered_methods",
    "available_methods",
    "get_method",
    "PathPlan",
    "finish_traverse",
    "parse_options",
    "as_options",
]
