"""Running a batch: what runs, how, and what it did.

Each run of a plan (:func:`hrm_opt.apps.batch.plan.plan_batch`) is solved in its own
worker process (:mod:`hrm_opt.apps.batch.executors`): locally (``workers``) or on Dask
(``dask``, an address or ``"local"``). :func:`run_batch` stores each result in SQLite
(:mod:`hrm_opt.apps.batch.store`) as it finishes, from this process only; running the
same plan again skips the runs already stored, so an interrupted batch is resumed by
running it again. Each run is claimed in the database just before it starts, so two
batches of one plan on one database share the work instead of doing it twice, and a
run claimed by a batch that died is taken over.

Nothing here prints or draws progress: :func:`run_batch` reports through its optional
``on_start`` and ``progress`` callbacks (:mod:`hrm_opt.apps.batch.cli` draws them as a
progress bar).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hrm_opt.apps.batch.plan import RunSpec
from hrm_opt.apps.batch.store import ResultStore, RunRecord, check_store
from hrm_opt.ranges import MAX_TIME_LIMIT, check_ranges, option

__all__ = ["BatchOptions", "BatchReport", "run_batch", "prebuild"]


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs.

    Attributes
    ----------
    workers : int or None
        Worker processes at a time (local pool or ``--dask local``). Default
        ``os.cpu_count()``; range [1, 4096].
    dask : str or None
        Dask scheduler address, ``"local"`` for a ``LocalCluster``, or None for the local
        process pool.
    timeout_s : float or None
        Wall-clock limit per run, worker start-up included [s]; a run over it is stored
        as ``error`` ("timed out after ... s"). Default None (no limit); range
        (0, 86400] s.
    retry_errors : bool
        Run again the runs stored with status ``error`` (and replace their rows).
    """

    workers: int | None = option(None, ge=1, le=4096, kind=int)
    dask: str | None = option(None, kind=str)
    timeout_s: float | None = option(None, gt=0.0, le=MAX_TIME_LIMIT, unit="s", kind=float)
    retry_errors: bool = option(False)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class BatchReport:
    """What a batch did.

    Attributes
    ----------
    total : int
        Runs in the plan.
    skipped : int
        Runs already stored (not run again).
    stored : int
        Runs run and stored by this call.
    by_others : int
        Runs of the plan that were still to do when this call started and that other
        batch processes on the same database ran meanwhile (not run here).
    todo : int
        Runs of the plan not stored when this call returned (0 unless interrupted).
    statuses : dict
        ``{status: count}`` over every run of the plan (stored before or now).
    elapsed_s : float
        Wall-clock time of the runs [s].
    executor : str
        ``"local"`` or ``"dask"`` (empty when nothing had to run); ``workers`` the runs
        in flight at a time.
    """

    total: int = 0
    skipped: int = 0
    stored: int = 0
    by_others: int = 0
    todo: int = 0
    statuses: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    executor: str = ""
    workers: int = 0

    @property
    def errors(self) -> int:
        """Runs of the plan stored with status ``error``."""
        return int(self.statuses.get("error", 0))

    @property
    def throughput(self) -> float:
        """Runs stored per second of wall-clock time [1/s]."""
        return self.stored / self.elapsed_s if self.elapsed_s > 0 else math.nan


def _record(spec: RunSpec, outcome: dict) -> RunRecord:
    return RunRecord(
        id=spec.id,
        problem=spec.problem,
        problem_source=spec.source,
        problem_hash=spec.problem_hash,
        method=spec.method,
        options=spec.options,
        seed=spec.seed,
        result=outcome["result"],
        host=str(outcome.get("host", "")),
        versions=outcome.get("versions") or {},
        started_at=str(outcome.get("started_at", "")),
        finished_at=str(outcome.get("finished_at", "")),
        wall_time_s=float(outcome.get("wall_time_s", math.nan)),
    )


def prebuild(runs: Sequence[RunSpec], progress: Callable[[str, float], None] | None = None) -> dict:
    """Fill the disk cache before the workers start (``hrm-opt batch --prebuild``).

    For every distinct (problem, method, options) of ``runs`` whose method has a
    ``prebuild`` hook (:attr:`hrm_opt.methods.registry.Method.prebuild`: ``nlp``, ``sqp``),
    the hook builds - or loads, when another batch built it before - that method's
    functions, in this process and one after the other, so the worker processes only
    load them (:mod:`hrm_opt.cache`; a worker whose run needs another node count builds
    that one itself, once for every later run). Workers of a remote Dask cluster share it
    only through a common ``HRM_OPT_CACHE_DIR``.

    Parameters
    ----------
    runs : sequence of RunSpec
    progress : callable, optional
        ``progress(label, seconds)`` after each one.

    Returns
    -------
    dict
        ``{"pairs": n, "built_s": seconds spent building, "elapsed_s": wall time}``.
    """
    import importlib
    import time
    from pathlib import Path

    from hrm_opt.methods.options import parse_options
    from hrm_opt.methods.registry import get_method
    from hrm_opt.problem.problem import parse_problem

    t0 = time.perf_counter()
    seen, built, pairs = set(), 0.0, 0
    for r in runs:
        key = (r.problem_hash, r.method, json.dumps(r.options, sort_keys=True, default=str))
        if key in seen:
            continue
        seen.add(key)
        if r.method_module:
            importlib.import_module(r.method_module)
        base = Path(r.base_dir) if r.base_dir else None
        problem = parse_problem(r.text, source=r.source, base_dir=base)
        entry = get_method(r.method, problem.task.kind)
        if entry.prebuild is None:
            continue
        options = {**problem.method_options(r.method), **(r.options or {})}
        opts = parse_options(entry.options, options, f"methods.{r.method}")
        try:
            dt = float(entry.prebuild(problem, opts, r.seed))
        except Exception:  # the run itself will report what is wrong
            dt = 0.0
        built += dt
        pairs += 1
        if progress is not None:
            progress(f"{r.method} on {r.problem}", dt)
    return {"pairs": pairs, "built_s": built, "elapsed_s": time.perf_counter() - t0}


