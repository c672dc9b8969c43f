"""The method registry from a plugin's side: a method registered outside the package
(``tests/plugins/toy_method.py``) is solved and certified, listed and solved by the
command line through ``HRM_OPT_METHODS``, run by batch workers, and drawn by the viewer
in its own colour; registrations are validated."""

from __future__ import annotations

import base64
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

import hrm_opt
from hrm_opt import BadInputError
from hrm_opt.apps import cli
from hrm_opt.apps.batch.store import ResultStore
from hrm_opt.methods.registry import (
    UNKNOWN_COLOR,
    get_method,
    method_color,
    register_method,
    registered_methods,
    unregister_method,
)
from hrm_opt.problem.problem import load_problem
from hrm_opt.result import Status

from .conftest import ROOT

SINE = str(ROOT / "problems" / "paper_sine.toml")
PLUGIN = "tests.plugins.toy_method"


def run_cli(*args: str, cwd, plugin: bool) -> subprocess.CompletedProcess:
    """``python -m hrm_opt ARGS`` from ``cwd`` (outside the repository, so only
    ``PYTHONPATH`` makes the plugin importable), with or without ``HRM_OPT_METHODS``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HRM_OPT_METHODS")}
    env["PYTHONPATH"] = str(ROOT)
    if plugin:
        env["HRM_OPT_METHODS"] = PLUGIN
    return subprocess.run(
        [sys.executable, "-m", "hrm_opt", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=env,
    )


# ---------------------------------------------------------------- in process
@pytest.fixture(scope="module")
def toy():
    """The plugin module, its method registered; unregistered after this module's tests."""
    from .plugins import toy_method

    m = toy_method.TOY
    if "toy" not in hrm_opt.available_methods():  # imported before, since unregistered
        register_method(m.name, m.kind, m.options, m.solve, color=m.color, summary=m.summary)
    yield toy_method
    unregister_method("toy", "traverse")
    assert "toy" not in hrm_opt.available_methods()
    assert method_color("toy") == UNKNOWN_COLOR


@pytest.fixture(scope="module")
def sine():
    return load_problem(SINE)


@pytest.fixture(scope="module")
def toy_result(toy, sine):
    return hrm_opt.solve(sine, "toy")


def test_registration_is_listed(toy):
    assert "toy" in hrm_opt.available_methods()
    assert "toy" in hrm_opt.available_methods("all")
    assert "toy" not in hrm_opt.available_methods("scan")
    m = get_method("toy", "traverse")
    assert m.module == PLUGIN
    assert m.options is toy.ToyOptions and m.solve is toy.solve_toy
    assert m.color == toy.COLOR and m.color_int == 0xA1B2C3
    assert method_color("toy") == "#a1b2c3"
    builtin = {b.color for b in registered_methods() if b.module.startswith("hrm_opt.")}
    assert toy.COLOR not in builtin  # distinctive: the viewer check below means something


def test_solve_certifies_the_plugin_result(toy_result, sine):
    r = toy_result
    assert r.method == "toy" and r.problem == "paper_sine"
    assert r.status is Status.SUCCESS, r.message
    assert r.certificate is not None and r.certificate["passed"] is True
    assert r.message.startswith("toy: the reference as it is")
    assert r.metrics["scale"] == 1.0
    # the reference discretised (eq. (12)): nodes L_D apart from the arm's tip T_0, the
    # goal on the last link, 0.990 m of path up to the goal (as for geometric)
    nodes = np.asarray(r.nodes)
    L = sine.robot.link_length
    assert len(nodes) == 9
    assert nodes[0] == pytest.approx(sine.robot.nodes(sine.robot.neutral())[-1])
    assert np.linalg.norm(np.diff(nodes, axis=0), axis=1) == pytest.approx([L] * 8, rel=1e-9)
    goal = np.asarray(sine.task.goal)
    a, b = nodes[-2], nodes[-1]
    s = float((goal - a) @ (b - a)) / L**2
    assert 0.0 < s < 1.0 and np.linalg.norm(a + s * (b - a) - goal) < 1e-6
    assert r.path_length_m == pytest.approx(0.990, abs=1e-3)


def test_plugin_options_reach_the_method_and_are_checked(toy, sine):
    r = hrm_opt.solve(sine, "toy", options={"scale": 2.5})
    assert r.status is Status.SUCCESS and r.metrics["scale"] == 2.5
    with pytest.raises(BadInputError, match=r"methods\.toy.*\(0, 10\], got 0\.0"):
        hrm_opt.solve(sine, "toy", options={"scale": 0.0})
    with pytest.raises(BadInputError, match=r"methods\.toy\.speed.*valid options: scale"):
        hrm_opt.solve(sine, "toy", options={"speed": 1.0})


def test_batch_worker_imports_the_registering_module(toy, tmp_path, monkeypatch):
    """Registered in this process only (no HRM_OPT_METHODS): the worker process learns
    the method from the run's ``method_module``."""
    monkeypatch.delenv("HRM_OPT_METHODS", raising=False)
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    db = tmp_path / "inproc.sqlite"
    assert cli.main(["batch", SINE, "--methods", "toy", "--db", str(db), "--quiet"]) == 0
    with ResultStore(db, readonly=True) as store:
        rows = store.rows()
        assert len(rows) == 1
        assert (rows[0]["method"], rows[0]["status"]) == ("toy", "success"), rows[0]
        full = store.result(rows[0]["id"])
    assert full["metrics"]["scale"] == 1.0


