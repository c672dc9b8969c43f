"""Blade geometry: closed, outward meshes; the committed STL files are up to date."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.geometry.obstacles import Mesh
from hrm_opt.problem.blades import BladeRowSpec, blade_angles, blade_row_meshes

from ..conftest import ROOT


def test_blades_are_closed_and_outward():
    import trimesh

    for v, f in blade_row_meshes():
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.volume > 0


def test_passage_on_the_centre_line():
    # half a pitch offset: blades straddle psi = 0, where the arm enters
    ang = np.degrees(blade_angles(BladeRowSpec()))
    assert np.min(np.abs(ang)) == pytest.approx(360 / 16 / 2)


def test_committed_meshes_match_the_generator():
    meshes = blade_row_meshes()
    for i, (v, f) in enumerate(meshes):
        path = ROOT / "problems" / "meshes" / f"blade_row_{i}.stl"
        loaded = Mesh.from_file(f"b{i}", path)
        # STL stores float32 and de-duplicates vertices: compare as point sets
        got = np.unique(np.round(loaded.vertices, 5), axis=0)
        want = np.unique(np.round(v.astype(np.float32).astype(float), 5), axis=0)
        assert got.shape == want.shape, "regenerate with hrm_opt.problem.blades.write_blade_row"
        np.testing.assert_allclose(got, want, atol=2e-5)
        assert len(loaded.faces) == len(f)
