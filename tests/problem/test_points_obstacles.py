# ruff: noqa: E501  (a table of problem-file snippets, kept one per line)
"""``type = "points"`` obstacles in problem files: a cloud file or a simulated sensor."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt import load_problem
from hrm_opt.exceptions import BadInputError

HEAD = """
name = "pc"
[robot]
urdf = "hrm18"
[task]
kind = "traverse"
goal = [2.05, 0.0, 0.0]
[task.reference]
kind = "waypoints"
points = [[1.03, 0.0, 0.0], [2.05, 0.0, 0.0]]
"""


def _write(tmp_path, obstacle: str):
    (tmp_path / "c.npy").write_bytes(b"")
    np.save(tmp_path / "cloud.npy", np.array([[1.5, 0.3, 0.0], [1.5, 0.31, 0.0]]))
    path = tmp_path / "p.toml"
    path.write_text(HEAD + "\n[[obstacles]]\n" + obstacle)
    return path


def test_the_shipped_scan_problem_holds_the_sensed_posts():
    p = load_problem("paper_cylinders_scan")
    (cloud,) = p.scene.obstacles
    assert cloud.kind == "points" and len(cloud.points) == 13843
    assert cloud.resolution == 0.002 and cloud.noise == 0.0005
    assert "paper_cylinders_posts.npy" in cloud.source and "mesh:posts_scan" in p.files


@pytest.mark.parametrize(
    ("text", "field", "fragment"),
    [
        ('type = "points"\nfile = "cloud.npy"\nresolution = 0.06', "obstacles[0].resolution",
         "must not exceed the link radius 50.0 mm"),
        ('type = "points"\nfile = "cloud.npy"\nresolution = 0.0', "obstacles[0].resolution", ">= 0.0001"),
        ('type = "points"\nresolution = 0.002', "obstacles[0].file", "`file` or a `[sensor]`"),
        ('type = "points"\nfile = "cloud.npy"\nresolution = 0.002\n[obstacles.sensor]\nmesh = "x.stl"\n'
         "spacing = 0.01", "obstacles[0].file", "not both"),
        ('type = "points"\nfile = "c.npy"\nresolution = 0.002', "obstacles[0].file", "cannot read"),
        ('type = "points"\nfile = "none.xyz"\nresolution = 0.002', "obstacles[0].file", "not found"),
        ('type = "points"\nresolution = 0.002\n[obstacles.sensor]\nmesh = "none.stl"\nspacing = 0.01',
         "obstacles[0].sensor.mesh", "not found"),
        ('type = "points"\nresolution = 0.002\n[obstacles.sensor]\nmesh = "meshes/blade_row_0.stl"\n'
         "spacing = 0.01\ndropout = 1.0", "obstacles[0].sensor.dropout", "<="),
        ('type = "points"\nresolution = 0.002\n[obstacles.sensor]\nmesh = "meshes/blade_row_0.stl"\n'
         "spacing = 0.01\nlense = 2", "obstacles[0].sensor", "lense"),
    ],
)  # fmt: skip
def test_bad_point_obstacles_name_the_file_and_field(tmp_path, text, field, fragment):
    path = _write(tmp_path, text)
    with pytest.raises(BadInputError) as exc:
        load_problem(path)
    msg = str(exc.value)
    assert exc.value.field.startswith(field), msg
    assert fragment in msg and "p.toml" in msg and "\n" not in msg


def test_a_sensor_table_scans_a_shipped_mesh_from_its_viewpoint(tmp_path):
    text = ('type = "points"\nname = "blade"\nresolution = 0.004\n[obstacles.sensor]\n'
            'mesh = "meshes/blade_row_0.stl"\nspacing = 0.01\nnoise = 0.0005\n'
            "viewpoint = [0.5, 0.0, 0.0]\nseed = 3")  # fmt: skip
    p = load_problem(_write(tmp_path, text))
    (cloud,) = p.scene.obstacles
    assert cloud.noise == 0.0005 and np.isfinite(cloud.gap) and cloud.gap > 0
    from hrm_opt.problem import problem as problem_module

    problem_module._SCANS.clear()  # scanned again, not the scan kept from the first load
    again = load_problem(tmp_path / "p.toml").scene.obstacles[0]
    assert np.array_equal(cloud.points, again.points)  # seeded: the same cloud every load


@pytest.mark.slow
def test_a_motion_certified_against_the_cloud_clears_the_true_posts_up_to_the_gap():
    """The documented bound: planned and certified against the sensed posts, the motion's
    clearance from the true posts is at least the certified one minus the cloud's gap."""
    from hrm_opt import solve
    from hrm_opt.certify.certifier import certify_trajectory
    from hrm_opt.geometry.pointcloud import cloud_gap

    sensed, truth = load_problem("paper_cylinders_scan"), load_problem("paper_cylinders")
    r = solve(sensed, "geometric")
    assert r.success, r.message
    true_cert = certify_trajectory(truth, r.d, r.q)
    pts = np.vstack([o.surface_points(0.002) for o in truth.scene.obstacles])
    gap = cloud_gap(sensed.scene.obstacles[0].world_points, pts[np.abs(pts[:, 2]) < 0.14])
    assert gap < 0.0115  # the figure problems/paper_cylinders_scan.toml states (11.4 mm)
    assert true_cert.min_clearance_m >= r.min_clearance_m - gap
    assert true_cert.min_clearance_m > 0  # and here the posts are cleared
