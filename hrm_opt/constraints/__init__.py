"""Constraints of the path and IK problems, each defined once in CasADi.

Every row family is a :class:`~hrm_opt.constraints.base.Constraint`: its CasADi
expression (Jacobian and Hessian derived from it by AD), its documented inputs with
shapes and units, and its numeric evaluation through the same function
(:class:`~hrm_opt.constraints.numeric.Evaluator`). The NLP and QP formulations call the
functions on their decision variables; the geometric method and the heuristics call
them on numbers.

``base``
    the :class:`Constraint` contract.
``path_rows``
    link length, bend limit, goal reach.
``corner_samples``
    boundary samples of a corner's swept region as functions of its nodes.
``smooth_envelope``
    the smooth form of the 3DSE (inner envelope, outer envelopes, height).
``corner_clearance``
    the 3DSE corner clearance: sampled boundary (analytic obstacles) or smooth form
    (obstacle points: meshes), and its numeric twin for a whole scene.
``ik_rows``
    tip target, camera axis, joint cones, link clearance.
``numeric``
    zero-copy numeric evaluation of a ``casadi.Function``.

:func:`registry` returns one instance of every constraint class; the test suite checks
each one's Jacobian and Hessian against finite differences, and that no class is
missing from it.

Imports: robot, geometry (obstacles' smooth signed distances, the exact 3DSE for tests)
and the core modules.
"""

from __future__ import annotations

__all__ = ["registry"]


def registry() -> list:
    """One instance of every constraint class, sized like the shipped robots' rows."""
    import math

    import numpy as np

    from hrm_opt.constraints.corner_clearance import CornerPointRow, CornerRow, corner_clearance
    from hrm_opt.constraints.ik_rows import (
        CameraAxis,
        JointCone,
        LinkClearance,
        PlaneClearance,
        TipTarget,
    )
    from hrm_opt.constraints.path_rows import Bend, GoalReach, LinkLength
    from hrm_opt.constraints.smooth_envelope import SmoothEnvelope
    from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Sphere

    L, r = 0.1285, 0.05
    kw = {"envelope_samples": 9, "link_samples": 7}
    mid = corner_clearance(L, r, **kw)
    last = corner_clearance(L, r, last=True, **kw)
    rot = np.array([[0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.0, 0.8, -0.6]])
    obstacles = [
        Sphere.make("s", [0.03, 0.16, 0.02], 0.03),
        Capsule.make("c", [0.02, 0.17, 0.0], [0.0, 0.3, 1.0], 0.02, 0.1),
        Cylinder.make("y", [0.0, 0.18, 0.01], [0.1, 0.0, 1.0], 0.03, 0.2),
        Box.make("b", [0.01, 0.19, 0.0], [0.05, 0.04, 0.08], rot),
    ]
    rows = [
        LinkLength(L),
        Bend(L, math.cos(math.radians(60.0))),
        GoalReach(L),
        SmoothEnvelope(L, r),
        *(CornerRow(mid, o) for o in obstacles),
        CornerRow(last, obstacles[2]),
        CornerPointRow(mid, 4),
        TipTarget(9),
        CameraAxis(9, L, 0.01),
        JointCone(math.radians(30.0)),
        LinkClearance(obstacles[2], 9, 5, r + 0.003, link_lengths=np.full(8, L)),
        PlaneClearance(9, 5, r + 0.003, link_lengths=np.full(8, L)),
    ]
    return rows