def _scene_commands(html: str) -> list[dict]:
    """The meshcat commands packed into a static HTML file (base64 msgpack)."""
    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_viewer_draws_the_plugin_in_its_colour(toy, toy_result, sine, tmp_path):
    from hrm_opt.apps.viewer import view_results

    view = view_results(sine, [toy_result])
    f = tmp_path / "toy.html"
    assert view.save_html(f) > 0
    cmds = _scene_commands(f.read_text())
    drawn = {
        c["path"]: [m.get("color") for m in c["object"].get("materials", [])]
        for c in cmds
        if c.get("type") == "set_object"
    }
    assert drawn["/meshcat/methods/toy/line"] == [0xA1B2C3]
    assert drawn["/meshcat/methods/toy/nodes"] == [0xA1B2C3]
    # the reference keeps its own colour: the toy's is not a colour for everything
    assert drawn["/meshcat/reference/line"] == [int(method_color("reference")[1:], 16)]


# ---------------------------------------------------------------- validation
def _solve_elsewhere(problem, options, seed):  # pragma: no cover - never called
    raise AssertionError


@dataclass(frozen=True)
class _Opts:
    x: float = 1.0


@dataclass(frozen=True)
class _Required:
    x: float


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"name": ""}, "name"),
        ({"name": "two words"}, "name"),
        ({"name": "a/b"}, "name"),
        ({"kind": "plan"}, "kind"),
        ({"color": "red"}, "color"),
        ({"color": "#12345"}, "color"),
        ({"color": "#1234567"}, "color"),
        ({"color": "1234567"}, "color"),
        ({"color": "#gggggg"}, "color"),
        ({"color": "#-12345"}, "color"),
        ({"color": "#+12345"}, "color"),
        ({"color": "#1_2345"}, "color"),
        ({"color": 0x123456}, "color"),
        ({"options": dict}, "options"),
        ({"options": _Opts()}, "options"),
        ({"options": _Required}, "options"),
        ({"solve": "not callable"}, "solve"),
    ],
)
def test_register_rejects_bad_input(kwargs, field):
    args = {"name": "bad_one", "kind": "traverse", "options": _Opts, "solve": _solve_elsewhere}
    args["color"] = "#123456"
    args.update(kwargs)
    try:
        with pytest.raises(BadInputError) as info:
            register_method(**args)
    finally:
        unregister_method("bad_one", "traverse")  # so one accepted case spoils no other
    assert info.value.field == field
    assert "bad_one" not in hrm_opt.available_methods("all")


def test_register_rejects_a_name_taken_by_another_module(toy):
    with pytest.raises(BadInputError, match=r"'toy' is already registered by tests\.plugins"):
        register_method("toy", "traverse", _Opts, _solve_elsewhere, color="#000000")
    assert get_method("toy", "traverse").solve is toy.solve_toy  # the first one stays
    with pytest.raises(BadInputError, match="already registered by hrm_opt.methods.traverse"):
        register_method("geometric", "traverse", _Opts, _solve_elsewhere, color="#000000")
    # the same module registering again (a reload) replaces its own registration
    m = toy.TOY
    again = register_method(m.name, m.kind, m.options, m.solve, color="#A1B2C3", summary="x")
    assert get_method("toy", "traverse") is again and again.color == "#a1b2c3"
    register_method(m.name, m.kind, m.options, m.solve, color=m.color, summary=m.summary)


# ---------------------------------------------------------------- command line and batch
def test_cli_lists_the_plugin_with_the_env_var(tmp_path):
    proc = run_cli("methods", cwd=tmp_path, plugin=True)
    assert proc.returncode == 0, proc.stderr
    toy_lines = [line for line in proc.stdout.splitlines() if line.split()[0] == "toy"]
    assert len(toy_lines) == 1, proc.stdout
    assert toy_lines[0].split()[1] == "traverse"
    assert "test plugin: the reference, discretised" in toy_lines[0]
    proc = run_cli("methods", "--json", cwd=tmp_path, plugin=True)
    entry = {m["name"]: m for m in json.loads(proc.stdout)}["toy"]
    assert entry["color"] == "#a1b2c3" and entry["module"] == PLUGIN
    proc = run_cli("methods", cwd=tmp_path, plugin=False)
    assert proc.returncode == 0
    assert "toy" not in {line.split()[0] for line in proc.stdout.splitlines()}


def test_cli_solves_with_the_plugin_only_when_named(tmp_path):
    proc = run_cli("solve", SINE, "--method", "toy", cwd=tmp_path, plugin=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "method       toy  (seed 0)" in proc.stdout
    assert "status       success" in proc.stdout
    proc = run_cli("solve", SINE, "--method", "toy", cwd=tmp_path, plugin=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "unknown method 'toy'" in lines[0] and "`hrm-opt methods`" in lines[0]


def test_cli_unimportable_plugin_is_one_line_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["HRM_OPT_METHODS"] = "tests.plugins.no_such_module"
    proc = subprocess.run(
        [sys.executable, "-m", "hrm_opt", "methods"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "HRM_OPT_METHODS" in lines[0] and "tests.plugins.no_such_module" in lines[0]


def test_cli_batch_stores_the_plugin_run(tmp_path):
    db = tmp_path / "r.sqlite"
    proc = run_cli("batch", SINE, "--methods", "toy", "--db", str(db), "--quiet", cwd=tmp_path,
                   plugin=True)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with ResultStore(db, readonly=True) as store:
        rows = store.rows()
    assert [(r["problem"], r["method"], r["status"]) for r in rows] == [
        ("paper_sine", "toy", "success")
    ]
    proc = run_cli("report", str(db), cwd=tmp_path, plugin=True)
    assert proc.returncode == 0, proc.stderr
    assert any(line.split()[:1] == ["toy"] or " toy " in line for line in proc.stdout.splitlines())
