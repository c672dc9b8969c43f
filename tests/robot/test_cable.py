"""f2: cable lengths vs the composition of transforms, Jacobian, inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.robot.cable import CableDrive, CableModel, joint_cable_jacobian, joint_cable_lengths


def _composed_lengths(robot, cables, q):
    """Cable lengths from the robot's own Pinocchio transforms (no closed form)."""
    d = robot.forward(q)
    m = robot.model
    out = []
    for uj in robot.joints:
        j1, j2 = uj.joint_ids
        r_pre = (d.oMi[m.parents[j1]] * m.jointPlacements[j1]).rotation
        r_post = d.oMi[j2].rotation @ m.jointPlacements[j2].rotation.T
        a, e = uj.axis_first, uj.link_direction
        x = np.cross(a, e)
        centre = d.oMi[j1].translation
        for phi in cables.drive.phi:
            hole = cables.drive.rho * (np.cos(phi) * x + np.sin(phi) * a)
            m_i = centre - cables.drive.h * r_pre @ e + r_pre @ hole
            n_i = centre + cables.drive.h * r_post @ e + r_post @ hole
            out.append(np.linalg.norm(n_i - m_i))
    return np.array(out)


def _paper_eq4(tm, tn, h):
    cm, sm, cn, sn = math.cos(tm), math.sin(tm), math.cos(tn), math.sin(tn)
    return np.array(
        [
            [cm, sm * sn, sm * cn, h * sm * cn],
            [0, cn, -sn, -h * sn],
            [-sm, cm * sn, cm * cn, h + h * cm * cn],
            [0, 0, 0, 1],
        ]
    )


def test_eq4_is_the_composition():
    import pinocchio as pin

    h = 0.02
    for tm, tn in [(0.3, -0.5), (-1.0, 0.2), (0.0, 0.0)]:
        trans = pin.SE3(np.eye(3), np.array([0, 0, h]))
        rot = pin.SE3(pin.exp3(np.array([0, tm, 0])) @ pin.exp3(np.array([tn, 0, 0])), np.zeros(3))
        composed = (trans * rot * trans).homogeneous
        np.testing.assert_allclose(composed, _paper_eq4(tm, tn, h), atol=1e-14)


def test_closed_form_matches_composition(any_robot):
    cables = CableModel(any_robot)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = any_robot.random_configuration(rng)
        np.testing.assert_allclose(
            cables.lengths(q), _composed_lengths(any_robot, cables, q), atol=1e-12
        )


def test_rest_lengths(hrm16):
    cables = CableModel(hrm16)
    assert cables.n_cables == 24
    np.testing.assert_allclose(cables.lengths(hrm16.neutral()), 2 * cables.drive.h)


def test_jacobian_against_central_differences(any_robot):
    cables = CableModel(any_robot)
    rng = np.random.default_rng(1)
    eps = 1e-6
    for _ in range(20):
        q = any_robot.random_configuration(rng)
        J = cables.jacobian(q)
        fd = np.array(
            [
                (cables.lengths(q + eps * e) - cables.lengths(q - eps * e)) / (2 * eps)
                for e in np.eye(any_robot.nq)
            ]
        ).T
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_joint_jacobian_against_casadi():
    import casadi as ca

    drive = CableDrive()
    tm, tn = ca.SX.sym("tm"), ca.SX.sym("tn")
    rows = []
    for phi in drive.phi:
        cm, sm, cn, sn = ca.cos(tm), ca.sin(tm), ca.cos(tn), ca.sin(tn)
        x = (
            drive.rho * math.cos(phi) * (cm - 1)
            + drive.h * sm * cn
            + drive.rho * math.sin(phi) * sm * sn
        )
        y = drive.rho * math.sin(phi) * (cn - 1) - drive.h * sn
        z = (
            drive.h * (cm * cn + 1)
            - drive.rho * math.cos(phi) * sm
            + drive.rho * math.sin(phi) * cm * sn
        )
        rows.append(ca.sqrt(x**2 + y**2 + z**2))
    L = ca.vertcat(*rows)
    f = ca.Function("f", [tm, tn], [L, ca.jacobian(L, ca.vertcat(tm, tn))])
    for a, b in [(0.2, -0.4), (-0.7, 0.1), (0.5, 0.5)]:
        value, jac = f(a, b)
        np.testing.assert_allclose(
            joint_cable_lengths([a], [b], drive)[0], np.asarray(value).ravel(), atol=1e-14
        )
        np.testing.assert_allclose(
            joint_cable_jacobian([a], [b], drive)[0], np.asarray(jac), atol=1e-13
        )


def test_inverse_round_trip(any_robot):
    cables = CableModel(any_robot)
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = any_robot.random_configuration(rng)
        q_back = cables.inverse(
            cables.lengths(q),
            q0=np.where(np.isin(np.arange(any_robot.nq), any_robot.arm_q_indices), 0.0, q),
        )
        np.testing.assert_allclose(q_back, q, atol=1e-9)


def test_inverse_rejects_impossible_lengths(hrm16):
    cables = CableModel(hrm16)
    lengths = cables.lengths(hrm16.neutral())
    lengths[4] = 1.0  # a metre of cable in a 4 cm joint
    with pytest.raises(BadInputError, match="joint 2"):
        cables.inverse(lengths)
    with pytest.raises(BadInputError, match="finite"):
        cables.inverse(np.full(24, np.nan))


def test_drive_limits_and_validation():
    drive = CableDrive(screw_lead=0.004, motor_max_speed_rpm=3000, motor_max_accel_rps2=50)
    assert drive.max_cable_speed == pytest.approx(0.2)
    assert drive.max_cable_accel == pytest.approx(0.2)
    with pytest.raises(BadInputError, match="rho"):
        CableDrive(rho=-0.01)
    with pytest.raises(BadInputError, match="screw_lead"):
        CableDrive(screw_lead=float("nan"))
