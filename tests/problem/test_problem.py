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
        # issue 14: numbers out of physical sense refused before any arithmetic on them
        ('name = "t"\n', 'name = "t"\n[base]\nposition = [1e308, 0, 0]\n', "base.position",
         "within +-1000"),
        ("center = [1.5, 0.2, 0]", "center = [1.5, 1e300, 0]", "obstacles[0].center", "+-1000"),
        ("radius = 0.04", "radius = 1e300", "obstacles[0].radius", "must be <= 1000"),
        ("goal = [1.9, 0.0, 0.0]", "goal = [1e200, 0.0, 0.0]", "task.goal", "+-1000"),
        ("points = [[1.4, 0.0, 0.0]]", "points = [[2311242480243441.0, 0.0, 0.0]]",
         "task.reference.points[0]", "within +-1000 m"),
        ("points = [[1.4, 0.0, 0.0]]", "points = [[1.4, 0.0, 0.0], [500.0, 0.0, 0.0]]",
         "task.reference.points[1]", "out of reach: 497.000 m"),
        ("goal = [1.9, 0.0, 0.0]", "goal = [1.03, 0.0, 0.0]", "task.goal",
         "is where the tip starts (2.0 mm from it"),
        ("goal = [1.9, 0.0, 0.0]", "goal = [1.9, 0.0, 0.0]\ngoal_tolerance = 7.0",
         "task.goal_tolerance", "must be <= 0.5"),
        ('kind = "waypoints"\npoints = [[1.4, 0.0, 0.0]]',
         'kind = "planner"\nseed = 4294967296', "task.reference.seed", "must be <= 4294967295"),
        ('kind = "waypoints"\npoints = [[1.4, 0.0, 0.0]]',
         'kind = "planner"\ntime_limit = 1e9', "task.reference.time_limit", "must be <= 86400"),
        ('kind = "waypoints"\npoints = [[1.4, 0.0, 0.0]]',
         'kind = "sine"\namplitude = 0.05\nwavelength = 0.5\nlength = 1e9',
         "task.reference.length", "must be <= 100"),
        ('name = "t"\n', 'name = "t"\n[drive]\nrho = -1\n', "drive.rho", "must be in (0, 1] m"),
        ('name = "t"\n', 'name = "t"\n[drive]\ncable_angles_deg = ["a", "b"]\n',
         "drive.cable_angles_deg", "at least two finite angles"),
        ('name = "t"\n', 'name = "t"\n[limits]\nyaw_rate = 1e300\n', "limits.yaw_rate",
         "must be <= 1000"),
    ],
)  # fmt: skip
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


def test_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    p = load_problem(f)
    assert p.name == "t" and not p.text.startswith("\ufeff")
    assert parse_problem("\ufeff" + GOOD, "s.toml").content_hash == p.content_hash


def test_huge_numbers_print_no_numpy_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (overflow) would raise here
        for text in (
            GOOD.replace('name = "t"\n', 'name = "t"\n[base]\nposition = [1e308, 0, 0]\n'),
            GOOD.replace("goal = [1.9, 0.0, 0.0]", "goal = [1e308, 1e308, 0.0]"),
            GOOD.replace("axis = [0, 0, 1]", "axis = [1e-320, 0, 0]"),
        ):
            with pytest.raises(BadInputError):
                parse_problem(text, "big.toml")


def test_a_file_that_is_not_a_mesh_is_one_line(tmp_path, capfd):
    (tmp_path / "junk.stl").write_text("this is not a mesh\n")
    text = GOOD.replace(
        'type = "cylinder"\ncenter = [1.5, 0.2, 0]\naxis = [0, 0, 1]\nradius = 0.04\nlength = 0.5',
        'type = "mesh"\nfile = "junk.stl"',
    )
    f = tmp_path / "m.toml"
    f.write_text(text)
    with pytest.raises(BadInputError) as exc:
        load_problem(f)
    message = str(exc.value)
    assert "\n" not in message
    assert message.startswith(str(f)) and "field 'obstacles[0].file'" in message
    assert "cannot read mesh junk.stl" in message and "From file" not in message
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # the loader's own stderr output is captured
