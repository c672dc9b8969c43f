"""Problem files: the shipped ones load; every malformed input names file and field."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.problem import load_problem, parse_problem

from ..conftest import ROOT

PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))

GOOD = """
name = "t"
[robot]
urdf = "models/urdf/hrm18.urdf"
[[obstacles]]
type = "cylinder"
center = [1.5, 0.2, 0]
axis = [0, 0, 1]
radius = 0.04
length = 0.5
[task]
kind = "traverse"
goal = [1.9, 0.0, 0.0]
[task.reference]
kind = "waypoints"
points = [[1.4, 0.0, 0.0]]
"""


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.name)
def test_shipped_problems_load(path):
    problem = load_problem(path)
    assert problem.name
    assert problem.robot.n_joints >= 1


def test_good_problem_parses():
    p = parse_problem(GOOD, "good.toml")
    assert len(p.scene) == 1
    np.testing.assert_allclose(p.task.goal, [1.9, 0, 0])
    assert p.task.reference.kind == "waypoints"


def _bad(text: str, source="bad.toml"):
    with pytest.raises(BadInputError) as info:
        parse_problem(text, source)
    return str(info.value)


@pytest.mark.parametrize(
    ("old", "new", "field", "needle"),
    [
        (
            'name = "t"\n[robot]\nurdf = "models/urdf/hrm18.urdf"\n',
            'name = "t"\n[robot]\n',
            "robot.urdf",
            "missing",
        ),
        ('type = "cylinder"', 'type = "cone"', "obstacles[0].type", "unknown value 'cone'"),
        ("radius = 0.04", "radius = -0.04", "obstacles[0].radius", "positive"),
        ("center = [1.5, 0.2, 0]", "center = [1.5, nan, 0]", "obstacles[0].center", "finite"),
        ("goal = [1.9, 0.0, 0.0]", "goal = [1.5, 0.2, 0.0]", "task.goal", "inside obstacle"),
        ("goal = [1.9, 0.0, 0.0]", "goal = [1.9, 5.0, 0.0]", "task.goal", "out of reach"),
        (
            'urdf = "models/urdf/hrm18.urdf"',
            'urdf = "models/urdf/nope.urdf"',
            "robot.urdf",
            "not found",
        ),
        (
            'urdf = "models/urdf/hrm18.urdf"',
            'urdf = "tests/data/arm6dof.urdf"',
            "robot.urdf",
            "universal",
        ),
        ('kind = "waypoints"', 'kind = "magic"', "task.reference.kind", "unknown value"),
        (
            "points = [[1.4, 0.0, 0.0]]",
            "points = [[1.4, 0.0]]",
            "task.reference.points[0]",
            "[x, y, z]",
        ),
        ('kind = "traverse"', 'kind = "dance"', "task.kind", "unknown value"),
        ("length = 0.5", "length = 0.5\ncolour = 1", "obstacles[0].colour", "unknown field"),
        ("radius = 0.04", 'radius = "big"', "obstacles[0].radius", "must be a number"),
    ],
)
def test_rejections_name_file_and_field(old, new, field, needle):
    assert old in GOOD
    message = _bad(GOOD.replace(old, new))
    assert message.startswith("bad.toml"), message
    assert f"field '{field}'" in message, message
    assert needle in message, message


def test_not_toml_and_missing_file(tmp_path):
    assert "not valid TOML" in _bad("name = [unclosed")
    with pytest.raises(BadInputError, match="not found"):
        load_problem(tmp_path / "none.toml")


def test_max_bend_override():
    text = GOOD.replace(
        'urdf = "models/urdf/hrm18.urdf"', 'urdf = "models/urdf/hrm18.urdf"\nmax_bend_deg = 30'
    )
    p = parse_problem(text)
    np.testing.assert_allclose(np.degrees(p.robot.max_bend), 30.0)
    assert "max_bend_deg" in _bad(text.replace("max_bend_deg = 30", "max_bend_deg = 120"))


def test_link_radius_override_changes_collision_geometry():
    text = GOOD.replace(
        'urdf = "models/urdf/hrm18.urdf"', 'urdf = "models/urdf/hrm18.urdf"\nlink_radius = 0.03'
    )
    p = parse_problem(text)
    assert p.robot.link_radius == pytest.approx(0.03)
    radii = {
        round(g.geometry.radius, 6)
        for g in p.robot.collision_model.geometryObjects
        if hasattr(g.geometry, "radius")
    }
    assert radii == {0.03}


def test_cli_bad_problem_exit_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace("radius = 0.04", "radius = -0.04"))
    proc = subprocess.run(
        [sys.executable, "-m", "hrm_opt.apps.cli", "solve", str(path), "--method", "inflation"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "obstacles[0].radius" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_readme_example_parses():
    text = (ROOT / "problems" / "README.md").read_text()
    start = text.index("```toml") + len("```toml")
    example = text[start : text.index("```", start)]
    p = parse_problem(example, "README example", base_dir=Path(ROOT / "problems"))
    assert len(p.scene) >= 1


def test_content_hash_covers_referenced_files(tmp_path):
    """Editing a mesh (or the URDF) a problem uses changes its id; moving it does not."""
    import shutil

    from hrm_opt.problem.problem import load_problem

    src = ROOT / "problems"
    for sub in ("a", "b"):
        d = tmp_path / sub
        (d / "meshes").mkdir(parents=True)
        shutil.copy(src / "blade_row.toml", d / "blade_row.toml")
        for f in (src / "meshes").glob("blade_row_*.stl"):
            shutil.copy(f, d / "meshes" / f.name)
    h_a = load_problem(tmp_path / "a" / "blade_row.toml").content_hash
    h_b = load_problem(tmp_path / "b" / "blade_row.toml").content_hash
    assert h_a == h_b  # same content, different folder
    mesh = tmp_path / "b" / "meshes" / "blade_row_2.stl"
    data = bytearray(mesh.read_bytes())  # binary STL: nudge one vertex coordinate's last byte
    data[96] ^= 0x01
    mesh.write_bytes(bytes(data))
    assert load_problem(tmp_path / "b" / "blade_row.toml").content_hash != h_a
