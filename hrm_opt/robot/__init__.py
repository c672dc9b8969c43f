"""The robot: an HRM model read from its URDF, its kinematics and its cable drive.

``model``
    :class:`HRM` - a Pinocchio model whose universal-joint structure (joints, link
    length, radius, limits) is discovered from the URDF; nodes ``P_0 .. P_N`` and back.
``kinematics``
    forward kinematics three ways: Pinocchio, the paper's product of exponentials
    (eq. (1)-(2)), CasADi symbolic.
``cable``
    the cable drive ``f2`` (eq. (3)-(6)): lengths, Jacobian, inverse.
``urdf``
    the URDF generator for chains of universal joints
    (``hrm-opt model write models/urdf``).

Imports: only :mod:`hrm_opt.exceptions` and :mod:`hrm_opt.constants` of the package.
"""

from hrm_opt.robot.cable import CableDrive, CableModel
from hrm_opt.robot.kinematics import CasadiKinematics, POEKinematics
from hrm_opt.robot.model import HRM, JointLimitError, UniversalJoint, rotation_about

__all__ = [
    "HRM",
    "JointLimitError",
    "UniversalJoint",
    "rotation_about",
    "POEKinematics",
    "CasadiKinematics",
    "CableDrive",
    "CableModel",
]
