"""Fuzzing the shipped problem files (issue 14.6).

Each case is a shipped problem's parsed TOML with one mutation - a key deleted or renamed,
a value's type swapped, NaN, inf, a huge, tiny, zero or negative number in a numeric field
(or in one element of a list), a list shortened or lengthened, or a ``[methods.<name>]``
table with a random option - written to a temporary file. Every case must end as

* a :class:`BadInputError` in one line naming the file (and the field), raised while the
  file loads or by :func:`~hrm_opt.methods.preflight.preflight` before any work, which the
  command line turns into exit status 2 with that one line; or
* a valid problem that, for some cases, is solved by a cheap method with a short time
  limit and ends in a status (``HRM_OPT_DEBUG=1`` of the suite re-raises an internal
  error, so a crash fails the case);

never another exception (a traceback), a warning from numpy (``RuntimeWarning`` is an
error here), a case over :data:`CASE_CAP_S` (a hang), or a change to a shipped file (their
hashes are compared after the run).

Two sizes: the default test runs :data:`FAST_EXAMPLES` random cases plus one sweep over
every numeric field of every shipped problem (each field gets one of the bad numbers, in
turn); the slow one runs :data:`SLOW_EXAMPLES` random cases and every bad number in every
numeric field, and solves more of the valid ones. Both report their case counts.
"""

from __future__ import annotations

import copy
import hashlib
import math
import re
import signal
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods import solve
from hrm_opt.methods.preflight import preflight
from hrm_opt.methods.registry import registered_methods
from hrm_opt.problem.problem import load_problem
from hrm_opt.problem.shipped import shipped_problem_path, shipped_problems
from hrm_opt.result import Status

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..conftest import ROOT

#: wall-clock cap of one case [s]: loading, checks and (for some) a solve
CASE_CAP_S = 30.0
FAST_EXAMPLES = 150
SLOW_EXAMPLES = 1500

#: numbers that break naive code: non-finite, overflowing, tiny, zero, negative
BAD_NUMBERS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 2**70, -1, 0, 1e-320, -0.5)
#: values of the wrong type
OTHER_TYPES = ("x", "", True, [], {}, [1.0, 2.0], {"a": 1})

PROBLEMS = {
    p.name: tomllib.loads(shipped_problem_path(p.name).read_text()) for p in shipped_problems()
}


# ---------------------------------------------------------------- a small TOML writer
def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else '"' + k.replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _is_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(data: dict, prefix: str = "") -> str:
    """TOML text of a parsed document (tables, arrays of tables, inline values)."""
    plain = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_tables(v)}
    out = [f"{_key(k)} = {_value(v)}" for k, v in plain.items()]
    for k, v in data.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, dict):
            out += ["", f"[{name}]", dumps(v, name)]
        elif _is_tables(v):
            for item in v:
                out += ["", f"[[{name}]]", dumps(item, name)]
    return "\n".join(out)


def test_the_writer_round_trips_every_shipped_problem():
    for name, data in PROBLEMS.items():
        assert tomllib.loads(dumps(data)) == data, name


