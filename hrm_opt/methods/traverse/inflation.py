"""Baseline (a) of the paper: obstacle inflation.

Every obstacle is inflated by a margin (default the link radius ``d_w``, as the
paper's Fig. 11(a)) and the tip's path is planned by OMPL in the free space that is
left (a point of the path is valid when its clearance from the real obstacles is at
least the margin, which is exactly planning among the inflated obstacles). The path
is filleted for the bend limit and discretised; nodes are not updated. The links then
cut the corners of that path by up to ``L_H`` - which is what the paper's 3DSE
accounts for and inflation by ``d_w`` does not - and the certifier reports what
happens.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from hrm_opt.constants import PLANNERS
from hrm_opt.geometry.tracking import discretize
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.options import as_options
from hrm_opt.methods.reference import PlannerOptions, plan_reference
from hrm_opt.methods.registry import register_method
from hrm_opt.ranges import MAX_MARGIN, MAX_TIME_LIMIT, check_ranges, option
from hrm_opt.result import Status

__all__ = ["InflationOptions", "solve_inflation"]


@dataclass(frozen=True)
class InflationOptions:
    """Options of the inflation baseline.

    Attributes
    ----------
    margin : float or None
        Inflation [m]; default ``None`` = the robot's link radius; range [0, 1] m.
    planner : str
        OMPL planner. Default ``rrtconnect``; one of: rrtconnect, rrt, rrtstar, prm,
        bitstar.
    time_limit : float
        Planning time per attempt [s]. Default 2; range (0, 86400] s.
    attempts : int
        Planner runs with successive seeds. Default 5; range [1, 1000].
    """

    margin: float | None = option(None, ge=0.0, le=MAX_MARGIN, unit="m", kind=float)
    planner: str = option(PLANNERS[0], choices=PLANNERS)
    time_limit: float = option(2.0, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    attempts: int = option(5, ge=1, le=1000)

    def __post_init__(self) -> None:
        check_ranges(self)


def solve_inflation(problem, options=None, seed: int = 0) -> PathPlan:
    """Plan among inflated obstacles; see the module docstring."""
    opts = as_options(InflationOptions, options, "methods.inflation")
    robot = problem.robot
    margin = robot.link_radius if opts.margin is None else float(opts.margin)
    t0 = time.perf_counter()
    ref = plan_reference(
        problem,
        PlannerOptions(
            planner=opts.planner,
            time_limit=opts.time_limit,
            seed=seed,
            margin=margin,
            attempts=opts.attempts,
        ),
    )
    metrics = {"inflation_m": margin}
    if not ref.ok:
        return PathPlan(
            None,
            Status.INFEASIBLE,
            f"no path among obstacles inflated by {margin * 1000:.1f} mm: {ref.message}",
            solve_time_s=time.perf_counter() - t0,
            timings={"reference_s": ref.planning_time_s},
            stats=ref.stats,
            metrics=metrics,
        )
    path = discretize(ref.curve, robot.link_length, end=problem.task.goal)
    elapsed = time.perf_counter() - t0
    return PathPlan(
        path,
        Status.SUCCESS,
        f"planned among obstacles inflated by {margin * 1000:.1f} mm",
        solve_time_s=elapsed,
        reference=ref.curve,
        timings={"reference_s": ref.planning_time_s},
        stats=ref.stats,
        metrics=metrics,
    )


register_method(
    "inflation",
    "traverse",
    InflationOptions,
    solve_inflation,
    color="#d62728",
    summary="the paper's baseline: obstacles inflated by the link radius, tip path by OMPL",
)
