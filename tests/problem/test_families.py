"""Generated families: specs checked (size, seeds, gaps) before any member is generated."""

from __future__ import annotations

import time

import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.families import MAX_FAMILY_SIZE, FamilySpec, family_problems, parse_family
from hrm_opt.ranges import SEED_MAX


@pytest.mark.parametrize(
    ("spec", "field", "needle"),
    [
        ("family:cylinders?n=999999999999", "n", f"must be in 1 .. {MAX_FAMILY_SIZE} problems"),
        ("family:cylinders?n=0", "n", "must be in 1 .."),
        ("family:cylinders?n=1&seed=-5", "seed", "got -5"),
        (f"family:cylinders?n=1&seed={SEED_MAX + 1}", "seed", f"must be in 0 .. {SEED_MAX}"),
        (f"family:cylinders?n=2&seed={SEED_MAX}", "seed", f"must be in 0 .. {SEED_MAX - 1}"),
        ("family:cylinders?n=abc", "n", "must be an integer"),
        ("family:cylinders?n=1e3", "n", "must be an integer"),
        ("family:cylinders?gap=nan", "gap", "0 < low <= high <= 5"),
        ("family:cylinders?gap=2..1", "gap", "0 < low <= high"),
        ("family:cylinders?gap=1e300", "gap", "0 < low <= high <= 5"),
        ("family:cylinders?size=3", "size", "unknown key"),
        ("family:cylinders?n", "family", "malformed query"),
        ("family:cones?n=3", "family", "unknown family 'cones'"),
    ],
)
def test_bad_specs_are_refused_at_once(spec, field, needle):
    t0 = time.perf_counter()
    with pytest.raises(BadInputError) as exc:
        parse_family(spec)
    assert time.perf_counter() - t0 < 0.1
    assert exc.value.source == spec and exc.value.field == field
    assert needle in exc.value.reason and "\n" not in str(exc.value)


def test_spec_built_in_python_is_checked_too():
    with pytest.raises(BadInputError, match="must be in 1 .."):
        FamilySpec("plates", n=10**12)
    with pytest.raises(BadInputError):
        FamilySpec("plates", n=3, seed=-1)
    assert FamilySpec("plates", n=2, seed=SEED_MAX - 1).seed == SEED_MAX - 1


def test_progress_is_reported_per_member():
    seen = []
    problems = family_problems("cylinders?n=3&seed=4", lambda i, n: seen.append((i, n)))
    assert [p.source for p in problems] == [f"family:cylinders#{s}" for s in (4, 5, 6)]
    assert seen == [(1, 3), (2, 3), (3, 3)]
