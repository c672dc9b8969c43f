"""f1 three ways: Pinocchio vs product of exponentials vs CasADi, and Jacobians."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hrm_opt.robot.kinematics import POEKinematics, skew


def _configs(robot, n=200, seed=0):
    rng = np.random.default_rng(seed)
    return [robot.random_configuration(rng, scale=1.3) for _ in range(n)]


def test_three_way_fk_agree(any_robot):
    poe, cas = any_robot.poe, any_robot.casadi
    worst_poe = worst_cas = 0.0
    for q in _configs(any_robot):
        T = any_robot.tip_pose(q).homogeneous
        worst_poe = max(worst_poe, float(np.abs(poe.fk(q) - T).max()))
        p, R = cas.tip(q)
        worst_cas = max(
            worst_cas, float(np.abs(p - T[:3, 3]).max()), float(np.abs(R - T[:3, :3]).max())
        )
        np.testing.assert_allclose(cas.nodes(q), any_robot.nodes(q), atol=1e-10)
    assert worst_poe < 1e-10
    assert worst_cas < 1e-10


def test_casadi_jacobian_matches_pinocchio(any_robot):
    for q in _configs(any_robot, n=50, seed=1):
        np.testing.assert_allclose(
            any_robot.casadi.jacobian(q), any_robot.frame_jacobian(q), atol=1e-9
        )


def test_poe_space_jacobian_matches_pinocchio(any_robot):
    for q in _configs(any_robot, n=20, seed=2):
        Js = any_robot.poe.space_jacobian(q)
        J = pin.computeFrameJacobian(
            any_robot.model, any_robot.data, q, any_robot.tip_frame_id, pin.WORLD
        )
        np.testing.assert_allclose(Js, J, atol=1e-10)


def test_twist_exp_against_pinocchio_exp6():
    rng = np.random.default_rng(5)
    for _ in range(20):
        w = rng.normal(size=3)
        w /= np.linalg.norm(w)
        v = rng.normal(size=3)
        theta = rng.uniform(-2, 2)
        T = POEKinematics.twist_exp(np.concatenate([v, w]), theta)
        np.testing.assert_allclose(
            T, pin.exp6(pin.Motion(v * theta, w * theta)).homogeneous, atol=1e-12
        )


def test_skew_is_cross_product():
    a, b = np.array([0.3, -1.2, 2.0]), np.array([1.0, 0.5, -0.7])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))