# ---------------------------------------------------------------- mutations
def leaves(node, path=()) -> list[tuple]:
    """Paths of every value (tables and lists too, list elements included)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in items:
        out.append((*path, k))
        if isinstance(v, dict | list):
            out += leaves(v, (*path, k))
    return out


def numeric_leaves(data) -> list[tuple]:
    def get(path):
        node = data
        for k in path:
            node = node[k]
        return node

    return [
        p for p in leaves(data) if isinstance(get(p), int | float) and not isinstance(get(p), bool)
    ]


def mutate(data: dict, path: tuple, how: str, value=None) -> dict:
    data = copy.deepcopy(data)
    node = data
    for k in path[:-1]:
        node = node[k]
    key = path[-1]
    if how == "delete":
        del node[key]
    elif how == "rename":
        if isinstance(node, list):  # a list element: its type swapped instead
            node[key] = str(node[key])
        else:
            node[f"{key}x"] = node.pop(key)
    elif how == "set":
        node[key] = value
    elif how == "shorten":
        node[key] = node[key][:-1]
    elif how == "lengthen":
        node[key] = [*node[key], node[key][-1] if node[key] else 1.0]
    elif how == "scale":
        node[key] = node[key] * value
    return data


def method_table(kind: str, draw) -> tuple[str, dict]:
    """A ``[methods.<name>]`` table: a method (of this kind, of the other, or unknown) with
    one option (a real one or a typo) set to a drawn value."""
    import dataclasses

    methods = registered_methods()
    m = draw(st.sampled_from([*methods, None]))
    if m is None:
        return "teleport", {"margin": 0.01}
    names = [f.name for f in dataclasses.fields(m.options)] + ["nosuch"]
    option = draw(st.sampled_from(names))
    value = draw(st.sampled_from([*BAD_NUMBERS, *OTHER_TYPES, 0.5, 3, 1e6, "reference"]))
    return m.name, {option: value}


@st.composite
def cases(draw):
    name = draw(st.sampled_from(sorted(PROBLEMS)))
    data = PROBLEMS[name]
    kind = data["task"]["kind"]
    how = draw(
        st.sampled_from(["delete", "rename", "set", "set", "number", "number", "scale", "list",
                         "methods"])
    )  # fmt: skip
    if how == "methods":
        method, table = method_table(kind, draw)
        out = copy.deepcopy(data)
        out.setdefault("methods", {})[method] = table
        return name, out, f"methods.{method} = {table!r}"
    if how in ("number", "scale"):
        path = draw(st.sampled_from(numeric_leaves(data)))
        if how == "scale":
            factor = draw(st.sampled_from([10.0, -1.0, 1e-9, 1e9, 1e300]))
            return name, mutate(data, path, "scale", factor), f"{path} *= {factor}"
        value = draw(st.sampled_from(BAD_NUMBERS))
        return name, mutate(data, path, "set", value), f"{path} = {value!r}"
    if how == "list":
        lists = [p for p in leaves(data) if isinstance(_get(data, p), list)]
        path = draw(st.sampled_from(lists))
        op = draw(st.sampled_from(["shorten", "lengthen"]))
        return name, mutate(data, path, op), f"{path} {op}"
    path = draw(st.sampled_from(leaves(data)))
    if how == "set":
        value = draw(st.sampled_from([*OTHER_TYPES, *BAD_NUMBERS]))
        return name, mutate(data, path, "set", value), f"{path} = {value!r}"
    return name, mutate(data, path, how), f"{path} {how}"


def _get(data, path):
    for k in path:
        data = data[k]
    return data


# ---------------------------------------------------------------- running one case
class CaseTimeout(Exception):
    pass


@contextmanager
def time_cap(seconds: float):
    def _raise(signum, frame):
        raise CaseTimeout(f"over {seconds:g} s")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


#: a cheap method per task kind, with options that keep a solve short
CHEAP = {
    "traverse": ("inflation", {"time_limit": 0.3, "attempts": 1}),
    "scan": ("heuristic", {"heuristic_iterations": 30}),
    "reach": ("heuristic", {"heuristic_iterations": 30, "restarts": 0}),
}


def run_case(path: Path, data: dict, *, solve_it: bool, cli_check=None) -> str:
    """Load (and check, and maybe solve) one mutated problem; returns its outcome."""
    path.write_text(dumps(data))
    with time_cap(CASE_CAP_S), warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # numpy overflow/invalid: a failure
        try:
            problem = load_problem(path)
            method, options = CHEAP[problem.task.kind]
            preflight(problem, method)
        except BadInputError as exc:
            text = str(exc)
            assert "\n" not in text, text
            assert exc.source == str(path), text
            assert exc.field or "not valid TOML" in text, text
            if cli_check is not None:
                cli_check(path, method if "problem" in locals() else "geometric")
            return "refused"
        if not solve_it:
            return "valid"
        result = solve(problem, method, options=options)
        assert result.status in set(Status) and result.status != Status.ERROR
        return f"solved:{result.status.value}"


def _hashes() -> dict:
    roots = [ROOT / "hrm_opt" / "data", ROOT / "problems", ROOT / "models"]
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest()
        for root in roots
        if root.exists()
        for p in sorted(root.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
    }


def _cli_checker(capfd):
    """Through the command line, a refused case exits 2 with its one line on stderr."""
    from hrm_opt.apps.cli import main

    def check(path: Path, method: str) -> None:
        capfd.readouterr()
        code = main(["solve", str(path), "--method", method])
        out, err = capfd.readouterr()
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and str(path) in lines[0], (code, out, err)

    return check


def fuzz(tmp_path: Path, examples: int, solve_every: int, capfd=None) -> dict:
    """Run ``examples`` random cases; every ``solve_every``-th valid one is solved."""
    counts: dict = {}
    before = _hashes()
    check = _cli_checker(capfd) if capfd is not None else None
    n = [0]

    @settings(
        max_examples=examples,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        database=None,
    )
    @given(cases())
    def one(case):
        name, data, what = case
        n[0] += 1
        path = tmp_path / f"case_{n[0]}.toml"
        outcome = run_case(
            path, data, solve_it=n[0] % solve_every == 0, cli_check=check if n[0] % 5 == 0 else None
        )
        counts[outcome.split(":")[0]] = counts.get(outcome.split(":")[0], 0) + 1
        path.unlink()

    one()
    assert _hashes() == before, "a shipped file changed"
    counts["cases"] = n[0]
    return counts


def sweep(tmp_path: Path, values_per_field: int) -> dict:
    """Every numeric field of every shipped problem set to bad numbers (``values_per_field``
    of them per field, taken in turn from :data:`BAD_NUMBERS`)."""
    counts: dict = {"cases": 0}
    before = _hashes()
    k = 0
    for _name, data in sorted(PROBLEMS.items()):
        for path in numeric_leaves(data):
            for _ in range(values_per_field):
                value = BAD_NUMBERS[k % len(BAD_NUMBERS)]
                k += 1
                file = tmp_path / f"sweep_{k}.toml"
                outcome = run_case(file, mutate(data, path, "set", value), solve_it=False)
                counts[outcome] = counts.get(outcome, 0) + 1
                counts["cases"] += 1
                file.unlink()
    assert _hashes() == before, "a shipped file changed"
    return counts


def test_fuzz_problem_files(tmp_path, capfd, record_property):
    counts = fuzz(tmp_path, FAST_EXAMPLES, solve_every=10, capfd=capfd)
    swept = sweep(tmp_path, values_per_field=2)
    record_property("fuzz_cases", counts)
    record_property("sweep_cases", swept)
    assert counts["cases"] == FAST_EXAMPLES
    assert counts.get("refused", 0) > 0 and counts.get("valid", 0) + counts.get("solved", 0) > 0


@pytest.mark.slow
def test_fuzz_problem_files_large(tmp_path, capfd, record_property):
    counts = fuzz(tmp_path, SLOW_EXAMPLES, solve_every=5, capfd=capfd)
    swept = sweep(tmp_path, values_per_field=len(BAD_NUMBERS))
    record_property("fuzz_cases", counts)
    record_property("sweep_cases", swept)
    assert counts["cases"] == SLOW_EXAMPLES
