"""The independent certifier: replays a motion against the robot's real geometry.

It checks configurations with Pinocchio forward kinematics and coal distances between
the URDF's collision geometry and the obstacles, which it builds itself from the
problem's plain fields. It imports no :mod:`hrm_opt.geometry`,
:mod:`hrm_opt.constraints` or :mod:`hrm_opt.methods` (a test enforces it, transitively),
so a planner bug cannot hide behind a shared helper.

Imports: :mod:`hrm_opt.robot` (Pinocchio FK of the HRM) and the core modules only.
"""

from hrm_opt.certify.certifier import (
    Certificate,
    Certifier,
    certify_reach,
    certify_scan,
    certify_trajectory,
)

__all__ = ["Certificate", "Certifier", "certify_reach", "certify_scan", "certify_trajectory"]
