"""Initial node paths for the optimisers: the geometric method's, or the reference's.

The path problem (:mod:`hrm_opt.methods.traverse.path_problem`) fixes the number of
links ``k`` from its initial path, so the warm start decides it: the result of the
paper's Algorithm 1 when it succeeds, otherwise the discretised reference with one
link of slack.
"""

from __future__ import annotations

import time

import numpy as np

from hrm_opt.geometry.tracking import NodePath

__all__ = ["initial_path", "extend_path"]


def initial_path(problem, warm_start: str, seed: int):
    """Warm start: the geometric method's nodes or the discretised reference."""
    from hrm_opt.geometry.tracking import discretize
    from hrm_opt.methods.reference import reference_curve

    t0 = time.perf_counter()
    if warm_start == "geometric":
        from hrm_opt.methods.traverse.geometric import solve_geometric

        plan = solve_geometric(problem, None, seed)
        tried = {"reference_s": plan.timings.get("reference_s", 0.0)}
        # the geometric attempt is a phase of its own, also when it fails (then the
        # reference is planned again below, with the problem's own seed and options)
        tried["warm_start_s"] = time.perf_counter() - t0 - tried["reference_s"]
        if plan.path is not None:
            return plan.path, plan.reference, {"warm_start": "geometric", **tried}, None
    else:
        tried = {}
    t1 = time.perf_counter()
    ref = reference_curve(problem)
    if not ref.ok:
        timings = {**tried, "reference_s": tried.get("reference_s", 0.0)}
        timings["reference_s"] += time.perf_counter() - t1
        return None, None, timings, ref.message
    path = discretize(ref.curve, problem.robot.link_length, end=problem.task.goal)
    # the reference grazes the obstacles (it is planned without inflation); clearing the
    # 3DSE needs a slightly longer path, so give the optimiser one link of slack
    path = extend_path(path, problem.heading, 1)
    timings = {"warm_start": "reference", **tried}
    timings["reference_s"] = tried.get("reference_s", 0.0) + time.perf_counter() - t1
    return path, ref.curve, timings, None


def extend_path(path: NodePath, heading, extra: int) -> NodePath:
    """An initial guess with ``extra`` more links: a longer straight entry, the rest blended.

    The first ``extra`` new links run along the heading from ``T_0``; the old nodes are
    shifted forward by ``extra L h`` at the start, fading to no shift at the end, so the
    tip still stops at the goal. Link lengths are only approximately ``L`` - it is a
    starting point for the optimiser, which restores them.
    """
    if extra <= 0:
        return path
    L = path.link_length
    h = np.asarray(heading, dtype=float)
    old = path.nodes
    k = len(old) - 1
    w = 1.0 - np.arange(k + 1) / max(k, 1)
    shifted = old + extra * L * w[:, None] * h
    entry = old[0] + L * np.arange(extra + 1)[:, None] * h
    return NodePath(np.vstack([entry, shifted[1:]]), L, path.goal_fraction)
