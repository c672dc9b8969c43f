"""A toy traverse method registered from outside the package (the registry's plugin path).

``toy`` discretises the problem's reference (eq. (12)) and returns it as the plan, with no
node update: on an obstacle-free problem such as ``paper_sine`` the certifier passes it.
Name this module in ``HRM_OPT_METHODS=tests.plugins.toy_method`` (with the repository
root on ``PYTHONPATH``) for the command line and batch workers to find the method.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.options import as_options
from hrm_opt.methods.reference import reference_curve
from hrm_opt.methods.registry import register_method
from hrm_opt.result import Status

__all__ = ["COLOR", "TOY", "ToyOptions", "solve_toy"]

#: the toy's display colour (no built-in method uses it)
COLOR = "#a1b2c3"


@dataclass(frozen=True)
class ToyOptions:
    """Options of the toy.

    Attributes
    ----------
    scale : float
        A factor in (0, 10] the toy only reports (``metrics["scale"]``), to show that
        options reach the solve function. Default 1.
    """

    scale: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and 0.0 < self.scale <= 10.0):
            raise BadInputError(f"must be in (0, 10], got {self.scale}", field="scale")


def solve_toy(problem, options=None, seed: int = 0) -> PathPlan:
    """The problem's reference, discretised at the link length and ending at the goal."""
    opts = as_options(ToyOptions, options, "methods.toy")
    t0 = time.perf_counter()
    ref = reference_curve(problem)
    if not ref.ok:
        return PathPlan(None, Status.INFEASIBLE, f"toy: no reference: {ref.message}")
    path = discretize(ref.curve, problem.robot.link_length, end=problem.task.goal)
    return PathPlan(
        path,
        Status.SUCCESS,
        f"toy: the reference as it is ({len(path.nodes)} nodes)",
        solve_time_s=time.perf_counter() - t0,
        reference=ref.curve,
        metrics={"scale": opts.scale},
    )


TOY = register_method(
    "toy",
    "traverse",
    ToyOptions,
    solve_toy,
    color=COLOR,
    summary="test plugin: the reference, discretised",
)
