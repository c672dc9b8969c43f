r"""Boundary samples of a corner's swept centreline region, as functions of the three nodes.

The link sliding through the corner ``T_i`` sweeps a centreline region ``S`` bounded by
the two link positions on the segments and by the envelope ``E`` of the link family
(:mod:`hrm_opt.geometry.envelope`). The sampled strategy of the 3DSE corner clearance
(:mod:`hrm_opt.constraints.corner_clearance`) needs points of that boundary as smooth
functions of ``(T_{i-1}, T_i, T_{i+1})``; they are written here once, in CasADi.

Parametrised by the rear distance ``a`` in ``[0, L]`` (no division by ``sin(alpha)``,
smooth through the straight case): ``b(a) = -a cos(alpha) + sqrt(L^2 - a^2
sin^2(alpha))``, rear joint ``R(a) = T_i - a u_in``, front joint ``F(a) = T_i + b(a)
u_out``, and the tangent point of the line family with its envelope ``X = R + t (F -
R)`` with ``t = b (d . u_out) / L^2``, ``d = F - R`` (from ``t = sin(beta) cos(alpha -
beta) / sin(alpha)`` with ``sin(beta) / sin(alpha) = b / L`` and ``cos(alpha - beta) =
d . u_out / L``). For a right angle between the rays it is the astroid's ``t = b^2 /
L^2``. Valid for ``alpha < 90 deg`` (both joints on their segments); tested against
:func:`hrm_opt.geometry.envelope.envelope_curve`.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["corner_rear_range", "envelope_points", "segment_points"]


def _unit(v, eps=1e-12):
    return v / ca.sqrt(ca.dot(v, v) + eps * eps)


def corner_rear_range(alpha_cos, link_length: float, front_max=None):
    """Smallest rear distance ``a_min`` when the front end stops at ``front_max`` [m].

    By the law of cosines ``a = -b cos(alpha) + sqrt(L^2 - b^2 sin^2(alpha))``; the full
    sweep (``front_max = None``) has ``a_min = 0``. CasADi or plain numbers.
    """
    if front_max is None:
        return 0.0
    b = front_max
    s2 = ca.fmax(1.0 - alpha_cos * alpha_cos, 0.0)
    return -b * alpha_cos + ca.sqrt(ca.fmax(link_length**2 - b * b * s2, 0.0))


def envelope_points(t_prev, t_corner, t_next, link_length: float, fractions, a_min=0.0):
    """Points of the envelope ``E``, for rear distances ``a = a_min + s (L - a_min)``.

    Parameters
    ----------
    t_prev, t_corner, t_next : casadi (3, 1)
        The nodes ``T_{i-1}, T_i, T_{i+1}`` [m].
    link_length : float
        ``L`` [m].
    fractions : sequence of float
        Values ``s`` in ``[0, 1]``.
    a_min : float or casadi scalar
        Smallest rear distance (:func:`corner_rear_range`) [m].

    Returns
    -------
    list of casadi (3, 1)
        One point per fraction [m].
    """
    L = float(link_length)
    u_in = _unit(t_corner - t_prev)
    u_out = _unit(t_next - t_corner)
    c = ca.dot(u_in, u_out)
    s2 = ca.fmax(1.0 - c * c, 0.0)

    def at(a):
        root = ca.sqrt(ca.fmax(L * L - a * a * s2, 1e-18))
        b = -a * c + root
        R = t_corner - a * u_in
        F = t_corner + b * u_out
        d = F - R
        t = ca.fmin(ca.fmax(b * ca.dot(d, u_out) / (L * L), 0.0), 1.0)
        return R + t * d

    return [at(a_min + float(s) * (L - a_min)) for s in fractions]


def segment_points(p, q, fractions):
    """Points ``p + s (q - p)`` for the given fractions (list of casadi ``(3, 1)``)."""
    return [p + float(s) * (q - p) for s in fractions]
