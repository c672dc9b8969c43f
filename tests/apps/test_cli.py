"""The hrm-opt command line: output, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from hrm_opt import __version__

from ..conftest import DATA, ROOT, URDF_DIR


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hrm_opt.apps.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_version():
    proc = run("--version")
    assert proc.returncode == 0
    assert __version__ in proc.stdout


def test_model_info_text():
    proc = run("model", "info", str(URDF_DIR / "hrm16.urdf"))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "DOF          16" in out
    assert "128.50 mm" in out and "50.00 mm" in out
    assert "(1.0280, 0.0000, 0.0000) m" in out
    assert "u8_z" in out


def test_model_info_json():
    proc = run("model", "info", "--json", str(URDF_DIR / "hrm18.urdf"))
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["dof"] == 18 and info["platform"] is True
    assert info["tip_at_zero_m"] == pytest.approx([1.028, 0, 0])


@pytest.mark.parametrize(
    ("path", "needle"),
    [
        (DATA / "malformed.urdf", "not a valid URDF"),
        (DATA / "nonexistent.urdf", "not found"),
        (DATA / "arm6dof.urdf", "not a chain of universal joints"),
    ],
)
def test_bad_urdf_one_line_exit_2(path, needle):
    proc = run("model", "info", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0] and str(path.name) in lines[0]
    assert "Traceback" not in proc.stderr


def test_usage_errors_exit_2():
    proc = run("model", "info")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert run("nonsense").returncode == 2


def test_envelope_command(tmp_path):
    out = tmp_path / "e.json"
    png = tmp_path / "e.png"
    proc = run(
        "envelope", "--alpha-deg", "60", "--link-length", "0.1", "--link-radius", "0.05",
        "--json", str(out), "--plot", str(png),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data["L_H_m"] == pytest.approx(0.025, abs=1e-9)
    assert data["pipeline_area_m2"] > data["area_m2"] > 0
    assert png.stat().st_size > 5000
    assert "L_H           25.000 mm" in proc.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["--alpha-deg", "200", "--link-length", "0.1", "--link-radius", "0.05"],
        ["--alpha-deg", "x", "--link-length", "0.1", "--link-radius", "0.05"],
        ["--alpha-deg", "30", "--link-length", "-0.1", "--link-radius", "0.05"],
        ["--alpha-deg", "30", "--link-length", "0.1", "--link-radius", "nan"],
    ],
)
def test_envelope_bad_arguments(args):
    proc = run("envelope", *args)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_solve_command_json(tmp_path):
    out = tmp_path / "r.json"
    proc = run("solve", str(ROOT / "problems" / "paper_sine.toml"), "--method", "geometric",
               "--json", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    for key in ("problem", "method", "status", "message", "path_length_m", "min_clearance_m",
                "max_bend_deg", "solve_time_s", "nodes", "q"):  # fmt: skip
        assert key in data
    assert data["status"] == "success"
    assert len(data["q"][0]) == 18


def test_solve_with_timing(tmp_path):
    out, csv = tmp_path / "r.json", tmp_path / "t.csv"
    proc = run("solve", str(ROOT / "problems" / "paper_sine.toml"), "--method", "geometric",
               "--timing", "--rate", "50", "--csv", str(csv), "--json", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    timing = json.loads(out.read_text())["timing"]
    assert timing["status"] == "success" and timing["duration_s"] > 0 and timing["rate_hz"] == 50
    assert set(timing["peak_utilisation"]) >= {"joint_velocity", "cable_speed"}
    assert max(timing["peak_utilisation"].values()) <= 1.01
    assert csv.read_text().startswith("t[s],")


@pytest.mark.parametrize("args", [["--rate", "-5", "--timing"], ["--csv", "x.csv"]])
def test_timing_bad_arguments(args):
    proc = run("solve", str(ROOT / "problems" / "paper_sine.toml"), "--method", "geometric", *args)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_view_writes_static_html(tmp_path):
    res, html = tmp_path / "r.json", tmp_path / "v.html"
    proc = run("solve", str(ROOT / "problems" / "paper_sine.toml"), "--method", "geometric",
               "--json", str(res))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    proc = run("view", str(ROOT / "problems" / "paper_sine.toml"), "--result", str(res),
               "--animate", "--html", str(html))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert html.stat().st_size > 100_000 and "KiB" in proc.stdout


def test_view_bad_result_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    proc = run("view", str(ROOT / "problems" / "paper_sine.toml"), "--result", str(bad),
               "--html", str(tmp_path / "v.html"))  # fmt: skip
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_view_refuses_a_result_of_another_problem(tmp_path):
    res = tmp_path / "r.json"
    proc = run("solve", str(ROOT / "problems" / "paper_sine.toml"), "--method", "geometric",
               "--json", str(res))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    html = tmp_path / "v.html"
    proc = run("view", str(ROOT / "problems" / "paper_cylinders.toml"), "--result", str(res),
               "--html", str(html))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "paper_sine" in line and "paper_cylinders" in line
    assert str(res) in line and not html.exists()


def test_unknown_qp_solver_lists_the_installed_ones():
    import qpsolvers

    proc = run("solve", "paper_cylinders", "--method", "sqp", "--qp-solver", "nosuch")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "nosuch" in line and all(s in line for s in qpsolvers.available_solvers)


@pytest.mark.slow  # 4-8 s: the full suite runs it, make test-fast does not
def test_solve_prints_build_and_times_apart(tmp_path):
    """A first solve announces its build on stderr; every solve prints its phases apart,
    and a second process finds the functions in the disk cache."""
    import os

    env = {**os.environ, "HRM_OPT_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "hrm_opt.apps.cli", "solve", "paper_cylinders", "--method", "sqp"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert first.returncode == 0, first.stderr
    assert "building path-problem" in first.stderr and "(first use; cached in" in first.stderr
    time_line = next(ln for ln in first.stdout.splitlines() if ln.startswith("time"))
    for phase in ("total", "build", "reference", "warm start", "solve", "certify"):
        assert phase in time_line
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert second.returncode == 0 and "building" not in second.stderr


# ---------------------------------------------------------------- inputs refused before work
# Issue 14's "inputs accepted that should be refused before any work": every one ends with
# exit 2 and one line on stderr naming the file (or option) and the field, before any
# solving - nothing else on stderr, numpy's and native libraries' output included.
_CYL = (
    (ROOT / "problems" / "paper_cylinders.toml")
    .read_text()
    .replace("models/urdf/hrm18.urdf", "hrm18")
)
_PLANNER = 'kind = "planner"\nplanner = "rrtconnect"\ntime_limit = 2.0\nseed = 0\n'
_ROCK = '[[obstacles]]\ntype = "sphere"\nname = "rock"\ncenter = [0.5, 0.0, 0.0]\nradius = 0.03\n\n'
_BAD_FILES = {
    "nlp_time": (_CYL + "\n[methods.nlp]\ntime_limit = -5\n", "nlp", "methods.nlp.time_limit"),
    "sqp_time": (_CYL + "\n[methods.sqp]\ntime_limit = -3\n", "sqp", "methods.sqp.time_limit"),
    "margin_neg": (_CYL + "\n[methods.inflation]\nmargin = -1\n", "inflation",
                   "methods.inflation.margin"),
    "margin_huge": (_CYL + "\n[methods.inflation]\nmargin = 1e308\n", "inflation",
                    "methods.inflation.margin"),
    "attempts": (_CYL + "\n[methods.inflation]\nattempts = 0\n", "inflation",
                 "methods.inflation.attempts"),
    "max_iter": (_CYL + "\n[methods.nlp]\nmax_iterations = 0\n", "nlp",
                 "methods.nlp.max_iterations"),
    "teleport": (_CYL + "\n[methods.teleport]\nmargin = 0.01\n", "geometric", "methods.teleport"),
    "ref_seed": (_CYL.replace("seed = 0", "seed = 99999999999999999999"), "geometric",
                 "task.reference.seed"),
    "start": (_CYL.replace("[[obstacles]]", _ROCK + "[[obstacles]]", 1), "geometric",
              "base.position"),
    "base": (_CYL.replace("position = [0.0, 0.0, 0.0]", "position = [1e308, 0.0, 0.0]"),
             "geometric", "base.position"),
    "long_ref": (_CYL.replace(_PLANNER, 'kind = "waypoints"\npoints = [[2.3e15, 0, 0]]\n'),
                 "geometric", "task.reference.points[0]"),
    "far_ref": (_CYL.replace(_PLANNER, 'kind = "waypoints"\npoints = [[500.0, 0.0, 0.0]]\n'),
                "geometric", "task.reference.points[0]"),
    "goal_tip": (_CYL.replace("goal = [2.05, 0.0, 0.0]", "goal = [1.028, 0.0, 0.0]"), "sqp",
                 "task.goal"),
    "mesh": ('[robot]\nurdf = "hrm16"\n[[obstacles]]\ntype = "mesh"\nfile = "junk.stl"\n'
             '[task]\nkind = "traverse"\ngoal = [1.2, 0.0, 0.0]\n[task.reference]\n'
             'kind = "planner"\n', "geometric", "obstacles[0].file"),
}  # fmt: skip


def _one_line(capfd, code: int) -> str:
    out, err = capfd.readouterr()
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Warning" not in err
    return lines[0]


@pytest.mark.parametrize("case", sorted(_BAD_FILES))
def test_bad_problem_files_exit_2_with_one_line(case, tmp_path, capfd, monkeypatch):
    from hrm_opt.apps.cli import main

    text, method, field = _BAD_FILES[case]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "junk.stl").write_text("this is not a mesh\n")
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    line = _one_line(capfd, main(["solve", str(path), "--method", method]))
    assert str(path) in line and f"field '{field}'" in line, line


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["solve", "paper_cylinders", "--method", "geometric", "--seed",
          "99999999999999999999999"], "field '--seed': must be in 0 .. 4294967295"),
        (["solve", "paper_cylinders", "--method", "geometric", "--seed", "-1"], "--seed"),
        (["envelope", "--alpha-deg", "30", "--link-length", "0.1285", "--link-radius", "1e300"],
         "field '--link-radius': must be a length of 0.0001 .. 10 m"),
        (["envelope", "--alpha-deg", "30", "--link-length", "1e300", "--link-radius", "0.05"],
         "field '--link-length'"),
        (["batch", "paper_cylinders", "--methods", "inflation", "--param",
          "inflation.margin=-1", "--db", "{db}"], "--param: field 'methods.inflation.margin'"),
        (["batch", "paper_cylinders", "--methods", "geometric", "--seeds", "4294967296",
          "--db", "{db}"], "field '--seeds'"),
        (["batch", "family:cylinders?n=999999999999", "--methods", "geometric", "--db", "{db}"],
         "family:cylinders?n=999999999999: field 'n': must be in 1 .. 10000 problems"),
        (["batch", "family:cylinders?n=1&seed=-5", "--methods", "geometric", "--db", "{db}"],
         "field 'seed'"),
        (["model", "generate", "--link-radius", "1e300"],
         "field '--link-radius': must be in [0.0001, 10] m"),  # was an OverflowError
        (["model", "generate", "--joints", "100000000"], "field '--joints': must be in [1, 200]"),
    ],
)  # fmt: skip
def test_bad_arguments_exit_2_with_one_line(argv, needle, tmp_path, capfd):
    from hrm_opt.apps.cli import main

    db = tmp_path / "b.sqlite"
    t0 = time.perf_counter()
    line = _one_line(capfd, main([a.replace("{db}", str(db)) for a in argv]))
    assert time.perf_counter() - t0 < 10.0  # refused before any work
    assert needle in line, line
    assert not db.exists() or db.stat().st_size == 0 or "batch" not in argv


def test_byte_order_mark_file_solves(tmp_path, capfd):
    from hrm_opt.apps.cli import main

    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + _CYL.encode())
    code = main(["solve", str(path), "--method", "geometric"])
    out, err = capfd.readouterr()
    assert code == 0, err
    assert "status       success" in out


# ---------------------------------------------------------------- reach
REACH = """
name = "reach_cli"
[robot]
urdf = "models/urdf/hrm16.urdf"
[[obstacles]]
type = "cylinder"
name = "post"
center = [0.55, 0.22, 0.0]
axis = [0, 0, 1]
radius = 0.03
length = 0.6
[task]
kind = "reach"
"""


def test_solve_reach_prints_the_table_and_the_count(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text(REACH + "targets = [[0.85, 0.1, 0.1], [0.8, -0.2, 0.0]]\n")
    out_json = tmp_path / "r.json"
    proc = run("solve", str(path), "--method", "nlp", "--json", str(out_json))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:2] == ["target", "status"])
    assert "tip error" in lines[head] and "clearance" in lines[head] and "time" in lines[head]
    for k in (0, 1):
        cells = lines[head + 1 + k].split()
        assert cells[:2] == [str(k), "success"] and cells[3] == "mm" and cells[5] == "mm"
        assert float(cells[4]) >= 5.0 and cells[-1] == "post"  # certified clearance, pair
    assert "reached 2 / 2 targets (margin 5.0 mm kept)" in proc.stdout
    data = json.loads(out_json.read_text())
    assert len(data["q"]) == 2 and len(data["points"]) == 2
    assert data["points"][0]["clearance_obstacle"] == "post"


def test_solve_reach_not_reached_exits_1(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text(REACH + "targets = [[0.85, 0.1, 0.1], [0.55, 0.22, 0.0]]\n")
    proc = run("solve", str(path), "--method", "nlp")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "reached 1 / 2 targets (margin 5.0 mm kept)" in proc.stdout
    row = next(line for line in proc.stdout.splitlines() if line.split()[:1] == ["1"])
    assert "infeasible" in row and "inside obstacle 'post'" in row


@pytest.mark.parametrize(
    ("task", "field"),
    [
        ("targets = []\n", "task.targets"),
        ("targets = [[0.8, nan, 0.1]]\n", "task.targets[0]"),
        ("targets = [[0.8, 0, 0]]\nstart = [0.0]\n", "task.start"),
        ("targets = [[0.8, 0, 0]]\naxes = [[0, 0, 0]]\n", "task.axes[0]"),
    ],
)
def test_solve_reach_bad_file_exits_2_with_one_line(tmp_path, task, field):
    path = tmp_path / "r.toml"
    path.write_text(REACH + task)
    proc = run("solve", str(path), "--method", "nlp")
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and f"'{field}'" in lines[0], lines


def test_a_live_view_ends_its_server_on_sigterm():
    """`hrm-opt view` without --html serves until stopped; SIGTERM (what `timeout` sends)
    ends it and its meshcat server: the port no longer accepts connections."""
    import signal
    import socket
    import urllib.parse

    proc = subprocess.Popen(
        [sys.executable, "-m", "hrm_opt", "view", str(ROOT / "problems" / "paper_sine.toml")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = proc.stdout.readline()
        assert line.startswith("meshcat"), (line, proc.stderr.read() if proc.poll() else "")
        port = urllib.parse.urlparse(line.split()[1]).port
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass  # serving
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.time() + 10
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
        except OSError:
            break  # refused: the server is gone
        time.sleep(0.2)
    else:
        raise AssertionError(f"the meshcat server still listens on port {port}")


@pytest.mark.slow  # 3-4 s: the full suite runs it
def test_a_scan_summary_speaks_of_scan_points_with_units():
    """A scan's summary: points reached, tip and axis errors, joint motion and the
    per-point time split; no traverse-only lines (goal tip error, deviation); the
    heuristic says how much of its time the 3DSE checks take."""
    proc = run("solve", str(ROOT / "problems" / "blade_scan_vertical.toml"), "--method",
               "heuristic")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "65 points, 65 reached" in out and "mm of camera path" in out
    for line in ("tip error    max", "axis error   max", "joint motion", "per point    IK"):
        assert line in out, out
    assert "deviation" not in out and "n/a" not in out
    assert "of the IK time is its 3DSE collision checks" in out
    for line in out.splitlines():
        if line.startswith(("tip error", "axis error", "joint motion", "per point")):
            assert any(u in line for u in (" mm", " deg", " rad", " ms")), line
