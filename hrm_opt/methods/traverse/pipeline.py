"""Baseline (b) of the paper: the virtual guiding pipeline, and the free-volume comparison.

The pipeline is a tube around the node path whose radius is the largest deviation
``L_H`` over the path's corners plus the link radius (Fig. 10(a)). A path is accepted
when no obstacle enters its pipeline. The reference is planned without inflation; when
its pipeline is entered, the tip path is planned again with clearance equal to the
pipeline radius (which depends on the path's bends, so this repeats a few times).

:func:`free_volume_report` measures, on a grid around the path, the free space each
representation takes from the planner: the shell the inflation adds around the obstacles,
the pipeline tube, and the union of the corners' 3DSEs (what the arm really sweeps).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from hrm_opt.geometry.envelope import SafetyEnvelope
from hrm_opt.geometry.pipeline import pipeline_radius
from hrm_opt.geometry.tracking import NodePath, discretize
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.options import as_options
from hrm_opt.methods.reference import PlannerOptions, reference_curve
from hrm_opt.methods.registry import register_method
from hrm_opt.ranges import MAX_TIME_LIMIT, SEED_MAX, check_ranges, option
from hrm_opt.result import Status

__all__ = ["PipelineOptions", "solve_pipeline", "free_volume_report", "tube_clearance"]


@dataclass(frozen=True)
class PipelineOptions:
    """Options of the virtual guiding pipeline baseline.

    Attributes
    ----------
    replans : int
        Re-plannings with the pipeline radius as clearance. Default 3; range [0, 100].
    time_limit : float
        Planning time per attempt [s]. Default 2; range (0, 86400] s.
    attempts : int
        Planner runs with successive seeds per planning. Default 5; range [1, 1000].
    volume_spacing : float
        Grid spacing of the free-volume report [m]; 0 disables it. Default 0.01; range
        0 (off) or in [0.005, 0.1] m (a finer grid needs gigabytes).
    """

    replans: int = option(3, ge=0, le=100)
    time_limit: float = option(2.0, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    attempts: int = option(5, ge=1, le=1000)
    volume_spacing: float = option(0.01, ge=0.005, le=0.1, unit="m", off=0.0)

    def __post_init__(self) -> None:
        check_ranges(self)


def _path_polyline(problem, path: NodePath) -> np.ndarray:
    """The polyline the arm follows: the straight arm behind ``T_0``, then the path."""
    L = path.link_length
    back = path.nodes[0] - L * np.asarray(problem.heading)
    return np.vstack([back, path.nodes[:-1], path.end])


def _segment_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    e = b - a
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    out = np.full(len(points), np.inf)
    for s in range(0, len(points), 4096):
        p = points[s : s + 4096, None, :]
        t = np.clip(np.einsum("mij,ij->mi", p - a, e) / ee, 0.0, 1.0)
        out[s : s + 4096] = np.linalg.norm(p - (a + t[..., None] * e), axis=2).min(axis=1)
    return out


def tube_clearance(problem, poly: np.ndarray, radius: float, spacing: float = 0.004) -> float:
    """Smallest distance [m] of the obstacles' surfaces to a tube of ``radius`` around ``poly``."""
    best = math.inf
    lo = poly.min(axis=0) - radius - 0.05
    hi = poly.max(axis=0) + radius + 0.05
    for j in problem.scene.nearby_aabb(lo, hi):
        pts = problem.scene.obstacles[j].surface_points(spacing)
        mask = np.all((pts >= lo) & (pts <= hi), axis=1)
        if np.any(mask):
            best = min(best, float(_segment_distance(pts[mask], poly).min()) - radius)
    return best


def _envelopes(problem, path: NodePath) -> list[SafetyEnvelope]:
    robot = problem.robot
    L = path.link_length
    nodes = np.vstack([path.nodes[0] - L * np.asarray(problem.heading), path.nodes])
    return [
        SafetyEnvelope.from_nodes(nodes[i - 1], nodes[i], nodes[i + 1], L, robot.link_radius)
        for i in range(1, len(nodes) - 1)
    ]


