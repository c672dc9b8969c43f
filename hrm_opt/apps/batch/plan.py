"""Planning a batch: run ids, run specs, command-line values, the cross product.

A batch is the cross product of

* problems: files, folders (their ``*.toml`` files, not recursively) and family specs
  (``family:cylinders?n=50&gap=1.1..1.6&seed=0``, see :mod:`hrm_opt.problem.families`),
  loaded by :func:`collect_problems`;
* methods (``--methods``, comma-separated; a method that does not apply to a problem's
  task kind — a scan method on a traverse — is skipped for that problem);
* option values (``--param key=v1,v2`` for every method, ``--param sqp.key=v1,v2`` for
  one, read by :func:`parse_params`; values are read as bool, int, float or string, in
  that order, and set on top of the problem's ``[methods.<method>]`` table);
* seeds (``--seeds 0..9`` inclusive, ``0,3,5`` or both, read by :func:`parse_seeds`;
  default each problem's own).

:func:`plan_batch` checks the methods and options up front and returns the runs as
:class:`RunSpec`, each with a stable id (:func:`run_id`); :mod:`hrm_opt.apps.batch.run`
runs them.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hrm_opt._version import __version__
from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.registry import get_method
from hrm_opt.ranges import SEED_MAX

__all__ = [
    "RunSpec",
    "Param",
    "BatchProblem",
    "BatchPlan",
    "run_id",
    "parse_seeds",
    "parse_params",
    "parse_value",
    "collect_problems",
    "plan_batch",
]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: Most seeds one ``--seeds`` may name (every seed is a run of every problem and method).
MAX_SEEDS = 100_000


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
        Empty items, negative seeds, seeds above ``2**32 - 1``, reversed ranges, more than
        :data:`MAX_SEEDS` seeds, or anything not an integer.
    """
    seeds: dict[int, None] = {}
    for item in text.split(","):
        item = item.strip()
        lo, sep, hi = item.partition("..")
        if not re.fullmatch(r"\d{1,20}", lo) or (sep and not re.fullmatch(r"\d{1,20}", hi)):
            raise BadInputError(
                f"bad seeds {text!r}: give non-negative integers and ranges, e.g. 0..9 or 0,3,5",
                field="--seeds",
            )
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise BadInputError(
                f"bad seeds {text!r}: the range {item} is reversed", field="--seeds"
            )
        if b > SEED_MAX:
            raise BadInputError(
                f"bad seeds {text!r}: seeds are 0 .. {SEED_MAX} (2**32 - 1), got {b}",
                field="--seeds",
            )
        if len(seeds) + (b - a + 1) > MAX_SEEDS:
            raise BadInputError(f"bad seeds {text!r}: more than {MAX_SEEDS} seeds", field="--seeds")
        seeds.update(dict.fromkeys(range(a, b + 1)))
    return list(seeds)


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


def collect_problems(
    items: Sequence[str], progress: Callable[[str, int, int], None] | None = None
) -> list[BatchProblem]:
    """Load problem files, the ``*.toml`` files of folders (not recursively) and families.

    Parameters
    ----------
    items : sequence of str
    progress : callable, optional
        ``progress("generating <item>", done, total)`` after each member of a family is
        parsed (a family of thousands takes minutes; the command line shows it).

    Raises
    ------
    BadInputError
        A missing or malformed file, an empty folder, a bad family spec (checked, size and
        seeds included, before any member is generated).
    """
    from hrm_opt.problem.families import family_problems, parse_family
    from hrm_opt.problem.problem import load_problem

    specs = {item: parse_family(item) for item in items if item.startswith("family:")}
    out: list[BatchProblem] = []
    for item in items:
        if item in specs:

            def step(done: int, total: int, item=item) -> None:
                if progress is not None:
                    progress(f"generating {item}", done, total)

            out.extend(BatchProblem(p) for p in family_problems(specs[item], step))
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
    """Validate the options of a run up front (the ranges the options class declares);
    returns them typed as the method reads them."""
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


def _check_problem(bp: BatchProblem, methods: Sequence[str]) -> None:
    """What :func:`hrm_opt.methods.preflight.preflight` checks of a problem, once per problem:
    its ``[methods.*]`` tables, its seed, and its start for the methods that need a free one."""
    from hrm_opt.methods.preflight import check_method_tables, check_seed, check_start

    prob = bp.problem
    check_method_tables(prob)
    check_seed(bp.default_seed, "task.reference.seed", prob.source)
    if any(get_method(m, prob.task.kind).needs_free_start for m in methods):
        check_start(prob)


def plan_batch(
    problems: Sequence[BatchProblem],
    methods: Sequence[str],
    seeds: Sequence[int] | None = None,
    params: Sequence[Param] = (),
    progress: Callable[[str, int, int], None] | None = None,
) -> BatchPlan:
    """The cross product of problems, methods, option values and seeds.

    Every problem is checked as :func:`hrm_opt.methods.preflight.preflight` checks it
    before a solve (its method tables, seed and start), so a batch refuses bad input
    before its first run.

    Parameters
    ----------
    problems : sequence of BatchProblem
    methods : sequence of str
        Method names (each must be a known method of some task kind).
    seeds : sequence of int, optional
        Default: each problem's own seed (that of its reference).
    params : sequence of Param
        Options swept for every method (``method=None``) or one method.
    progress : callable, optional
        ``progress("checking the problems", done, total)`` after each problem.

    Returns
    -------
    BatchPlan

    Raises
    ------
    BadInputError
        Unknown methods, a parameter for a method not in ``methods``, the same option
        set for every method and for one, options a method does not take, or a problem
        that :func:`hrm_opt.methods.preflight.preflight` would refuse.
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
    for i, bp in enumerate(problems):
        prob = bp.problem
        kind = prob.task.kind
        _check_problem(bp, [m for m in methods if m in available_methods(kind)])
        if progress is not None:
            progress("checking the problems", i + 1, len(problems))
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
