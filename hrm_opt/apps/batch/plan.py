"""Batch runs: problems x methods x option values x seeds, stored durably, and reports.

``hrm-opt batch PROBLEMS... --methods geometric,sqp --seeds 0..9 --db results.sqlite``
solves the cross product of

* problems: files, folders (their ``*.toml`` files, not recursively) and family specs
  (``family:cylinders?n=50&gap=1.1..1.6&seed=0``, see :mod:`hrm_opt.problem.families`);
* methods (``--methods``, comma-separated; a method that does not apply to a problem's
  task kind — a scan method on a traverse — is skipped for that problem);
* option values (``--param key=v1,v2`` for every method, ``--param sqp.key=v1,v2`` for
  one; values are read as bool, int, float or string, in that order, and set on top of
  the problem's ``[methods.<method>]`` table);
* seeds (``--seeds 0..9`` inclusive, ``0,3,5`` or both; default each problem's own).

Each run has a stable id (:func:`run_id`) and is solved in its own worker process
(:mod:`hrm_opt.apps.batch.executors`): locally (``--workers N``) or on Dask (``--dask ADDRESS`` or
``--dask local``). Results go to SQLite (:mod:`hrm_opt.apps.batch.store`) as each run finishes,
from this process only; re-running the same command skips the runs already stored, so
an interrupted batch is resumed by running it again.

``hrm-opt report results.sqlite --group-by method,problem`` prints the runs, success
rate, medians and 95th percentiles of path length, clearance and solve time per group,
and writes them as CSV (``--csv``) or bars (``--plot``).
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import logging
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrm_opt._version import __version__
from hrm_opt.apps.batch.store import ResultStore, RunRecord, check_store
from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.registry import get_method

__all__ = [
    "RunSpec",
    "Param",
    "BatchProblem",
    "BatchPlan",
    "BatchOptions",
    "BatchReport",
    "GroupSummary",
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
    "register",
    "GROUP_KEYS",
]

log = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

#: Columns ``hrm-opt report --group-by`` accepts.
GROUP_KEYS = ("method", "problem", "options", "seed", "host")

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


# ---------------------------------------------------------------- run ids and specs
def _options_json(options: dict) -> str:
    return json.dumps(options, sort_keys=True, separators=(",", ":"))


def run_id(
    problem_hash: str, method: str, options: dict, seed: int, version: str = __version__
) -> str:
    """The stable id of a run: SHA-256 (hex) of its problem, method, options, seed, version.

    Parameters
    ----------
    problem_hash : str
        :attr:`Problem.content_hash` (SHA-256 of the TOML text and of the URDF and
        meshes it references).
    method : str
    options : dict
        The options the batch sets (hashed as sorted, compact JSON).
    seed : int
    version : str
        hrm_opt version (default the installed one): a new version runs everything anew.
    """
    key = json.dumps(
        [problem_hash, method, _options_json(options), int(seed), version],
        separators=(",", ":"),
    )
    return hashlib.sha256(key.encode()).hexdigest()


@dataclass(frozen=True)
class BatchProblem:
    """A problem of a batch and where relative paths in it resolve.

    Attributes
    ----------
    problem : Problem
    base_dir : str or None
        Folder of the problem file (None for generated problems).
    """

    problem: object
    base_dir: str | None = None

    @property
    def default_seed(self) -> int:
        """The seed :func:`hrm_opt.methods.solve` would use: the reference's, else 0."""
        ref = getattr(self.problem.task, "reference", None)
        return int(getattr(ref, "seed", 0) or 0)


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch.

    Attributes
    ----------
    id : str
        :func:`run_id` of the run.
    problem : str
        Problem name.
    source : str
        Problem file, or family member (``family:cylinders#3``).
    problem_hash : str
    text : str
        The problem's TOML text (what the worker parses).
    base_dir : str or None
        Folder relative paths in the problem resolve against.
    method : str
    options : dict
        Options set on top of the problem's ``[methods.<method>]`` table.
    seed : int
    method_module : str
        Module that registered the method; the worker imports it first, so methods
        registered outside the package run in workers too.
    """

    id: str
    problem: str
    source: str
    problem_hash: str
    text: str
    base_dir: str | None
    method: str
    options: dict
    seed: int
    method_module: str = ""

    def to_worker(self) -> dict:
        """The JSON-ready spec a worker process reads (see :mod:`hrm_opt.apps.batch.executors`)."""
        return {
            "run_id": self.id,
            "problem": self.problem,
            "source": self.source,
            "text": self.text,
            "base_dir": self.base_dir,
            "method": self.method,
            "options": self.options,
            "seed": self.seed,
            "method_module": self.method_module,
        }


# ---------------------------------------------------------------- parsing the command line
def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0..9"`` (inclusive), ``"0,3,5"`` or a mix (``"0..3,7"``).

    Returns
    -------
    list of int
        In the given order, duplicates dropped.

    Raises
    ------
    BadInputError
        Empty items, negative seeds, reversed ranges or anything not an integer.
    """
    seeds: list[int] = []
    for item in text.split(","):
        item = item.strip()
        lo, sep, hi = item.partition("..")
        try:
            if not re.fullmatch(r"\d+", lo) or (sep and not re.fullmatch(r"\d+", hi)):
                raise ValueError
            a, b = int(lo), int(hi) if sep else int(lo)
            if b < a:
                raise ValueError
        except ValueError:
            raise BadInputError(
                f"bad seeds {text!r}: give non-negative integers and ranges, e.g. 0..9 or 0,3,5",
                field="--seeds",
            ) from None
        seeds.extend(s for s in range(a, b + 1) if s not in seeds)
    return seeds


def parse_value(text: str):
    """An option value from the command line: bool (true/false), int, float or string.

    Raises
    ------
    BadInputError
        Empty or non-finite numbers (``nan``, ``inf``).
    """
    t = text.strip()
    if not t:
        raise BadInputError("empty value", field="--param")
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        return int(t)
    except ValueError:
        pass
    try:
        value = float(t)
    except ValueError:
        return t
    if not math.isfinite(value):
        raise BadInputError(f"value {t!r} is not a finite number", field="--param")
    return value


@dataclass(frozen=True)
class Param:
    """Values of one method option swept by a batch.

    Attributes
    ----------
    key : str
        Option name.
    values : tuple
        Values to try, in order.
    method : str or None
        The method the option is for, or None for every method.
    """

    key: str
    values: tuple
    method: str | None = None

    @property
    def name(self) -> str:
        return f"{self.method}.{self.key}" if self.method else self.key


def parse_params(items: Iterable[str]) -> list[Param]:
    """``--param`` arguments (``key=v1,v2`` or ``method.key=v1,v2``) as :class:`Param`.

    Raises
    ------
    BadInputError
        Missing ``=``, bad names, empty values or the same option given twice.
    """
    out: list[Param] = []
    seen: set[str] = set()
    for item in items:
        name, eq, values = item.partition("=")
        name = name.strip()
        method, dot, key = name.rpartition(".")
        if not eq or not _NAME.match(key) or (dot and not _NAME.match(method)):
            raise BadInputError(
                f"bad --param {item!r}: write key=v1,v2 or method.key=v1,v2", field="--param"
            )
        try:
            vals = tuple(parse_value(v) for v in values.split(","))
        except BadInputError as exc:
            raise BadInputError(f"bad --param {item!r}: {exc.reason}", field="--param") from None
        if name in seen:
            raise BadInputError(f"option {name!r} given twice", field="--param")
        seen.add(name)
        unique = tuple(v for i, v in enumerate(vals) if v not in vals[:i])
        out.append(Param(key, unique, method or None))
    return out


def collect_problems(items: Sequence[str]) -> list[BatchProblem]:
    """Load problem files, the ``*.toml`` files of folders (not recursively) and families.

    Raises
    ------
    BadInputError
        A missing or malformed file, an empty folder, a bad family spec.
    """
    from hrm_opt.problem.families import family_texts
    from hrm_opt.problem.problem import load_problem, parse_problem

    out: list[BatchProblem] = []
    for item in items:
        if item.startswith("family:"):
            for src, text in family_texts(item):
                out.append(BatchProblem(parse_problem(text, source=src)))
            continue
        path = Path(item)
        if path.is_dir():
            files = sorted(p for p in path.glob("*.toml") if p.is_file())
            if not files:
                raise BadInputError("folder holds no *.toml problem files", source=item)
        else:
            files = [path]
        for f in files:
            out.append(BatchProblem(load_problem(f), str(f.resolve().parent)))
    return out


# ---------------------------------------------------------------- planning a batch
@dataclass
class BatchPlan:
    """The runs of a batch.

    Attributes
    ----------
    runs : list of RunSpec
        The cross product, problem-major, duplicates (same run id) dropped.
    inapplicable : list of (str, str)
        ``(problem, method)`` pairs skipped because the method does not apply to the
        problem's task kind.
    duplicates : int
        Runs dropped as duplicates (the same problem given twice, ...).
    """

    runs: list[RunSpec] = field(default_factory=list)
    inapplicable: list[tuple[str, str]] = field(default_factory=list)
    duplicates: int = 0


def _option_class(kind: str, method: str):

    return get_method(method, kind).options


def _check_options(bp: BatchProblem, method: str, combo: dict) -> dict:
    """Validate the options of a run up front; returns them typed as the method reads them."""
    from hrm_opt.methods import parse_options

    cls = _option_class(bp.problem.task.kind, method)
    merged = {**bp.problem.method_options(method), **combo}
    try:
        opts = parse_options(cls, merged, f"methods.{method}")
    except BadInputError as exc:  # blame --param or the problem's own table
        key = (exc.field or "").rpartition(".")[2]
        src = "--param" if key in combo else bp.problem.source
        raise BadInputError(exc.reason, source=src, field=exc.field) from None
    return {k: getattr(opts, k) for k in combo}


def plan_batch(
    problems: Sequence[BatchProblem],
    methods: Sequence[str],
    seeds: Sequence[int] | None = None,
    params: Sequence[Param] = (),
) -> BatchPlan:
    """The cross product of problems, methods, option values and seeds.

    Parameters
    ----------
    problems : sequence of BatchProblem
    methods : sequence of str
        Method names (each must be a known method of some task kind).
    seeds : sequence of int, optional
        Default: each problem's own seed (that of its reference).
    params : sequence of Param
        Options swept for every method (``method=None``) or one method.

    Returns
    -------
    BatchPlan

    Raises
    ------
    BadInputError
        Unknown methods, a parameter for a method not in ``methods``, the same option
        set for every method and for one, or options a method does not take.
    """
    from hrm_opt.methods import available_methods

    known = available_methods("all")
    methods = list(dict.fromkeys(methods))
    if not methods:
        raise BadInputError("give at least one method", field="--methods")
    for m in methods:
        if m not in known:
            raise BadInputError(
                f"unknown method {m!r}; valid: {', '.join(known)}", field="--methods"
            )
    for p in params:
        if p.method is not None and p.method not in methods:
            raise BadInputError(
                f"{p.name}: method {p.method!r} is not in --methods ({', '.join(methods)})",
                field="--param",
            )
        if p.method is not None and any(q.method is None and q.key == p.key for q in params):
            raise BadInputError(
                f"{p.key} is set for every method and for {p.method}; give one", field="--param"
            )
    plan = BatchPlan()
    seen: set[str] = set()
    for bp in problems:
        prob = bp.problem
        kind = prob.task.kind
        for m in methods:
            if m not in available_methods(kind):
                plan.inapplicable.append((prob.name, m))
                continue
            mine = [p for p in params if p.method in (None, m)]
            combos = itertools.product(*(p.values for p in mine))
            for combo in combos:
                opts = _check_options(bp, m, {p.key: v for p, v in zip(mine, combo, strict=True)})
                for s in seeds if seeds is not None else [bp.default_seed]:
                    rid = run_id(prob.content_hash, m, opts, s)
                    if rid in seen:
                        plan.duplicates += 1
                        continue
                    seen.add(rid)
                    plan.runs.append(
                        RunSpec(
                            id=rid,
                            problem=prob.name,
                            source=prob.source,
                            problem_hash=prob.content_hash,
                            text=prob.text,
                            base_dir=bp.base_dir,
                            method=m,
                            options=opts,
                            seed=int(s),
                            method_module=get_method(m, kind).module,
                        )
                    )
    return plan


# ---------------------------------------------------------------- running a batch
@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs.

    Attributes
    ----------
    workers : int or None
        Worker processes at a time (local pool or ``--dask local``). Default
        ``os.cpu_count()``.
    dask : str or None
        Dask scheduler address, ``"local"`` for a ``LocalCluster``, or None for the local
        process pool.
    timeout_s : float or None
        Wall-clock limit per run, worker start-up included [s]; a run over it is stored
        as ``error`` ("timed out after ... s"). Default None (no limit).
    retry_errors : bool
        Run again the runs stored with status ``error`` (and replace their rows).
    """

    workers: int | None = None
    dask: str | None = None
    timeout_s: float | None = None
    retry_errors: bool = False

    def __post_init__(self) -> None:
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise BadInputError(
                f"must be a positive integer, got {self.workers!r}", field="workers"
            )
        if self.timeout_s is not None and not (
            math.isfinite(self.timeout_s) and self.timeout_s > 0
        ):
            raise BadInputError(
                f"must be a positive number of seconds, got {self.timeout_s!r}", field="timeout_s"
            )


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


def run_batch(
    runs: Sequence[RunSpec],
    db: str | Path | ResultStore,
    options: BatchOptions | None = None,
    *,
    executor=None,
    on_start: Callable[[int, int], None] | None = None,
    progress: Callable[[RunRecord], None] | None = None,
) -> BatchReport:
    """Run what is not stored yet and store each run as it finishes.

    Parameters
    ----------
    runs : sequence of RunSpec
        From :func:`plan_batch`.
    db : str, Path or ResultStore
        The results database (created when missing).
    options : BatchOptions, optional
    executor : Executor, optional
        Use this executor instead of making one from ``options`` (it is not closed).
    on_start : callable, optional
        Called with ``(runs to do, runs skipped)`` once the pending runs are known.
    progress : callable, optional
        Called with each :class:`RunRecord` after it is stored.

    Returns
    -------
    BatchReport

    Raises
    ------
    BadInputError
        A refused database (see :func:`hrm_opt.apps.batch.store.check_store`) or an unreachable
        Dask scheduler, before anything is stored.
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
    own_executor = executor is None and bool(pending)
    if own_executor:
        executor = make_executor(options.dask, options.workers, options.timeout_s)
    if executor is not None:
        report.executor, report.workers = executor.name, executor.workers
    try:
        store = ResultStore(db) if own_store else db
        try:
            if on_start is not None:
                on_start(len(pending), report.skipped)
            by_id = {r.id: r for r in pending}
            t0 = time.perf_counter()
            if pending:
                stream = executor.run([r.to_worker() for r in pending])
                try:
                    for outcome in stream:
                        rec = _record(by_id[outcome["run_id"]], outcome)
                        if store.add(rec, replace_error=options.retry_errors):
                            report.stored += 1
                        stored[rec.id] = rec.status
                        if progress is not None:
                            progress(rec)
                finally:
                    stream.close()
            report.elapsed_s = time.perf_counter() - t0
        finally:
            if own_store:
                store.close()
    finally:
        if own_executor:
            executor.close()
    for r in runs:
        s = stored.get(r.id)
        if s is not None:
            report.statuses[s] = report.statuses.get(s, 0) + 1
    return report


# ---------------------------------------------------------------- reports
@dataclass(frozen=True)
class GroupSummary:
    """One row of a batch report.

    Attributes
    ----------
    key : tuple of str
        Values of the group-by columns.
    runs, successes, errors : int
        Runs, certified successes and runs of status ``error`` in the group.
    success_rate : float
        successes / runs.
    path_length_m, path_length_p95_m : float
        Median and 95th percentile of the path length over the successes [m].
    min_clearance_m, min_clearance_p95_m : float
        Median and 95th percentile of the certified clearance over the successes [m].
    solve_time_s, solve_time_p95_s : float
        Median and 95th percentile of the solve time over the runs that did not end in
        ``error`` (a crashed or timed-out run has no solve time) [s].
    """

    key: tuple
    runs: int
    successes: int
    errors: int
    success_rate: float
    path_length_m: float
    path_length_p95_m: float
    min_clearance_m: float
    min_clearance_p95_m: float
    solve_time_s: float
    solve_time_p95_s: float


def _stats(values) -> tuple[float, float]:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return math.nan, math.nan
    return float(np.median(v)), float(np.percentile(v, 95))


def _options_label(options_json: str) -> str:
    opts = json.loads(options_json or "{}")
    return " ".join(f"{k}={v}" for k, v in sorted(opts.items())) or "-"


def _group_value(row: dict, key: str) -> str:
    if key == "options":
        return _options_label(row["options_json"])
    return str(row[key])


def summarize_rows(rows: Iterable[dict], group_by: Sequence[str] = ("method",)) -> list:
    """One :class:`GroupSummary` per group of stored runs, in order of first appearance.

    Parameters
    ----------
    rows : iterable of dict
        :meth:`ResultStore.rows`.
    group_by : sequence of str
        Columns of :data:`GROUP_KEYS`.
    """
    bad = [k for k in group_by if k not in GROUP_KEYS]
    if bad or not group_by:
        raise BadInputError(
            f"cannot group by {bad[0] if bad else 'nothing'!r}; valid: {', '.join(GROUP_KEYS)}",
            field="--group-by",
        )
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(_group_value(row, k) for k in group_by), []).append(row)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if r["status"] == "success"]
        errors = sum(r["status"] == "error" for r in rs)
        length = _stats(r["path_length_m"] for r in ok)
        clear = _stats(r["min_clearance_m"] for r in ok)
        times = _stats(r["solve_time_s"] for r in rs if r["status"] != "error")
        out.append(
            GroupSummary(
                key,
                len(rs),
                len(ok),
                errors,
                len(ok) / len(rs),
                *length,
                *clear,
                *times,
            )
        )
    return out