def free_volume_report(problem, path: NodePath, inflation: float, spacing: float = 0.01) -> dict:
    """Free volume [m^3] taken by inflation, by the pipeline and by the union of 3DSEs.

    Counted on a grid of ``spacing`` [m] over the box around the path's pipeline; only
    free points (outside every obstacle) count.

    Returns
    -------
    dict
        ``inflation_shell_m3`` (points within ``inflation`` of an obstacle),
        ``pipeline_m3`` (points in the pipeline), ``envelopes_m3`` (points in some 3DSE),
        ``pipeline_radius_m``, ``grid_spacing_m``, and the ratios to ``envelopes_m3``.
    """
    robot = problem.robot
    L = path.link_length
    poly = _path_polyline(problem, path)
    nodes = np.vstack([poly[0], path.nodes])
    R = pipeline_radius(nodes, L, robot.link_radius)
    lo = poly.min(axis=0) - R - inflation - spacing
    hi = poly.max(axis=0) + R + inflation + spacing
    axes = [np.arange(lo[i], hi[i] + 1e-12, spacing) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    sd = problem.scene.signed_distance(grid) if len(problem.scene) else np.full(len(grid), np.inf)
    free = sd > 0
    cell = spacing**3
    shell = free & (sd <= inflation)
    dist = _segment_distance(grid, poly)
    tube = free & (dist <= R)
    inside = np.zeros(len(grid), dtype=bool)
    cand = np.flatnonzero(tube)
    for env in _envelopes(problem, path):
        if len(cand):
            inside[cand] |= env.contains(grid[cand])
    env_vol = float(inside.sum() * cell)
    out = {
        "grid_spacing_m": spacing,
        "pipeline_radius_m": float(R),
        "inflation_m": float(inflation),
        "inflation_shell_m3": float(shell.sum() * cell),
        "pipeline_m3": float(tube.sum() * cell),
        "envelopes_m3": env_vol,
    }
    if env_vol > 0:
        out["pipeline_over_envelopes"] = out["pipeline_m3"] / env_vol
        out["inflation_over_envelopes"] = out["inflation_shell_m3"] / env_vol
    return out


def solve_pipeline(problem, options=None, seed: int = 0) -> PathPlan:
    """The virtual guiding pipeline baseline; see the module docstring."""
    opts = as_options(PipelineOptions, options, "methods.pipeline")
    robot = problem.robot
    L = robot.link_length
    t0 = time.perf_counter()
    ref = reference_curve(problem, None)
    timings = {"reference_s": ref.planning_time_s}
    if not ref.ok:
        return PathPlan(None, Status.INFEASIBLE, f"no reference: {ref.message}", timings=timings)
    path = discretize(ref.curve, L, end=problem.task.goal)
    history = []
    for attempt in range(opts.replans + 1):
        poly = _path_polyline(problem, path)
        R = pipeline_radius(np.vstack([poly[0], path.nodes]), L, robot.link_radius)
        clearance = tube_clearance(problem, poly, R)
        history.append({"pipeline_radius_m": R, "tube_clearance_m": clearance})
        if clearance >= 0:
            break
        if attempt == opts.replans:
            break
        ref = reference_curve(
            problem,
            PlannerOptions(
                time_limit=opts.time_limit,
                seed=(seed + attempt) % (SEED_MAX + 1),
                margin=R,
                attempts=opts.attempts,
            ),
        )
        timings["reference_s"] += ref.planning_time_s
        if not ref.ok:
            elapsed = time.perf_counter() - t0
            return PathPlan(
                None,
                Status.INFEASIBLE,
                f"the pipeline of radius {R * 1000:.1f} mm closes every passage: {ref.message}",
                solve_time_s=elapsed,
                timings=timings,
                stats={"pipeline": history},
                metrics={"pipeline_radius_m": R},
            )
        path = discretize(ref.curve, L, end=problem.task.goal)
    elapsed = time.perf_counter() - t0
    timings["solve_s"] = elapsed
    R = history[-1]["pipeline_radius_m"]
    metrics = {"pipeline_radius_m": R}
    if opts.volume_spacing > 0:
        metrics["free_volume"] = free_volume_report(
            problem, path, robot.link_radius, opts.volume_spacing
        )
    if history[-1]["tube_clearance_m"] < 0:
        return PathPlan(
            None,
            Status.INFEASIBLE,
            f"obstacles stay inside the pipeline (radius {R * 1000:.1f} mm) after "
            f"{opts.replans} re-plannings",
            solve_time_s=elapsed,
            reference=ref.curve,
            timings=timings,
            stats={"pipeline": history},
            metrics=metrics,
        )
    return PathPlan(
        path,
        Status.SUCCESS,
        f"pipeline of radius {R * 1000:.1f} mm is clear",
        solve_time_s=elapsed,
        reference=ref.curve,
        timings=timings,
        stats={"pipeline": history},
        metrics=metrics,
    )


register_method(
    "pipeline",
    "traverse",
    PipelineOptions,
    solve_pipeline,
    color="#9467bd",
    summary="the virtual guiding pipeline baseline (tube of radius max L_H + d_w)",
)
