"""Batch runs: cross products of problems, methods, option values and seeds, one process
per run, durable SQLite results, reports.

Modules
-------
plan
    Run ids and specs, the command-line values (seeds, ``--param``, problems), the cross
    product (:func:`plan_batch`).
run
    :func:`run_batch`: what is not stored yet runs, each run stored as it finishes.
executors
    Worker processes, locally or on Dask.
store
    The SQLite results database.
report
    Per-group summaries of stored runs, as a table, CSV or bars.
cli
    The ``hrm-opt batch`` and ``hrm-opt report`` subcommands (the only module that
    prints).

Importing this package loads none of matplotlib, tqdm or Dask.
"""

from __future__ import annotations

from hrm_opt.apps.batch.plan import (
    BatchPlan,
    BatchProblem,
    Param,
    RunSpec,
    collect_problems,
    parse_params,
    parse_seeds,
    parse_value,
    plan_batch,
    run_id,
)
from hrm_opt.apps.batch.report import (
    GROUP_KEYS,
    GroupSummary,
    format_summary,
    plot_summary,
    summarize_rows,
    write_csv,
)
from hrm_opt.apps.batch.run import BatchOptions, BatchReport, run_batch
from hrm_opt.apps.batch.store import ResultStore, RunRecord, check_store

__all__ = [
    "RunSpec",
    "Param",
    "BatchProblem",
    "BatchPlan",
    "BatchOptions",
    "BatchReport",
    "GroupSummary",
    "ResultStore",
    "RunRecord",
    "check_store",
    "run_id",
    "parse_seeds",
    "parse_params",
    "parse_value",
    "collect_problems",
    "plan_batch",
    "run_batch",
    "summarize_rows",
    "format_summary",
    "write_csv",
    "plot_summary",
    "GROUP_KEYS",
]
