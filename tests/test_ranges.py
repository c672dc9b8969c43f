"""Declared option ranges (hrm_opt.ranges): one check, every options class covered and
documented, the same message whether options come from Python, a problem file or --param."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.options import parse_options
from hrm_opt.methods.registry import registered_methods
from hrm_opt.ranges import Range, check_ranges, check_value, option, range_of


def _options_classes() -> list[type]:
    """Every options dataclass: those of the registered methods and the ones they (and the
    command line) build inside."""
    from hrm_opt.apps.batch.run import BatchOptions
    from hrm_opt.constraints.smooth_envelope import SmoothOptions
    from hrm_opt.methods.reference import PlannerOptions
    from hrm_opt.methods.scan.ik import IkOptions
    from hrm_opt.methods.scan.serpentine import SerpentineOptions
    from hrm_opt.methods.traverse.path_problem import PathOptOptions
    from hrm_opt.robot.cable import CableDrive
    from hrm_opt.robot.urdf import HRMSpec
    from hrm_opt.timing.parametrize import TimingOptions

    found = {m.options for m in registered_methods() if not m.module.startswith("tests.")}
    found |= {
        BatchOptions,
        SmoothOptions,
        PlannerOptions,
        IkOptions,
        SerpentineOptions,
        PathOptOptions,
        CableDrive,
        HRMSpec,
        TimingOptions,
    }
    return sorted(found, key=lambda c: c.__name__)


CLASSES = _options_classes()


def _is_numeric(cls, f: dataclasses.Field) -> bool:
    default = f.default
    if isinstance(default, bool):
        return False
    if isinstance(default, int | float):
        return True
    annotation = str(f.type)
    return default is None and ("float" in annotation or "int" in annotation)


def _owner(cls, name: str) -> type:
    """The class (of ``cls``'s MRO) whose own body declares field ``name``."""
    for klass in cls.__mro__:
        if name in klass.__dict__.get("__annotations__", {}):
            return klass
    raise AssertionError(name)


def _field_doc(klass: type, name: str) -> str:
    """The numpydoc entry of attribute ``name`` in ``klass``'s docstring, on one line."""
    lines = (klass.__doc__ or "").splitlines()
    start = next((i for i, ln in enumerate(lines) if re.match(rf"^\s*{name}\s*:", ln)), None)
    assert start is not None, f"{klass.__name__}.{name} is not documented"
    indent = len(lines[start]) - len(lines[start].lstrip())
    body = []
    for ln in lines[start + 1 :]:
        if ln.strip() and len(ln) - len(ln.lstrip()) <= indent:
            break
        body.append(ln)
    return " ".join(" ".join(body).split())


def test_the_classes_are_found():
    names = {c.__name__ for c in CLASSES}
    assert {"NlpOptions", "SqpOptions", "GeometricOptions", "InflationOptions"} <= names
    assert {"PipelineOptions", "ScanOptions", "PlannerOptions", "TimingOptions"} <= names


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_numeric_option_declares_a_range(cls):
    missing = [
        f.name for f in dataclasses.fields(cls) if _is_numeric(cls, f) and range_of(f) is None
    ]
    assert not missing, f"{cls.__name__}: no declared range for {missing}"


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_declared_range_is_in_the_docstring(cls):
    for f in dataclasses.fields(cls):
        rng = range_of(f)
        if rng is None or rng.kind is bool or (rng.kind is str and not rng.choices):
            continue
        doc = _field_doc(_owner(cls, f.name), f.name).lower()
        assert rng.describe().lower() in doc, (
            f"{cls.__name__}.{f.name}: docstring should say {rng.describe()!r}: {doc!r}"
        )


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_defaults_are_valid_and_the_check_runs_on_construction(cls):
    check_ranges(cls())
    ranged = [f for f in dataclasses.fields(cls) if range_of(f) is not None]
    f = next(f for f in ranged if range_of(f).kind in (int, float))
    rng = range_of(f)
    bad = (rng.lt if rng.lt is not None else rng.le) if rng.lt or rng.le else None
    bad = bad * 10 + 1 if bad is not None else -1e30
    with pytest.raises(BadInputError) as exc:
        cls(**{f.name: type(f.default)(bad) if f.default is not None else bad})
    assert exc.value.field == f.name
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_parse_options_and_direct_construction_give_one_message(cls):
    for f in dataclasses.fields(cls):
        rng = range_of(f)
        if rng is None or rng.kind not in (int, float) or rng.ge is None and rng.gt is None:
            continue
        low = (rng.gt if rng.gt is not None else rng.ge) - 1
        value = int(low) if rng.kind is int else float(low)
        if rng.off is not None and value == rng.off:
            value -= 1
        with pytest.raises(BadInputError) as direct:
            cls(**{f.name: value})
        with pytest.raises(BadInputError) as parsed:
            parse_options(cls, {f.name: value}, "methods.x", "p.toml")
        assert parsed.value.source == "p.toml"
        assert parsed.value.field == f"methods.x.{f.name}"
        assert parsed.value.reason == direct.value.reason
        assert str(parsed.value) == f"p.toml: field 'methods.x.{f.name}': {direct.value.reason}"


def test_messages():
    r = Range(float, gt=0.0, le=86400.0, unit="s")
    assert r.describe() == "range (0, 86400] s"
    with pytest.raises(BadInputError, match=r"must be in \(0, 86400\] s, got -5"):
        check_value(r, -5, "time_limit")
    with pytest.raises(BadInputError, match="must be a finite number, got nan"):
        check_value(r, math.nan, "time_limit")
    with pytest.raises(BadInputError, match="must be a number, got 'x'"):
        check_value(r, "x", "time_limit")
    with pytest.raises(BadInputError, match="must be a number, got True"):
        check_value(r, True, "time_limit")
    assert Range(int, ge=1).describe() == "range >= 1"
    assert Range(float, lt=1.0).describe() == "range < 1"
    assert Range(float, ge=0.005, le=0.1, unit="m", off=0.0).describe() == (
        "range 0 (off) or in [0.005, 0.1] m"
    )
    assert Range(int, ge=3, le=201, odd=True).problem(4) == "must be odd, in [3, 201]"
    assert Range(int, ge=1).problem(2.0) == "must be an integer"
    assert Range(str, choices=("a", "b")).problem("c") == "unknown value 'c'; valid: a, b"
    assert Range(str).problem("") == "must not be empty"
    assert Range(float, optional=True).problem(None) is None
    assert Range(float).problem(None) is not None


def test_option_needs_a_kind_for_none_and_a_valid_default():
    with pytest.raises(TypeError):
        option(None, gt=0.0)
    with pytest.raises(ValueError, match="outside its own range"):
        option(0.0, gt=0.0)


@given(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10, 10),
    st.floats(0, 10),
    st.booleans(),
    st.booleans(),
)
def test_the_check_is_interval_membership(x, lo, width, lo_open, hi_open):
    hi = lo + width
    r = Range(
        float,
        gt=lo if lo_open else None,
        ge=None if lo_open else lo,
        lt=hi if hi_open else None,
        le=None if hi_open else hi,
    )
    inside = (
        math.isfinite(x) and (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)
    )
    assert (r.problem(x) is None) == inside
