"""The hrm-opt command line: output, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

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


def test_unknown_qp_solver_lists_the_installed_ones():
    import qpsolvers

    proc = run("solve", "paper_cylinders", "--method", "sqp", "--qp-solver", "nosuch")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "nosuch" in line and all(s in line for s in qpsolvers.available_solvers)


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
