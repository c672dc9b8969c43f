"""The disk cache of built CasADi functions: round trip, defects rebuilt with a warning,
concurrent writers, unusable folders, the command line."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from hrm_opt import cache
from hrm_opt.apps.cli import main


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("HRM_OPT_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("HRM_OPT_CACHE", raising=False)
    cache._MEMORY.clear()
    yield tmp_path / "c"
    cache._MEMORY.clear()


def _build(calls):
    def build():
        calls.append(1)
        x = ca.SX.sym("x", 2)
        return {"sq": ca.Function("sq", [x], [x**2]), "s": ca.Function("s", [x], [ca.sum1(x)])}

    return build


def _entry(folder):
    files = sorted(folder.glob("*.casadi"))
    assert len(files) == 1, files
    return files[0]


def test_round_trip_memory_then_disk(folder):
    calls = []
    fns, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "built" and calls == [1]
    again, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "memory" and again is fns
    cache._MEMORY.clear()  # a new process
    loaded, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "disk" and calls == [1]
    x = np.array([1.5, -2.0])
    np.testing.assert_array_equal(np.asarray(loaded["sq"](x)), np.asarray(fns["sq"](x)))
    assert float(loaded["s"](x)) == -0.5
    # other key parts: another entry
    cache.cached_functions("t", {"a": 2}, _build(calls))
    assert calls == [1, 1] and len(list(folder.glob("*.casadi"))) == 2


@pytest.mark.parametrize("defect", ["truncated", "hash", "foreign", "garbage"])
def test_defective_entry_is_rebuilt_with_one_warning(folder, caplog, defect):
    calls = []
    cache.cached_functions("t", {"a": 1}, _build(calls))
    path = _entry(folder)
    raw = path.read_bytes()
    head, payload = raw.split(b"\n", 1)
    header = json.loads(head)
    if defect == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif defect == "hash":
        mid = len(payload) // 2
        flipped = b"b" if payload[mid : mid + 1] != b"b" else b"c"
        path.write_bytes(head + b"\n" + payload[:mid] + flipped + payload[mid + 1 :])
    elif defect == "foreign":  # written by another CasADi / another formulation
        header["key"] = "0" * 64
        path.write_bytes(json.dumps(header).encode() + b"\n" + payload)
    else:
        path.write_bytes(b"not a cache entry at all")
    cache._MEMORY.clear()
    with caplog.at_level(logging.WARNING, logger="hrm_opt.cache"):
        fns, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "built" and calls == [1, 1]
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "rebuilding" in warnings[0].getMessage()
    assert float(fns["s"](np.array([1.0, 2.0]))) == 3.0
    # the rebuilt entry replaced the defective one and loads cleanly
    cache._MEMORY.clear()
    _, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "disk"


def test_unusable_or_disabled_folder_means_no_cache(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setenv("HRM_OPT_CACHE_DIR", str(blocker / "sub"))  # cannot be created
    cache._MEMORY.clear()
    calls = []
    fns, hit = cache.cached_functions("t", {"a": 1}, _build(calls))
    assert hit.source == "built" and float(fns["s"](np.ones(2))) == 2.0
    monkeypatch.setenv("HRM_OPT_CACHE", "off")
    assert cache.cache_dir() is None
    assert cache.cache_info().entries == 0 and cache.clear_cache() == 0
    cache._MEMORY.clear()


_WRITER = """
import sys, time
import casadi as ca
from hrm_opt import cache
def build():
    time.sleep(0.5)  # both processes inside the build at once
    x = ca.SX.sym("x", 2)
    return {"sq": ca.Function("sq", [x], [x ** 2])}
fns, hit = cache.cached_functions("race", {"a": 1}, build)
print(hit.source, float(fns["sq"]([3.0, 0.0])[0]))
"""


def test_concurrent_writers_leave_one_valid_entry(folder):
    env = {**os.environ, "HRM_OPT_CACHE_DIR": str(folder)}
    procs = [
        subprocess.Popen([sys.executable, "-c", _WRITER], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]  # fmt: skip
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert out.split() == ["built", "9.0"]
    path = _entry(folder)
    assert not list(folder.glob("*.tmp"))
    cache._MEMORY.clear()
    calls = []
    fns, hit = cache.cached_functions("race", {"a": 1}, _build(calls))
    assert hit.source == "disk" and calls == [] and path.exists()


def test_cli_cache_info_and_clear(folder, capsys):
    assert main(["cache", "clear"]) == 0  # a missing folder is an empty cache
    assert "removed      0 entries" in capsys.readouterr().out
    cache.cached_functions("t", {"a": 1}, _build([]))
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "entries      1" in out and str(folder) in out
    (folder / "t-x.casadi.123.tmp").write_text("stray")
    assert main(["cache", "clear"]) == 0
    assert "removed      1 entries" in capsys.readouterr().out
    assert not list(folder.iterdir())


def test_path_problem_functions_come_from_the_cache_in_a_new_process(folder):
    """A second process loads what the first built: its build time is the load time."""
    code = (
        "import hrm_opt; p = hrm_opt.load_problem('paper_cylinders');"
        "r = hrm_opt.solve(p, 'sqp'); print(r.status.value, r.path_length_m)"
    )
    env = {**os.environ, "HRM_OPT_CACHE_DIR": str(folder)}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=600)  # fmt: skip
    assert first.returncode == 0, first.stderr
    n = len(list(folder.glob("*.casadi")))
    assert n >= 2
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, timeout=600)  # fmt: skip
    assert second.returncode == 0, second.stderr
    assert second.stdout == first.stdout  # the same answer from the loaded functions
    assert len(list(folder.glob("*.casadi"))) == n
