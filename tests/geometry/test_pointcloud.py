"""Point-cloud obstacles: reading clouds, the octree's distance, the rows' pad, the sensor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.pointcloud import PointCloud, cloud_gap, load_points
from hrm_opt.problem.sensor import sense_surface

RNG = np.random.default_rng(7)
PTS = RNG.uniform(-0.2, 0.2, (300, 3))


@pytest.mark.parametrize("suffix", [".npy", ".xyz", ".ply", ".pcd"])
def test_every_format_reads_back_the_points(tmp_path, suffix):
    path = tmp_path / f"cloud{suffix}"
    if suffix == ".npy":
        np.save(path, PTS)
    elif suffix == ".xyz":
        np.savetxt(path, np.column_stack([PTS, np.ones(len(PTS))]))  # extra columns ignored
    elif suffix == ".ply":
        import trimesh

        trimesh.PointCloud(PTS).export(path)
    else:
        from pypcd4 import PointCloud as Pcd

        Pcd.from_xyz_points(PTS.astype(np.float32)).save(path)
    got = load_points(path)
    tol = 1e-6 if suffix in (".pcd",) else 1e-9
    assert got.shape == PTS.shape and np.allclose(got, PTS, atol=tol)


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda p: np.save(p.with_suffix(".npy"), np.zeros((0, 3))), "is empty"),
        (lambda p: np.save(p.with_suffix(".npy"), np.array([[0, 0, np.nan]])), "non-finite"),
        (lambda p: np.save(p.with_suffix(".npy"), np.zeros((5, 2))), "expected (N, 3)"),
        (lambda p: p.with_suffix(".xyz").write_text("1 2\n"), "expected (N, 3)"),
        (lambda p: p.with_suffix(".xyz").write_text("a b c\n"), "cannot read"),
    ],
)
def test_bad_clouds_are_refused_in_one_line_naming_the_file(tmp_path, make, fragment):
    base = tmp_path / "bad"
    make(base)
    path = next(tmp_path.iterdir())
    with pytest.raises(BadInputError) as exc:
        load_points(path)
    assert fragment in str(exc.value) and path.name in str(exc.value)
    assert "\n" not in str(exc.value) and exc.value.field == "file"


def test_missing_or_unknown_files_are_refused(tmp_path):
    with pytest.raises(BadInputError, match="not found"):
        load_points(tmp_path / "none.npy")
    (tmp_path / "c.las").write_text("x")
    with pytest.raises(BadInputError, match="unknown file type"):
        load_points(tmp_path / "c.las")


def test_the_octree_distance_is_within_a_voxel_diagonal_below_the_points():
    """coal's distance to the octree (what the certifier measures) is at most the distance
    to the points and at least that minus sqrt(3) resolution (a brute-force check)."""
    import coal

    from hrm_opt.certify.scene import coal_geometry

    res = 0.01
    cloud = PointCloud.make("c", PTS, res)
    tree = coal_geometry("points", cloud)
    probe = coal.Sphere(1e-9)
    req = coal.DistanceRequest()
    queries = RNG.uniform(-0.5, 0.5, (200, 3))
    d_pts = np.linalg.norm(queries[:, None] - PTS[None], axis=2).min(axis=1)
    d_oct = np.array([coal.distance(tree, coal.Transform3s(), probe,
                                    coal.Transform3s(np.eye(3), q), req, coal.DistanceResult())
                      for q in queries])  # fmt: skip
    far = d_pts > 2 * res  # (inside a voxel coal reports penetration)
    assert np.all(d_oct[far] <= d_pts[far] + 1e-9)
    assert np.all(d_oct[far] >= d_pts[far] - math.sqrt(3) * res - 1e-9)
    assert far.sum() > 100


def test_the_corner_rows_keep_the_pad_from_every_point():
    """The 3DSE clearance of a corner against a cloud (the planners' smooth form) is a lower
    bound of the exact 3DSE's distance to the points minus the pad, and close to it."""
    from hrm_opt.constraints.corner_clearance import SceneClearance
    from hrm_opt.geometry.envelope import SafetyEnvelope
    from hrm_opt.geometry.scene import Scene

    L, r = 0.1285, 0.05
    t_prev, t_c = np.array([-L, 0.0, 0.0]), np.zeros(3)
    a = math.radians(40)
    t_next = L * np.array([math.cos(a), math.sin(a), 0.0])
    pts = RNG.uniform([-0.2, -0.2, -0.1], [0.2, 0.25, 0.1], (4000, 3))
    env = SafetyEnvelope.from_nodes(t_prev, t_c, t_next, L, r)
    exact = env.signed_distance(pts)
    pts = pts[exact > 0.003]  # a cloud the corner clears
    exact = exact[exact > 0.003]
    cloud = PointCloud.make("c", pts, 0.002, noise=0.0005)
    sc = SceneClearance(Scene([cloud]), L, r)
    value = sc.corner(t_prev, t_c, t_next).value
    pad = math.sqrt(3) * 0.002 + 3 * 0.0005  # a voxel's diagonal and three sigma
    assert cloud.pad == pytest.approx(pad)
    truth = float(exact.min()) - pad
    assert value <= truth + 1e-9
    assert value >= truth - 0.01


def test_the_sensor_sees_only_the_side_facing_it_and_drops_and_blurs_as_told():
    from hrm_opt.geometry.obstacles import Sphere

    c, R, D = np.zeros(3), 0.1, 1.0
    v, f = Sphere.make("s", c, R).triangles(48)
    eye = np.array([D, 0.0, 0.0])
    cloud, truth = sense_surface(v, f, spacing=0.004, viewpoint=eye, seed=1)
    normals = (cloud - c) / np.linalg.norm(cloud - c, axis=1)[:, None]
    facing = np.einsum(
        "ij,ij->i", normals, (eye - cloud) / np.linalg.norm(eye - cloud, axis=1)[:, None]
    )
    # facing the eye, up to the facets' tilt from the smooth sphere near the silhouette
    assert np.all(facing > -math.sin(math.radians(4)))
    assert np.mean(facing > 0) > 0.99
    cap = (1 - R / D) / 2  # the fraction of a sphere's area seen from D
    assert abs(len(cloud) / len(truth) - cap) < 0.03
    dropped, _ = sense_surface(v, f, spacing=0.004, dropout=0.3, seed=1)
    assert abs(len(dropped) / len(truth) - 0.7) < 0.03
    noisy, exact = sense_surface(v, f, spacing=0.004, noise=0.001, seed=1)
    assert np.std(noisy - exact) == pytest.approx(0.001, rel=0.05)
    assert cloud_gap(exact, exact) == 0.0


def test_bad_sensor_settings_and_resolutions_are_refused():
    from hrm_opt.geometry.obstacles import Sphere

    v, f = Sphere.make("s", np.zeros(3), 0.1).triangles(16)
    for kw, field in (({"spacing": 0.0}, "spacing"), ({"spacing": 0.01, "dropout": 1.0}, "dropout"),
                      ({"spacing": 0.01, "noise": -1.0}, "noise")):  # fmt: skip
        with pytest.raises(BadInputError) as exc:
            sense_surface(v, f, **kw)
        assert exc.value.field == field
    with pytest.raises(BadInputError, match="give a spacing of at least") as exc:
        sense_surface(v, f, spacing=1e-5)  # 1.2e9 points: refused before any is laid
    assert exc.value.field == "spacing"
    for res in (0.0, 1e-300, math.nan):
        with pytest.raises(BadInputError, match="at least 0.1 mm"):
            PointCloud.make("c", PTS, res)
