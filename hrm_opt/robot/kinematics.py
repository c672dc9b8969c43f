"""Forward kinematics f1 three ways: Pinocchio, product of exponentials, CasADi.

* Pinocchio (``HRM.forward``) is the reference.
* :class:`POEKinematics` is the paper's eq. (1)-(2): the space twists
  ``xi_i = (v_i, w_i)`` with ``v_i = -w_i x q_i`` are read off the model at the zero
  configuration, and ``T(q) = exp(xi_1 q_1) ... exp(xi_n q_n) T(0)``, written in
  numpy. (The printed skew matrix under eq. (1) repeats ``w_2``; the correct one is
  ``[[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]]``.)
* :class:`CasadiKinematics` builds a CasADi expression graph from the model's joint
  placements and joint types (the PyPI ``pin`` wheel has no ``pinocchio.casadi``), so
  optimisers get exact derivatives.

All three agree to 1e-10 (tested on random configurations of both URDFs).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from hrm_opt.exceptions import UnsupportedModelError

__all__ = ["POEKinematics", "CasadiKinematics", "skew"]

_AXIS = {
    "JointModelRX": ("revolute", (1.0, 0.0, 0.0)),
    "JointModelRY": ("revolute", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("revolute", (0.0, 0.0, 1.0)),
    "JointModelPX": ("prismatic", (1.0, 0.0, 0.0)),
    "JointModelPY": ("prismatic", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("prismatic", (0.0, 0.0, 1.0)),
}


def _joint_kind(jmodel) -> tuple[str, np.ndarray]:
    name = jmodel.shortname()
    if name in _AXIS:
        kind, axis = _AXIS[name]
        return kind, np.array(axis)
    if name == "JointModelRevoluteUnaligned":
        return "revolute", np.asarray(jmodel.axis, dtype=float).reshape(3)
    if name == "JointModelPrismaticUnaligned":
        return "prismatic", np.asarray(jmodel.axis, dtype=float).reshape(3)
    raise UnsupportedModelError(f"unsupported joint type {name}", field="joints")


def skew(w) -> np.ndarray:
    """Skew-symmetric matrix ``[w]x`` of a 3-vector, so that ``[w]x v = w x v``."""
    w1, w2, w3 = np.asarray(w, dtype=float)
    return np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])


class POEKinematics:
    """Product-of-exponentials forward kinematics (paper eq. (1)-(2)), in numpy.

    Parameters
    ----------
    model : pinocchio.Model
        A serial chain of 1-DOF revolute/prismatic joints.
    frame : str
        The end-effector frame ``{E}``.

    Attributes
    ----------
    twists : (n, 6) array
        Space twists ``(v, w)`` of the joints at the zero configuration.
    home : (4, 4) array
        ``T_{B,E}(0)``, the end-effector pose at zero.
    """

    def __init__(self, model: pin.Model, frame: str = "tip"):
        data = model.createData()
        q0 = pin.neutral(model)
        pin.forwardKinematics(model, data, q0)
        pin.updateFramePlacements(model, data)
        twists = []
        for jid in range(1, model.njoints):
            kind, axis = _joint_kind(model.joints[jid])
            oMi = data.oMi[jid]
            w = oMi.rotation @ axis
            if kind == "revolute":
                v = -np.cross(w, oMi.translation)
                twists.append(np.concatenate([v, w]))
            else:
                twists.append(np.concatenate([w, np.zeros(3)]))
        self.twists = np.array(twists)
        self.home = data.oMf[model.getFrameId(frame)].homogeneous.copy()
        self.nq = model.nq

    @staticmethod
    def twist_exp(twist: np.ndarray, theta: float) -> np.ndarray:
        """``exp([xi] theta)`` of a unit twist ``(v, w)`` as a 4x4 matrix."""
        v, w = twist[:3], twist[3:]
        T = np.eye(4)
        if np.linalg.norm(w) < 1e-12:  # prismatic: pure translation
            T[:3, 3] = v * theta
            return T
        W = skew(w)
        R = np.eye(3) + np.sin(theta) * W + (1.0 - np.cos(theta)) * (W @ W)
        T[:3, :3] = R
        T[:3, 3] = (np.eye(3) - R) @ np.cross(w, v) + np.outer(w, w) @ v * theta
        return T

    def fk(self, q) -> np.ndarray:
        """End-effector pose ``T_{B,E}(q)`` (4, 4) for configuration ``q`` ([rad], [m])."""
        T = np.eye(4)
        for twist, theta in zip(self.twists, np.asarray(q, dtype=float), strict=True):
            T = T @ self.twist_exp(twist, theta)
        return T @ self.home

    def space_jacobian(self, q) -> np.ndarray:
        """``(6, n)`` space Jacobian with rows ``(v; w)`` (Lynch & Park convention)."""
        q = np.asarray(q, dtype=float)
        J = np.empty((6, self.nq))
        T = np.eye(4)
        for i, (twist, theta) in enumerate(zip(self.twists, q, strict=True)):
            R, p = T[:3, :3], T[:3, 3]
            w = R @ twist[3:]
            v = R @ twist[:3] + np.cross(p, w)
            J[:, i] = np.concatenate([v, w])
            T = T @ self.twist_exp(twist, theta)
        return J


def _rot_sym(axis: np.ndarray, angle):
    """Symbolic rotation about a constant unit axis (Rodrigues)."""
    W = ca.DM(skew(axis))
    return ca.DM.eye(3) + ca.sin(angle) * W + (1 - ca.cos(angle)) * (W @ W)


class CasadiKinematics:
    """Symbolic forward kinematics of an :class:`~hrm_opt.robot.model.HRM`, built once.

    The expression graph follows Pinocchio's own recursion,
    ``oMi = oMparent * jointPlacement_i * M_joint(q_i)``, from ``model.jointPlacements``
    and the joint types.

    Attributes
    ----------
    q : casadi.SX
        The ``(nq, 1)`` symbolic configuration.
    tip_position, tip_rotation : casadi.SX
        ``(3, 1)`` and ``(3, 3)`` expressions of the tip frame, [m].
    node_positions : casadi.SX
        ``(N+1, 3)`` expressions of the joint centres ``P_0 .. P_N``.
    fk : casadi.Function
        ``q -> (p_tip (3,1), R_tip (3,3))``.
    nodes_fn : casadi.Function
        ``q -> (N+1, 3)`` nodes.
    jacobian_fn : casadi.Function
        ``q -> (6, nq)`` tip Jacobian in ``LOCAL_WORLD_ALIGNED`` (linear; angular).
    """

    def __init__(self, robot):
        model = robot.model
        self.nq = model.nq
        q = ca.SX.sym("q", model.nq)
        self.q = q
        rotations: list = [ca.DM.eye(3)]
        positions: list = [ca.DM.zeros(3, 1)]
        for jid in range(1, model.njoints):
            parent = model.parents[jid]
            pl = model.jointPlacements[jid]
            Rp, pp = rotations[parent], positions[parent]
            R0 = Rp @ ca.DM(pl.rotation)
            p0 = pp + Rp @ ca.DM(pl.translation)
            kind, axis = _joint_kind(model.joints[jid])
            qi = q[model.joints[jid].idx_q]
            if kind == "revolute":
                rotations.append(R0 @ _rot_sym(axis, qi))
                positions.append(p0)
            else:
                rotations.append(R0)
                positions.append(p0 + R0 @ ca.DM(axis) * qi)
        frame = model.frames[robot.tip_frame_id]
        Rj, pj = rotations[frame.parentJoint], positions[frame.parentJoint]
        self.tip_rotation = Rj @ ca.DM(frame.placement.rotation)
        self.tip_position = pj + Rj @ ca.DM(frame.placement.translation)
        self.joint_rotations = rotations
        self.joint_positions = positions
        rows = [positions[jid].T for jid in robot.node_joint_ids] + [self.tip_position.T]
        self.node_positions = ca.vertcat(*rows)

        self.fk = ca.Function("fk", [q], [self.tip_position, self.tip_rotation], ["q"], ["p", "R"])
        self.nodes_fn = ca.Function("nodes", [q], [self.node_positions], ["q"], ["nodes"])
        Jlin = ca.jacobian(self.tip_position, q)
        # angular velocity: [w]x = dR/dt R^T; column i is vee(dR/dq_i R^T)
        R = self.tip_rotation
        cols = []
        for i in range(model.nq):
            dR = ca.jacobian(ca.vec(R), q[i])
            S = ca.reshape(dR, 3, 3) @ R.T
            cols.append(ca.vertcat(S[2, 1], S[0, 2], S[1, 0]))
        Jang = ca.horzcat(*cols)
        self.jacobian_fn = ca.Function("jacobian", [q], [ca.vertcat(Jlin, Jang)], ["q"], ["J"])

    def tip(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Numeric tip position (3,) [m] and rotation (3, 3)."""
        p, R = self.fk(np.asarray(q, dtype=float))
        return np.asarray(p).reshape(3), np.asarray(R)

    def nodes(self, q) -> np.ndarray:
        """Numeric ``(N+1, 3)`` joint centres [m]."""
        return np.asarray(self.nodes_fn(np.asarray(q, dtype=float)))

    def jacobian(self, q) -> np.ndarray:
        """Numeric ``(6, nq)`` tip Jacobian in ``LOCAL_WORLD_ALIGNED``."""
        return np.asarray(self.jacobian_fn(np.asarray(q, dtype=float)))