def run_batch(
    runs: Sequence[RunSpec],
    db: str | Path | ResultStore,
    options: BatchOptions | None = None,
    *,
    executor=None,
    on_start: Callable[[int, int], None] | None = None,
    progress: Callable[[RunRecord], None] | None = None,
    on_others: Callable[[int], None] | None = None,
    poll_s: float = 0.5,
) -> BatchReport:
    """Run what is not stored yet and store each run as it finishes.

    Each run is claimed in the database just before it starts
    (:meth:`~hrm_opt.apps.batch.store.ResultStore.claim`) and released when its result
    is stored, so several batches on one database share the work: a run stored or
    claimed by another live batch is not run here, and one claimed by a batch that died
    is taken over. When only runs claimed by others are left, this call waits for them
    (polling every ``poll_s`` seconds) and returns when the whole plan is stored.

    Parameters
    ----------
    runs : sequence of RunSpec
        From :func:`~hrm_opt.apps.batch.plan.plan_batch`.
    db : str, Path or ResultStore
        The results database (created when missing).
    options : BatchOptions, optional
    executor : Executor, optional
        Use this executor instead of making one from ``options`` (it is not closed).
    on_start : callable, optional
        Called with ``(runs to do, runs skipped)`` once the pending runs are known:
        ``on_start(todo: int, skipped: int)``, once, before the first run (also when
        there is nothing to do).
    progress : callable, optional
        Called with each :class:`RunRecord` after it is stored:
        ``progress(record: RunRecord)``, in the calling thread, in order of completion.
    on_others : callable, optional
        ``on_others(n)`` when ``n`` more runs of the plan are found stored by other
        batches.
    poll_s : float
        Seconds between looks at the database while waiting for other batches [s].

    Returns
    -------
    BatchReport

    Raises
    ------
    BadInputError
        A refused database (see :func:`hrm_opt.apps.batch.store.check_store`; with runs
        to do, also a read-only one) or an unreachable Dask scheduler, before anything
        is stored.

    Notes
    -----
    Nothing is printed; the callbacks are the only progress reporting (the
    ``hrm-opt batch`` progress bar is drawn by :mod:`hrm_opt.apps.batch.cli`). With
    nothing to do the database is only read (it may be read-only).
    """
    import time

    from hrm_opt.apps.batch.executors import make_executor

    options = options or BatchOptions()
    own_store = not isinstance(db, ResultStore)
    if own_store:
        # refuse a bad file, and learn what is stored, before connecting to a cluster
        if check_store(db):
            with ResultStore(db, readonly=True) as ro:
                stored = ro.statuses()
        else:
            stored = {}
    else:
        stored = db.statuses()
    redo = {"error"} if options.retry_errors else set()
    pending = [r for r in runs if r.id not in stored or stored[r.id] in redo]
    report = BatchReport(total=len(runs), skipped=len(runs) - len(pending))
    if not pending:
        if on_start is not None:
            on_start(0, report.skipped)
        _count(report, runs, stored)
        return report
    if own_store:
        check_store(db, writable=True)  # a read-only database: refused before any run
    own_executor = executor is None
    if own_executor:
        executor = make_executor(options.dask, options.workers, options.timeout_s)
    report.executor, report.workers = executor.name, executor.workers
    store = None
    try:
        store = ResultStore(db) if own_store else db
        if on_start is not None:
            on_start(len(pending), report.skipped)
        left = {r.id: r for r in pending}
        t0 = time.perf_counter()

        def others_did(ids) -> None:
            for run_id in ids:
                left.pop(run_id, None)
            report.by_others += len(ids)
            if ids and on_others is not None:
                on_others(len(ids))

        def claimed():  # consumed by the executor when a worker is free
            for run_id in list(left):
                if run_id not in left:
                    continue
                verdict = store.claim(
                    run_id, timeout_s=options.timeout_s, replace_error=options.retry_errors
                )
                if verdict == "claimed":
                    yield left[run_id].to_worker()
                elif verdict == "stored":
                    others_did([run_id])

        while left:
            stream = executor.run(claimed())
            try:
                for outcome in stream:
                    rec = _record(left[outcome["run_id"]], outcome)
                    if store.add(rec, replace_error=options.retry_errors):
                        report.stored += 1
                    else:  # stored meanwhile by a batch that took over a stale claim
                        report.by_others += 1
                    left.pop(rec.id, None)
                    if progress is not None:
                        progress(rec)
            finally:
                stream.close()
            if left:  # the rest is claimed by other batches: wait for them
                time.sleep(poll_s)
                now = store.statuses()
                others_did([i for i in left if i in now and now[i] not in redo])
        report.elapsed_s = time.perf_counter() - t0
        stored = store.statuses()
    finally:
        try:
            if own_executor:
                executor.close()
        finally:
            if store is not None:
                if own_store:
                    store.close()
                else:
                    store.release()
    _count(report, runs, stored)
    report.todo = sum(1 for r in runs if r.id not in stored)
    return report


def _count(report: BatchReport, runs: Sequence[RunSpec], stored: dict) -> None:
    for r in runs:
        s = stored.get(r.id)
        if s is not None:
            report.statuses[s] = report.statuses.get(s, 0) + 1
