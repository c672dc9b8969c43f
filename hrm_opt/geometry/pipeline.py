"""The paper's virtual guiding pipeline (baseline (b)) and the size figures of one corner.

The pipeline is the tube of radius ``max_i L_H(alpha_i) + d_w`` around the node path
(Fig. 10(a)); :func:`summarize` compares one corner's 3DSE with the pipeline's section
and volume (what ``hrm-opt envelope`` prints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.corner_plane import _seg_dist
from hrm_opt.geometry.envelope import (
    ALPHA_MAX,
    SafetyEnvelope,
    _as_points,
    _check_alpha,
    _check_positive,
    deflection_angle,
    deviation_hausdorff,
)

__all__ = ["pipeline_radius", "EnvelopeSummary", "summarize"]


def pipeline_radius(nodes: Any, link_length: float, link_radius: float) -> float:
    """Radius of the paper's "virtual guiding pipeline": ``max_i L_H(alpha_i) + d_w``.

    Parameters
    ----------
    nodes : (k+1, 3) array_like
        Path nodes, [m].
    link_length : float
        Link length ``L``, [m].
    link_radius : float
        Link radius ``d_w``, [m].

    Returns
    -------
    float
        Pipeline radius, [m]; ``d_w`` for fewer than three nodes.
    """
    p = _as_points(nodes, "nodes")
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius", allow_zero=True)
    best = 0.0
    for i in range(1, len(p) - 1):
        a = deflection_angle(p[i - 1], p[i], p[i + 1])
        if a > ALPHA_MAX:
            raise BadInputError(
                f"deflection {math.degrees(a):.1f} deg at node {i} exceeds ALPHA_MAX",
                field=f"nodes[{i}]",
            )
        best = max(best, deviation_hausdorff(a, L))
    return best + r


def _pipeline_area(alpha: float, seg: float, R: float) -> float:
    """Area of ``{q in plane : dist(q, polyline) <= R}`` for two segments ``seg`` long."""
    t = math.tan(0.5 * alpha)
    if R * t <= seg:
        return 4.0 * R * seg + math.pi * R * R + 0.5 * alpha * R * R - R * R * t
    # inner offset lines meet beyond the segments: Green's theorem on the union boundary
    a = np.array([-seg, 0.0])
    b = seg * np.array([math.cos(alpha), math.sin(alpha)])
    caps = [(a, np.zeros(2)), (np.zeros(2), b)]
    total = 0.0
    # boundary parts shared by both capsules (the outer arc around O) count once
    for k, (p, q) in enumerate(caps):
        o_p, o_q = caps[1 - k]
        rk = R * (1.0 - 1e-9) if k == 0 else R * (1.0 + 1e-9)
        total += _green_outside(_capsule_boundary(p, q, R, 20000), o_p, o_q, rk)
    return total


def _capsule_boundary(a, b, R, n):
    """CCW polygon (n, 2) on the boundary of the capsule of segment a-b, radius R."""
    d = b - a
    ang = math.atan2(d[1], d[0])
    th1 = np.linspace(ang - 0.5 * math.pi, ang + 0.5 * math.pi, n // 2)
    th2 = np.linspace(ang + 0.5 * math.pi, ang + 1.5 * math.pi, n // 2)
    return np.vstack(
        [
            b + R * np.stack([np.cos(th1), np.sin(th1)], 1),
            a + R * np.stack([np.cos(th2), np.sin(th2)], 1),
        ]
    )


def _green_outside(poly, a, b, R):
    """Green's integral of the closed CCW polyline ``poly`` over its part outside the
    capsule of segment a-b (radius R); crossings are located by bisection."""
    p0 = poly
    p1 = np.roll(poly, -1, axis=0)

    def outside(p):
        return _seg_dist(p[:, 0], p[:, 1], a[0], a[1], b[0], b[1]) > R

    o0, o1 = outside(p0), outside(p1)
    lo = np.zeros(len(p0))
    hi = np.ones(len(p0))
    mixed = o0 != o1
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        om = outside(p0 + mid[:, None] * (p1 - p0))
        same = om == o0
        lo = np.where(mixed & same, mid, lo)
        hi = np.where(mixed & ~same, mid, hi)
    tc = 0.5 * (lo + hi)
    t_start = np.where(o0, 0.0, np.where(mixed, tc, 1.0))
    t_end = np.where(o0 & mixed, tc, 1.0)
    s = p0 + t_start[:, None] * (p1 - p0)
    e = p0 + t_end[:, None] * (p1 - p0)
    return 0.5 * float(np.sum(s[:, 0] * e[:, 1] - e[:, 0] * s[:, 1]))


def _pipeline_volume(alpha: float, seg: float, R: float) -> float:
    """Volume of ``{q : dist(q, polyline) <= R}`` (slices ``z = R sin t``)."""
    t = math.tan(0.5 * alpha)
    if R * t <= seg:
        return (
            2.0 * math.pi * R * R * seg
            + 4.0 / 3.0 * math.pi * R**3
            + 2.0 / 3.0 * alpha * R**3
            - 4.0 / 3.0 * R**3 * t
        )
    tt, ww = np.polynomial.legendre.leggauss(24)
    s = 0.5 * math.pi * tt
    vals = [_pipeline_area(alpha, seg, R * math.cos(si)) * R * math.cos(si) for si in s]
    return 0.5 * math.pi * float(np.dot(ww, vals))


@dataclass(frozen=True)
class EnvelopeSummary:
    """Size figures of one corner's 3DSE and of the pipeline baseline.

    Attributes
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length, link_radius : float
        ``L`` and ``d_w``, [m].
    deviation : float
        ``L_H``, [m] (:func:`deviation_hausdorff`).
    centreline_area : float
        Area of the swept centreline region ``S``, [m^2].
    area : float
        Area of the 3DSE section ``Omega = S (+) disk(d_w)``, [m^2].
    volume : float
        Volume of the 3DSE prism ``Omega x [-d_w, d_w]``, [m^3].
    pipeline_radius : float
        ``R = L_H + d_w``, [m].
    pipeline_area : float
        Area of the pipeline's section in the corner plane,
        ``{q in plane : dist(q, T_{i-1}T_i u T_iT_{i+1}) <= R}`` (segments ``L`` long),
        [m^2].
    pipeline_volume : float
        Volume of the pipeline tube ``{q : dist(q, T_{i-1}T_i u T_iT_{i+1}) <= R}``,
        [m^3].
    """

    alpha: float
    link_length: float
    link_radius: float
    deviation: float
    centreline_area: float
    area: float
    volume: float
    pipeline_radius: float
    pipeline_area: float
    pipeline_volume: float

    @property
    def area_ratio(self) -> float:
        """Pipeline section area over 3DSE section area, [-]."""
        return self.pipeline_area / self.area


def summarize(alpha: float, link_length: float, link_radius: float) -> EnvelopeSummary:
    """Deviation, 3DSE area/volume and the pipeline's area/volume for one corner.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length : float
        Link length ``L``, [m].
    link_radius : float
        Link radius ``d_w``, [m].

    Returns
    -------
    EnvelopeSummary
    """
    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    env = SafetyEnvelope(a, np.zeros(3), np.eye(3), L, r)
    lh = deviation_hausdorff(a, L)
    R = lh + r
    return EnvelopeSummary(
        alpha=a,
        link_length=L,
        link_radius=r,
        deviation=lh,
        centreline_area=env.centreline_area(),
        area=env.area(),
        volume=env.volume(),
        pipeline_radius=R,
        pipeline_area=_pipeline_area(a, L, R),
        pipeline_volume=_pipeline_volume(a, L, R),
    )