def _fmt(x: float, scale: float, digits: int) -> str:
    return "-" if not math.isfinite(x) else f"{x * scale:.{digits}f}"


def format_summary(rows: Sequence[GroupSummary], group_by: Sequence[str]) -> str:
    """A fixed-width table of :func:`summarize_rows` (lengths in mm, times in ms)."""
    head = [*group_by, "runs", "success", "errors", "length mm", "p95", "clear mm", "p95",
            "time ms", "p95"]  # fmt: skip
    body = [
        [
            *r.key,
            str(r.runs),
            f"{100 * r.success_rate:.1f}%",
            str(r.errors),
            _fmt(r.path_length_m, 1e3, 1),
            _fmt(r.path_length_p95_m, 1e3, 1),
            _fmt(r.min_clearance_m, 1e3, 2),
            _fmt(r.min_clearance_p95_m, 1e3, 2),
            _fmt(r.solve_time_s, 1e3, 1),
            _fmt(r.solve_time_p95_s, 1e3, 1),
        ]
        for r in rows
    ]
    n = len(group_by)
    widths = [max(len(c[i]) for c in [head, *body]) for i in range(len(head))]

    def line(cells):
        return "  ".join(
            c.ljust(w) if i < n else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    text = [line(head), "-" * len(line(head))] + [line(c) for c in body]
    return "\n".join(text)


_CSV_COLUMNS = (
    "runs",
    "successes",
    "errors",
    "success_rate",
    "path_length_m",
    "path_length_p95_m",
    "min_clearance_m",
    "min_clearance_p95_m",
    "solve_time_s",
    "solve_time_p95_s",
)


def write_csv(path: str | Path, rows: Sequence[GroupSummary], group_by: Sequence[str]) -> None:
    """Write :func:`summarize_rows` as CSV: the group columns, then SI-unit figures
    (medians as ``path_length_m`` etc., 95th percentiles as ``*_p95_*``; NaN empty)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*group_by, *_CSV_COLUMNS])
        for r in rows:
            vals = [getattr(r, c) for c in _CSV_COLUMNS]
            vals = ["" if isinstance(v, float) and not math.isfinite(v) else v for v in vals]
            w.writerow([*r.key, *vals])


def plot_summary(path: str | Path, rows: Sequence[GroupSummary], group_by: Sequence[str]) -> None:
    """Bars per group: success rate [%], median path length [mm] and median solve time [s],
    the latter two with a whisker up to the 95th percentile (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ["\n".join(r.key) for r in rows]
    x = np.arange(len(rows))
    fig, axes = plt.subplots(1, 3, figsize=(max(9.0, 1.0 + 1.1 * len(rows) * 3), 4.2))
    panels = [
        ("success rate [%]", [100 * r.success_rate for r in rows], None),
        (
            "path length [mm] (successes)",
            [1e3 * r.path_length_m for r in rows],
            [1e3 * r.path_length_p95_m for r in rows],
        ),
        ("solve time [s]", [r.solve_time_s for r in rows], [r.solve_time_p95_s for r in rows]),
    ]
    for ax, (title, med, p95) in zip(axes, panels, strict=True):
        med = np.nan_to_num(np.asarray(med, float))
        yerr = None
        if p95 is not None:
            up = np.nan_to_num(np.asarray(p95, float)) - med
            yerr = [np.zeros_like(up), np.clip(up, 0, None)]
        ax.bar(x, med, yerr=yerr, capsize=3, color="tab:blue")
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"grouped by {', '.join(group_by)}; whiskers to the 95th percentile", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- command line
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
    """``(on_start, progress, close)`` callbacks drawing a tqdm bar on stderr."""
    state: dict = {"bar": None, "ok": 0, "failed": 0, "error": 0}
    if quiet:
        return None, None, lambda: None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None, None, lambda: None

    def on_start(todo: int, skipped: int) -> None:
        if todo:
            desc = f"batch ({skipped} stored before)" if skipped else "batch"
            state["bar"] = tqdm(total=todo, desc=desc, unit="run", file=sys.stderr, smoothing=0.1)

    def progress(rec: RunRecord) -> None:
        key = {"success": "ok", "error": "error"}.get(rec.status, "failed")
        state[key] += 1
        bar = state["bar"]
        bar.set_postfix_str(
            f"ok {state['ok']}, failed {state['failed']}, error {state['error']}", refresh=False
        )
        bar.update()

    def close() -> None:
        if state["bar"] is not None:
            state["bar"].close()

    return on_start, progress, close


def _cmd_batch(args) -> int:
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    params = parse_params(args.param or [])
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    options = BatchOptions(
        workers=args.workers, dask=args.dask, timeout_s=args.timeout, retry_errors=args.retry_errors
    )
    check_store(args.db)
    problems = collect_problems(args.problems)
    plan = plan_batch(problems, methods, seeds, params)
    if not plan.runs:
        pairs = ", ".join(f"{m} on {p}" for p, m in plan.inapplicable[:3])
        raise BadInputError(
            f"nothing to run: the methods do not apply ({pairs})", field="--methods"
        )
    on_start, progress, close = _progress_bar(args.quiet)
    try:
        report = run_batch(plan.runs, args.db, options, on_start=on_start, progress=progress)
    finally:
        close()
    counts = ", ".join(f"{k} {v}" for k, v in sorted(report.statuses.items()))
    ran = (
        f"{report.stored} run now in {report.elapsed_s:.1f} s on {report.workers} "
        f"{report.executor} workers, {report.throughput:.2f} runs/s"
        if report.executor
        else "0 run now"
    )
    print(
        f"batch: {report.total} runs ({report.skipped} already stored, {ran}); {counts}; "
        f"results in {args.db}"
    )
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
    with ResultStore(args.db, readonly=True) as store:
        rows = store.rows()
    if not rows:
        print(f"{args.db}: no runs stored")
        return EXIT_OK
    summary = summarize_rows(rows, group_by)
    print(format_summary(summary, group_by))
    print("(length and clearance over the successes, solve time over the runs not ending in error)")
    if args.csv:
        write_csv(args.csv, summary, group_by)
        print(f"csv: {args.csv}")
    if args.plot:
        plot_summary(args.plot, summary, group_by)
        print(f"plot: {args.plot}")
    return EXIT_OK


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
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_cmd_batch)

    r = sub.add_parser("report", help="compare the runs of a batch database")
    r.add_argument("db", metavar="DB.sqlite", help="results database of hrm-opt batch")
    r.add_argument(
        "--group-by",
        default="method,options",
        help=f"comma-separated columns of {', '.join(GROUP_KEYS)} (default method,options)",
    )
    r.add_argument("--csv", metavar="FILE", help="write the table as CSV")
    r.add_argument("--plot", metavar="FILE.png", help="draw the table as bars")
    r.set_defaults(func=_cmd_report)
