"""Run several methods on the same problems and tabulate the certified outcomes.

:func:`compare` solves every problem with every method (each result certified by the
independent certifier, as :func:`hrm_opt.methods.solve` always does) and
:func:`summarize` turns the results into one row per method: certified success rate,
median path length, median certified minimum clearance, median max bend and median
solve time (the medians over the successful runs, solve time over all runs), plus the
two claims the comparison is for:

* the paper's: 3DSE-based planning succeeds where inflation fails, with a shorter path;
* ours: the optimised methods succeed at least as often as the geometric rules and give
  paths no longer than theirs (``paired`` statistics over problems both solved).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from hrm_opt.result import Result

__all__ = ["compare", "summarize", "MethodSummary", "paired", "format_table"]


def compare(
    problems: Iterable,
    methods: Sequence[str] | None = None,
    *,
    seed: int | None = None,
    options: dict | None = None,
    progress=None,
) -> list[Result]:
    """Solve every problem with every method.

    Parameters
    ----------
    problems : iterable of Problem
    methods : sequence of str
        Method names (default: every registered method of each problem's task kind).
    seed : int, optional
        Seed passed to every solve (default: each problem's own).
    options : dict, optional
        ``{method: {option: value}}`` overriding each problem's method options.
    progress : callable, optional
        Called with each :class:`Result` as it is finished.

    Returns
    -------
    list of Result
        In problem-major order.
    """
    from hrm_opt.methods import available_methods, solve

    options = options or {}
    out = []
    for problem in problems:
        names = methods if methods is not None else available_methods(problem.task.kind)
        for m in names:
            r = solve(problem, m, seed=seed, options=options.get(m))
            out.append(r)
            if progress is not None:
                progress(r)
    return out


@dataclass(frozen=True)
class MethodSummary:
    """One row of the comparison table.

    Attributes
    ----------
    method : str
    runs, successes : int
    success_rate : float
        Certified successes / runs.
    path_length_m, min_clearance_m, max_bend_deg : float
        Medians over the successful runs [m, m, deg] (NaN when none succeeded).
    solve_time_s : float
        Median solve time over all runs [s]; ``solve_time_p95_s`` its 95th percentile.
    """

    method: str
    runs: int
    successes: int
    success_rate: float
    path_length_m: float
    min_clearance_m: float
    max_bend_deg: float
    solve_time_s: float
    solve_time_p95_s: float


def _median(values) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def summarize(results: Iterable[Result]) -> list[MethodSummary]:
    """One :class:`MethodSummary` per method, in order of first appearance."""
    by: dict[str, list[Result]] = {}
    for r in results:
        by.setdefault(r.method, []).append(r)
    rows = []
    for m, rs in by.items():
        ok = [r for r in rs if r.success]
        times = [r.solve_time_s for r in rs]
        rows.append(
            MethodSummary(
                method=m,
                runs=len(rs),
                successes=len(ok),
                success_rate=len(ok) / len(rs),
                path_length_m=_median(r.path_length_m for r in ok),
                min_clearance_m=_median(r.min_clearance_m for r in ok),
                max_bend_deg=_median(r.max_bend_deg for r in ok),
                solve_time_s=_median(times),
                solve_time_p95_s=float(np.percentile(times, 95)) if times else math.nan,
            )
        )
    return rows


def paired(results: Iterable[Result], method: str, baseline: str) -> dict:
    """How ``method`` does on the problems ``baseline`` solves, and path length ratios.

    Returns
    -------
    dict
        ``baseline_solved`` (count), ``also_solved`` (of those, by ``method``),
        ``rate_on_baseline_solved``, ``only_method`` (solved by ``method`` alone),
        ``only_baseline``, ``median_length_ratio`` (method / baseline path length over
        problems both solved; < 1 means shorter).
    """
    table: dict[str, dict[str, Result]] = {}
    for r in results:
        table.setdefault(r.problem, {})[r.method] = r
    base_ok = [p for p, d in table.items() if baseline in d and d[baseline].success]
    both = [p for p in base_ok if method in table[p] and table[p][method].success]
    only_m = [
        p
        for p, d in table.items()
        if method in d and d[method].success and not (baseline in d and d[baseline].success)
    ]
    ratios = [table[p][method].path_length_m / table[p][baseline].path_length_m for p in both]
    return {
        "baseline_solved": len(base_ok),
        "also_solved": len(both),
        "rate_on_baseline_solved": len(both) / len(base_ok) if base_ok else math.nan,
        "only_method": len(only_m),
        "only_baseline": len(base_ok) - len(both),
        "median_length_ratio": _median(ratios),
    }


def format_table(rows: Sequence[MethodSummary]) -> str:
    """A fixed-width text table of :func:`summarize` rows (lengths in mm, times in ms)."""
    head = (
        f"{'method':<10} {'runs':>5} {'success':>8} {'length mm':>10} {'clear mm':>9} "
        f"{'bend deg':>9} {'time ms':>9} {'p95 ms':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r.method:<10} {r.runs:>5} {100 * r.success_rate:>7.1f}% "
            f"{1e3 * r.path_length_m:>10.1f} {1e3 * r.min_clearance_m:>9.2f} "
            f"{r.max_bend_deg:>9.1f} {1e3 * r.solve_time_s:>9.1f} {1e3 * r.solve_time_p95_s:>9.1f}"
        )
    return "\n".join(lines)
