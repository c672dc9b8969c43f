"""The shipped data as package data: a wheel that carries the models and problems and works
from a fresh virtual environment outside the repository, ``hrm-opt problems``, shipped
problems solved by name, and robots named by their shipped model's name."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import pytest

from hrm_opt.problem.problem import load_problem
from hrm_opt.problem.shipped import shipped_problems, shipped_urdf_path

from .conftest import ROOT, URDF_DIR

#: files of the shipped data every wheel must carry
WHEEL_DATA = (
    "hrm_opt/data/urdf/hrm18.urdf",
    "hrm_opt/data/problems/paper_cylinders.toml",
    "hrm_opt/data/problems/meshes/blade_row_0.stl",
)
#: not part of a source tree to build from (caches, environments, build output)
IGNORED = (".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache")
IGNORED += (".hypothesis", ".ruff_cache", "out", "*.sqlite")


def _clean_env(**extra: str) -> dict[str, str]:
    """The environment without anything that would put the checkout or a plugin in."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HRM_OPT_METHODS")}
    env.update(extra)
    return env


def run_cli(*args: str, cwd=None, **env: str) -> subprocess.CompletedProcess:
    """``python -m hrm_opt ARGS`` (what ``hrm-opt`` runs) of the dev environment."""
    return subprocess.run(
        [sys.executable, "-m", "hrm_opt", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
        env=_clean_env(**env),
    )


def _setuptools_builds_offline() -> bool:
    """Whether the dev environment's setuptools can build the wheel without the index:
    ``project.license`` is an SPDX string (PEP 639), which setuptools reads from 77 on
    (``bdist_wheel`` is built in since 70.1, so the ``wheel`` package is not needed)."""
    try:
        import setuptools
    except ImportError:
        return False
    major = int(setuptools.__version__.split(".")[0])
    return major >= 77


def _build_wheel(tmp: Path) -> Path:
    """Build the wheel of a copy of the work tree (the build writes ``build/`` and
    ``*.egg-info`` next to the sources, which must not land in the checkout)."""
    src = tmp / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*IGNORED))
    assert (src / "hrm_opt" / "data" / "urdf").is_symlink()  # the layout being packaged
    dist = tmp / "dist"
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)]
    if _setuptools_builds_offline():
        cmd[4:4] = ["--no-build-isolation", "--no-index"]
        how = "offline, with the dev environment's setuptools"
    else:
        how = "build backend from the package index (dev setuptools too old for PEP 639)"
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=_clean_env())
    print(f"\nwheel built in {time.perf_counter() - t0:.1f} s ({how})")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    wheels = sorted(dist.glob("hrm_opt-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def _fresh_venv(tmp: Path) -> Path:
    """A new virtual environment that sees the dev environment's third-party packages
    but not its editable ``hrm_opt``; returns its python."""
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    dev_site = Path(sysconfig.get_path("purelib"))
    # A path line of a .pth file appends the folder to sys.path without processing the
    # .pth files inside it, so the editable finder (__editable__.*.pth) stays out. The
    # other .pth files of the dev environment (cmeel.pth puts Pinocchio's prefix on the
    # path) are repeated here, after the path line that makes their modules importable.
    lines = [str(dev_site)]
    for pth in sorted(dev_site.glob("*.pth")):
        if pth.name.startswith("__editable__"):
            continue
        text = pth.read_text()
        assert str(ROOT) not in text, pth  # a .pth that would put the checkout in
        lines += [line for line in text.splitlines() if line.strip()]
    (Path(site) / "zz_dev_dependencies.pth").write_text("\n".join(lines) + "\n")
    return py


SOLVE_COPY = """
import json, hrm_opt
p = hrm_opt.load_problem("paper_cylinders.toml")
r = hrm_opt.solve(p, "geometric")
print(json.dumps({"file": hrm_opt.__file__, "status": r.status.value, "message": r.message,
                  "passed": (r.certificate or {}).get("passed"), "robot": p.robot.source,
                  "source": p.source}))
"""


@pytest.mark.slow
def test_wheel_installs_and_solves_outside_the_repository(tmp_path):
    t0 = time.perf_counter()
    wheel = _build_wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [f for f in WHEEL_DATA if f not in names]
    assert not missing, f"the wheel lacks {missing}"
    for p in (ROOT / "problems").glob("*.toml"):
        assert f"hrm_opt/data/problems/{p.name}" in names, p.name

    py = _fresh_venv(tmp_path)
    venv = py.parent.parent
    proc = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
        env=_clean_env(),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]

    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "problems" / "paper_cylinders.toml", work)
    assert not (work / "models").exists()  # the URDF must come from the package data
    proc = subprocess.run(
        [str(py), "-c", SOLVE_COPY],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=work,
        env=_clean_env(),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "success", out
    assert out["passed"] is True
    installed = Path(out["file"]).resolve()
    assert installed.is_relative_to(venv.resolve()), out["file"]
    assert not installed.is_relative_to(ROOT), out["file"]
    robot = Path(out["robot"]).resolve()
    assert robot.is_relative_to(venv.resolve()) and robot.name == "hrm18.urdf", out["robot"]
    assert (work / out["source"]).resolve() == (work / "paper_cylinders.toml").resolve()

    proc = subprocess.run(
        [str(py), "-m", "hrm_opt", "problems"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=work,
        env=_clean_env(),
    )
    assert proc.returncode == 0, proc.stderr
    listed = {line.split()[0] for line in proc.stdout.splitlines() if line.strip()}
    assert {"paper_cylinders", "blade_scan_vertical"} <= listed
    assert listed == {p.stem for p in (ROOT / "problems").glob("*.toml")}

    script = venv / "bin" / "hrm-opt"
    proc = subprocess.run([str(script), "--version"], capture_output=True, text=True, cwd=work)
    assert proc.returncode == 0 and proc.stdout.startswith("hrm-opt "), proc.stderr
    print(f"wheel test in {time.perf_counter() - t0:.1f} s")


def test_problems_lists_every_shipped_problem(tmp_path):
    proc = run_cli("problems", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    stems = {p.stem for p in (ROOT / "problems").glob("*.toml")}
    assert len(lines) == len(stems)
    names = [line.split()[0] for line in lines]
    assert set(names) == stems
    assert names == sorted(names)
    for line, name in zip(lines, names, strict=True):
        assert line.startswith(name + " ")
    kinds = {line.split()[0]: line.split()[1] for line in lines}
    assert kinds["paper_cylinders"] == "traverse" and kinds["blade_scan_vertical"] == "scan"
    assert {p.name for p in shipped_problems()} == stems


def test_solve_shipped_problem_by_name(tmp_path):
    proc = run_cli("solve", "paper_sine", "--method", "geometric", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0].split()
    assert first[:2] == ["problem", "paper_sine"]
    source = Path(first[2].strip("()"))
    assert source.parts[-4:] == ("hrm_opt", "data", "problems", "paper_sine.toml")
    assert "status       success" in proc.stdout


def test_solve_unknown_problem_name_exit_2(tmp_path):
    proc = run_cli("solve", "no_such_problem", "--method", "geometric", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "no_such_problem" in lines[0] and "`hrm-opt problems`" in lines[0]
    assert "Traceback" not in proc.stderr


def test_robot_named_by_shipped_model_name(tmp_path, monkeypatch):
    text = (ROOT / "problems" / "paper_sine.toml").read_text()
    line = 'urdf = "models/urdf/hrm18.urdf"'
    assert text.count(line) == 1
    f = tmp_path / "sine_named.toml"
    f.write_text(text.replace(line, 'urdf = "hrm18"'))
    monkeypatch.chdir(tmp_path)  # nothing called hrm18 here or next to the file
    problem = load_problem(f)
    shipped = shipped_urdf_path("hrm18")
    assert shipped is not None
    assert problem.robot.source == str(shipped)
    assert Path(problem.robot.source).resolve() == (URDF_DIR / "hrm18.urdf").resolve()
    assert Path(problem.robot.source).parent.parts[-2:] == ("data", "urdf")
    assert problem.robot.nq == 18
    assert shipped_urdf_path("no_such_robot") is None
