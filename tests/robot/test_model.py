"""HRM: structure discovery, nodes and their inverse, limits, bad models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.exceptions import BadInputError, UnsupportedModelError
from hrm_opt.robot.model import HRM, JointLimitError

from ..conftest import DATA


def test_nodes_are_link_length_apart(any_robot):
    rng = np.random.default_rng(3)
    for _ in range(20):
        nodes = any_robot.nodes(any_robot.random_configuration(rng))
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(nodes, axis=0), axis=1), any_robot.link_lengths, atol=1e-12
        )


def test_nodes_round_trip_random(any_robot):
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        q = any_robot.random_configuration(rng)
        nodes = any_robot.nodes(q)
        yaw = q[1] if any_robot.has_platform else 0.0
        q2 = any_robot.q_from_nodes(nodes, yaw=yaw)
        worst = max(worst, float(np.abs(any_robot.nodes(q2) - nodes).max()))
        if not any_robot.has_platform:
            np.testing.assert_allclose(q2, q, atol=1e-9)
    assert worst < 1e-9


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=16, max_size=16))
def test_nodes_round_trip_property(hrm16, angles):
    q = np.array(angles) * hrm16.max_bend[0] / math.sqrt(2)
    nodes = hrm16.nodes(q)
    np.testing.assert_allclose(hrm16.nodes(hrm16.q_from_nodes(nodes)), nodes, atol=1e-9)


def test_platform_travel_recovered(hrm18):
    q = hrm18.neutral()
    q[0] = 1.234
    q[1] = 0.3
    q[2:] = 0.1
    q2 = hrm18.q_from_nodes(hrm18.nodes(q), yaw=0.3)
    np.testing.assert_allclose(q2, q, atol=1e-12)


def test_bend_violation_is_reported_not_clipped(hrm16):
    nodes = hrm16.nodes(hrm16.neutral())
    L = hrm16.link_length
    # bend the chain by 80 deg at joint 4 (limit 60 deg)
    ang = math.radians(80.0)
    direction = np.array([math.cos(ang), math.sin(ang), 0.0])
    for k in range(4, 9):
        nodes[k] = nodes[3] + (k - 3) * L * direction
    with pytest.raises(JointLimitError) as info:
        hrm16.q_from_nodes(nodes)
    err = info.value
    assert any(v.kind == "bend" and v.joint == "u4" for v in err.violations)
    assert "u4" in str(err)
    q = hrm16.q_from_nodes(nodes, strict=False)
    assert hrm16.bend_angles(q)[3] == pytest.approx(ang)  # unclipped
    np.testing.assert_allclose(hrm16.nodes(q), nodes, atol=1e-12)


def test_wrong_link_length_is_rejected(hrm16):
    nodes = hrm16.nodes(hrm16.neutral())
    nodes[5:] += [0.01, 0, 0]
    with pytest.raises(BadInputError, match="link 5"):
        hrm16.q_from_nodes(nodes)
    with pytest.raises(BadInputError, match="shape"):
        hrm16.q_from_nodes(nodes[:-1])
    nodes[2, 1] = np.nan
    with pytest.raises(BadInputError, match="NaN"):
        hrm16.q_from_nodes(nodes)


def test_limit_violations(hrm16):
    q = hrm16.neutral()
    assert hrm16.limit_violations(q) == []
    q[0] = 1.2  # 68.8 deg > 60 deg axis limit and bend limit
    kinds = {(v.joint, v.kind) for v in hrm16.limit_violations(q)}
    assert ("u1_z", "position") in kinds and ("u1", "bend") in kinds


def test_bend_angles_match_geometry(hrm16):
    rng = np.random.default_rng(11)
    q = hrm16.random_configuration(rng)
    nodes = hrm16.nodes(q)
    d = np.diff(nodes, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    geometric = np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1))
    np.testing.assert_allclose(hrm16.bend_angles(q)[1:], geometric, atol=1e-9)


def test_with_max_bend(hrm16):
    tighter = hrm16.with_max_bend(math.radians(30))
    np.testing.assert_allclose(tighter.max_bend, math.radians(30))
    np.testing.assert_allclose(hrm16.max_bend, math.radians(60))  # original untouched
    with pytest.raises(BadInputError):
        hrm16.with_max_bend(math.radians(120))


def test_base_pose_applies_to_collision_geometry():
    from ..conftest import URDF_DIR

    robot = HRM.from_urdf(URDF_DIR / "hrm18.urdf", base_position=(1, 2, 3), base_yaw=0.0)
    assert robot.nodes(robot.neutral())[0] == pytest.approx([1, 2, 3])


@pytest.mark.parametrize(
    ("fname", "pattern"),
    [
        ("arm6dof.urdf", "not a chain of universal joints.*shoulder_pan"),
        ("malformed.urdf", "not a valid URDF"),
        ("missing.urdf", "not found"),
    ],
)
def test_unsupported_urdfs(fname, pattern):
    with pytest.raises(BadInputError, match=pattern):
        HRM.from_urdf(DATA / fname)


def test_unsupported_is_a_bad_input_error():
    with pytest.raises(UnsupportedModelError):
        HRM.from_urdf(DATA / "arm6dof.urdf")


def test_missing_tip_frame():
    from ..conftest import URDF_DIR

    with pytest.raises(UnsupportedModelError, match="tip frame"):
        HRM.from_urdf(URDF_DIR / "hrm16.urdf", tip_frame="camera")
