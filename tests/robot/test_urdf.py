"""The URDF generator and the committed models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.problem.shipped import shipped_urdf_path
from hrm_opt.robot.model import HRM
from hrm_opt.robot.urdf import DEFAULT_MODELS, HRMSpec, PlatformSpec, hrm_urdf

from ..conftest import URDF_DIR


@pytest.mark.parametrize("fname", sorted(DEFAULT_MODELS))
def test_committed_models_equal_generator_output(fname):
    committed = (URDF_DIR / fname).read_text()
    assert committed == hrm_urdf(DEFAULT_MODELS[fname]), (
        f"models/urdf/{fname} is stale: run `hrm-opt model write models/urdf`"
    )
    assert shipped_urdf_path(fname).read_text() == committed  # the package data is that file


def test_generator_is_deterministic():
    assert hrm_urdf(HRMSpec()) == hrm_urdf(HRMSpec())


def test_paper_prototype_dimensions(hrm16, hrm18):
    for robot in (hrm16, hrm18):
        assert robot.n_joints == 8
        assert robot.link_length == pytest.approx(0.1285, abs=1e-12)
        assert robot.link_radius == pytest.approx(0.05, abs=1e-12)
        np.testing.assert_allclose(robot.tip_pose(robot.neutral()).translation, [1.028, 0, 0])
    assert hrm16.nq == 16 and not hrm16.has_platform
    assert hrm18.nq == 18 and hrm18.has_platform


def test_table_ii_axis_order(hrm16):
    # Table II: (z, y) at 0, (y, z) at L_D, (z, y) at 2 L_D, ...
    names = hrm16.joint_names
    assert names[:6] == ["u1_z", "u1_y", "u2_y", "u2_z", "u3_z", "u3_y"]
    twists = hrm16.poe.twists
    L = hrm16.link_length
    for i, (w_expected, x) in enumerate(
        [((0, 0, 1), 0), ((0, 1, 0), 0), ((0, 1, 0), L), ((0, 0, 1), L), ((0, 1, 0), 7 * L)]
    ):
        j = i if i < 4 else 14
        np.testing.assert_allclose(twists[j, 3:], w_expected, atol=1e-12)
        # v = -w x q with q = (x, 0, 0)
        np.testing.assert_allclose(twists[j, :3], -np.cross(w_expected, [x, 0, 0]), atol=1e-12)


@pytest.mark.parametrize("n_joints", [3, 6, 12])
def test_other_arms_are_discovered(tmp_path, n_joints):
    spec = HRMSpec(
        name=f"arm{n_joints}",
        n_joints=n_joints,
        link_length=0.09,
        link_radius=0.03,
        joint_limit_deg=40.0,
    )
    path = tmp_path / "arm.urdf"
    path.write_text(hrm_urdf(spec))
    robot = HRM.from_urdf(path)
    assert robot.n_joints == n_joints
    assert robot.nq == 2 * n_joints
    assert robot.link_length == pytest.approx(0.09)
    assert robot.link_radius == pytest.approx(0.03)
    np.testing.assert_allclose(robot.max_bend, math.radians(40.0))
    np.testing.assert_allclose(robot.nodes(robot.neutral())[-1], [0.09 * n_joints, 0, 0])


def test_platform_model_moves_the_arm(tmp_path):
    path = tmp_path / "mob.urdf"
    path.write_text(hrm_urdf(HRMSpec(n_joints=4, platform=PlatformSpec(travel_max=2.0))))
    robot = HRM.from_urdf(path, base_position=(1.0, 2.0, 0.5), base_yaw=math.pi / 2)
    q = robot.neutral()
    q[0] = 0.7  # travel along the heading (world +y here)
    nodes = robot.nodes(q)
    np.testing.assert_allclose(nodes[0], [1.0, 2.7, 0.5], atol=1e-12)
    np.testing.assert_allclose(nodes[-1], [1.0, 2.7 + 4 * 0.1285, 0.5], atol=1e-12)
    q[1] = -math.pi / 2  # yaw back to world +x
    np.testing.assert_allclose(robot.nodes(q)[-1], [1.0 + 4 * 0.1285, 2.7, 0.5], atol=1e-12)


def test_bad_specs_are_rejected():
    with pytest.raises(ValueError, match="n_joints"):
        HRMSpec(n_joints=0)
    with pytest.raises(ValueError, match="link_length"):
        HRMSpec(link_length=-1.0)
    with pytest.raises(ValueError, match="90"):
        HRMSpec(joint_limit_deg=95.0)


def test_module_cli_writes_models(tmp_path):
    from hrm_opt.apps.cli import main

    assert main(["model", "write", str(tmp_path)]) == 0
    for fname in DEFAULT_MODELS:
        assert (tmp_path / fname).read_text() == (URDF_DIR / fname).read_text()
    out = tmp_path / "x.urdf"
    assert main(["model", "generate", "--joints", "6", "-o", str(out)]) == 0
    assert HRM.from_urdf(out).n_joints == 6
    assert main(["model", "generate", "--link-length", "-1"]) == 2
