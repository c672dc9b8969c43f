"""The ``hrm-opt batch`` and ``hrm-opt report`` subcommands.

``hrm-opt batch PROBLEMS... --methods geometric,sqp --seeds 0..9 --db results.sqlite``
solves the cross product of problems, methods, option values (``--param``) and seeds
(see :mod:`hrm_opt.apps.batch.plan`), one worker process per run, locally
(``--workers N``) or on Dask (``--dask ADDRESS`` or ``--dask local``), storing each run
in SQLite as it finishes (see :mod:`hrm_opt.apps.batch.run`). Re-running the same
command skips the runs already stored, so an interrupted batch is resumed by running it
again; two batches of one plan on one database share its runs (each claimed before it
starts). A database that cannot be written is refused before any run, unless there is
nothing new to run.

``hrm-opt report results.sqlite --group-by method,problem`` prints the runs, success
rate, medians and 95th percentiles of path length, clearance and solve time per group,
and writes them as CSV (``--csv``) or bars (``--plot``) (see
:mod:`hrm_opt.apps.batch.report`); it reads a database in a read-only folder too, and
with ``--read-only`` writes nothing at all.

:func:`register` adds both to ``hrm-opt``'s subparsers. This is the only module of
:mod:`hrm_opt.apps.batch` that prints, and the only one that draws a progress bar (tqdm,
imported when a batch starts).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from hrm_opt.apps import outputs
from hrm_opt.apps.batch.plan import collect_problems, parse_params, parse_seeds, plan_batch
from hrm_opt.apps.batch.report import (
    GROUP_KEYS,
    format_summary,
    plot_summary,
    summarize_rows,
    write_csv,
)
from hrm_opt.apps.batch.run import BatchOptions, run_batch
from hrm_opt.apps.batch.store import ResultStore, RunRecord, check_store
from hrm_opt.exceptions import BadInputError

__all__ = ["register"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _positive_int(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _positive_seconds(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _progress_bar(quiet: bool):
    """``(on_start, progress, on_others, close)`` callbacks drawing a tqdm bar on stderr."""
    state: dict = {"bar": None, "ok": 0, "failed": 0, "error": 0, "others": 0}
    if quiet:
        return None, None, None, lambda: None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None, None, None, lambda: None

    def postfix() -> str:
        text = f"ok {state['ok']}, failed {state['failed']}, error {state['error']}"
        return text + (f"; {state['others']} by another batch" if state["others"] else "")

    def on_start(todo: int, skipped: int) -> None:
        if todo:
            desc = f"batch ({skipped} stored before)" if skipped else "batch"
            state["bar"] = tqdm(total=todo, desc=desc, unit="run", file=sys.stderr, smoothing=0.1)

    def progress(rec: RunRecord) -> None:
        key = {"success": "ok", "error": "error"}.get(rec.status, "failed")
        state[key] += 1
        bar = state["bar"]
        bar.set_postfix_str(postfix(), refresh=False)
        bar.update()

    def on_others(n: int) -> None:
        state["others"] += n
        bar = state["bar"]
        bar.set_postfix_str(postfix(), refresh=False)
        bar.update(n)

    def close() -> None:
        if state["bar"] is not None:
            state["bar"].close()

    return on_start, progress, on_others, close


#: Families of at least this many members get a progress line while they are generated.
PROGRESS_FROM = 200


def _planning_progress(quiet: bool):
    """``progress(what, done, total)`` for :func:`collect_problems` and :func:`plan_batch`:
    a line on stderr while a large family is generated and while many problems are checked
    (rewritten in place on a terminal, every 10 % otherwise)."""
    tty = sys.stderr.isatty()

    def progress(what: str, done: int, total: int) -> None:
        if quiet or total < PROGRESS_FROM:
            return
        line = f"planning: {what}: {done}/{total} problems"
        if tty:
            end = "\n" if done == total else ""
            print(f"\r\033[K{line}", end=end, file=sys.stderr, flush=True)
        elif done == total or done % max(1, total // 10) == 0:
            print(line, file=sys.stderr, flush=True)

    return progress


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


def format_report(report) -> str:
    """The summary of :func:`run_batch`'s report: what this process ran and what other
    batches on the database ran meanwhile, what is left, the statuses, e.g. ``12 runs,
    0 already stored; 12 now in 25.9 s (8 by this process on 2 local workers, 0.31
    runs/s; 4 by another batch); 0 to do; success 12``."""
    head = f"{_runs(report.total)}, {report.skipped} already stored"
    if report.executor:
        workers = "worker" if report.workers == 1 else "workers"
        mine = f"{report.stored} by this process on {report.workers} {report.executor} {workers}"
        if report.stored:
            mine += f", {report.throughput:.2f} runs/s"
        others = f"; {report.by_others} by another batch" if report.by_others else ""
        now = report.stored + report.by_others
        head += f"; {now} now in {report.elapsed_s:.1f} s ({mine}{others})"
    else:
        head += "; 0 now"
    counts = ", ".join(f"{k} {v}" for k, v in sorted(report.statuses.items()))
    return f"{head}; {report.todo} to do" + (f"; {counts}" if counts else "")


def _cmd_batch(args) -> int:
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    params = parse_params(args.param or [])
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    options = BatchOptions(
        workers=args.workers, dask=args.dask, timeout_s=args.timeout, retry_errors=args.retry_errors
    )
    check_store(args.db)
    show = _planning_progress(args.quiet)
    problems = collect_problems(args.problems, show)
    plan = plan_batch(problems, methods, seeds, params, progress=show)
    if not plan.runs:
        pairs = ", ".join(f"{m} on {p}" for p, m in plan.inapplicable[:3])
        raise BadInputError(
            f"nothing to run: the methods do not apply ({pairs})", field="--methods"
        )
    if args.prebuild:
        from hrm_opt.apps.batch.run import prebuild

        done = prebuild(plan.runs)
        print(
            f"prebuild: {done['pairs']} problem/method pairs in {done['elapsed_s']:.1f} s "
            f"({done['built_s']:.1f} s building, the rest loading and warm starts); "
            "the workers load them from the cache",
            file=sys.stderr,
        )
    on_start, progress, on_others, close = _progress_bar(args.quiet)
    try:
        report = run_batch(
            plan.runs, args.db, options, on_start=on_start, progress=progress, on_others=on_others
        )
    finally:
        close()
    print(f"batch: {format_report(report)}; results in {args.db}")
    if plan.inapplicable:
        p, m = plan.inapplicable[0]
        print(
            f"batch: {len(plan.inapplicable)} problem/method pairs skipped (the method does not "
            f"apply to the task kind), e.g. {m} on {p}"
        )
    if report.errors:
        hint = "" if args.retry_errors else " (--retry-errors runs them again)"
        print(f"batch: {report.errors} runs ended with status error{hint}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_report(args) -> int:
    group_by = [k.strip() for k in args.group_by.split(",") if k.strip()]
    if not group_by or any(k not in GROUP_KEYS for k in group_by):
        bad = next((k for k in group_by if k not in GROUP_KEYS), "")
        raise BadInputError(
            f"cannot group by {bad!r}; valid: {', '.join(GROUP_KEYS)}", field="--group-by"
        )
    outputs.check_outputs(
        {"--csv": args.csv, "--plot": args.plot}, formats={"--plot": outputs.PLOT_FORMATS}
    )
    with ResultStore(args.db, readonly=True, immutable=args.read_only) as store:
        rows = store.rows()
        claims = store.claims()
        immutable = store.immutable
    wal = Path(f"{args.db}-wal")
    if immutable and wal.is_file() and wal.stat().st_size > 0:
        print(
            f"note: {args.db} opened read-only and immutable; runs still in {wal.name} "
            "(a batch that has not finished) are not shown",
            file=sys.stderr,
        )
    if claims:
        stale = sum(c.stale() for c in claims)
        hosts = ", ".join(sorted({f"pid {c.pid} on {c.host}" for c in claims}))
        gone = f" ({stale} of them by a batch that is gone)" if stale else ""
        print(f"{_runs(len(claims))} being computed now ({hosts}){gone}")
    if not rows:
        print(f"{args.db}: no runs stored")
        return EXIT_OK
    summary = summarize_rows(rows, group_by)
    print(format_summary(summary, group_by))
    print("(length and clearance over the successes, solve time over the runs not ending in error)")
    saved = []
    if args.csv:
        saved.append(outputs.save_and_tell(
            args.csv, "--csv", lambda p: write_csv(p, summary, group_by), ".csv"
        ))  # fmt: skip
        if saved[-1].path is not None:
            print(f"csv: {saved[-1].path}")
    if args.plot:
        saved.append(outputs.save_and_tell(
            args.plot, "--plot", lambda p: plot_summary(p, summary, group_by), ".png"
        ))  # fmt: skip
        if saved[-1].path is not None:
            print(f"plot: {saved[-1].path}")
    return EXIT_OK if all(s.ok for s in saved) else EXIT_FAILED


def register(sub) -> None:
    """Add the ``batch`` and ``report`` subcommands to ``hrm-opt``'s subparsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned. Calling this twice is harmless.
    """
    if "batch" in sub.choices:
        return
    b = sub.add_parser(
        "batch",
        help="solve problems x methods x options x seeds into an SQLite database (resumable)",
        description=(
            "Solve the cross product of problems, methods, option values and seeds, one "
            "worker process per run, storing each run in SQLite as it finishes. Running the "
            "same command again skips the runs already stored."
        ),
    )
    b.add_argument(
        "problems",
        nargs="+",
        metavar="PROBLEM",
        help="problem file, folder of *.toml files (not recursive), or family:KIND?n=..",
    )
    b.add_argument("--methods", required=True, help="comma-separated method names")
    b.add_argument(
        "--param",
        action="append",
        metavar="[METHOD.]KEY=V1,V2",
        help="method option values to sweep (repeatable); bool, int, float or string",
    )
    b.add_argument(
        "--seeds", default=None, help="seeds: 0..9 (inclusive), 0,3,5 (default each problem's)"
    )
    b.add_argument("--db", required=True, metavar="FILE.sqlite", help="results database")
    b.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help=f"worker processes at a time (default the CPU count, {os.cpu_count()})",
    )
    b.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on a Dask scheduler (tcp://host:8786) or 'local' for a LocalCluster",
    )
    b.add_argument(
        "--timeout",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="wall-clock limit per run, worker start-up included [s]",
    )
    b.add_argument("--retry-errors", action="store_true", help="run again the runs stored as error")
    b.add_argument(
        "--prebuild",
        action="store_true",
        help="build the optimisers' functions into the disk cache before the workers start",
    )
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_cmd_batch)

    r = sub.add_parser("report", help="compare the runs of a batch database")
    r.add_argument("db", metavar="DB.sqlite", help="results database of hrm-opt batch")
    r.add_argument(
        "--group-by",
        default="method,options",
        help=f"comma-separated columns of {', '.join(GROUP_KEYS)} (default method,options)",
    )
    r.add_argument(
        "--read-only",
        action="store_true",
        help="open the database immutable: nothing is written, not even SQLite's side files "
        "(read-only media); runs a running batch has not checkpointed yet are not seen",
    )
    r.add_argument("--csv", metavar="FILE", help="write the table as CSV")
    r.add_argument("--plot", metavar="FILE.png", help="draw the table as bars")
    r.set_defaults(func=_cmd_report)
