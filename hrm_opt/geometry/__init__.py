"""Geometry: the exact 3DSE of a corner, obstacles and scenes, follow-the-leader tracking.

``envelope``
    the 3D dynamic safety envelope of one corner (section III.A, eq. (7)-(11)): closed
    forms, exact membership and signed distance, deviation ``L_H``, the pipeline.
``scene``
    obstacles (sphere, capsule, cylinder, box, mesh) as coal geometry with exact
    signed distances (numpy) and smooth ones (CasADi), and the scene's broad phase.
``envelope_prisms``
    an independent, conservative coal cover of the exact 3DSE (convex prisms), used to
    cross-check the constraint layer's clearance in tests and benchmarks.
``tracking``
    nodes exactly ``L_D`` apart (eq. (12)) and the follow-the-leader sliding window
    ``q(d_B)`` (eq. (13)).

Imports: :mod:`hrm_opt.robot` and the package's core modules only.
"""
