r"""The 3D dynamic safety envelope (3DSE) of one corner of a follow-the-leader path.

An arm that moves follow-the-leader along a node polyline ``T_0 .. T_k`` (consecutive
nodes exactly ``L`` = ``L_D`` apart) slides each rigid link of length ``L`` through
every corner ``T_i``: the rear joint runs along the incoming segment, the front joint
along the outgoing one, so the link *cuts the corner*. The region swept by the link
solid during that slide is the corner's 3DSE (section III.A of the source paper,
eq. (7)-(11), Fig. 4 and Fig. 9).

Corner-plane frame
------------------
Origin ``O = T_i``; ``x`` along the incoming direction ``d1``; ``y`` in the corner plane
towards the outgoing side; ``z = x \times y``. The outgoing direction is
``d2 = (cos a, sin a, 0)`` with the deflection ``a = alpha`` in ``[0, pi)``. Everything
planar below lives in this frame.

Derivation (what this module implements)
----------------------------------------
Let ``beta`` in ``[0, alpha]`` be the angle between the link and ``+x``. With the rear
joint at ``R = (-a, 0)`` and the front joint at ``F = b d2`` the sine rule in triangle
``R O F`` gives ``a = L sin(alpha - beta) / sin(alpha)`` and
``b = L sin(beta) / sin(alpha)``. The link's line is ``n(beta) . X = c(beta)`` with
``n = (-sin beta, cos beta)`` and ``c = a sin(beta)``; the envelope of the family
(``G = 0, dG/dbeta = 0``) is ``X = c n + c' n'`` with ``n' = (-cos beta, -sin beta)`` and
``c' = L sin(alpha - 2 beta) / sin(alpha)``. Along it ``dX/dbeta = rho(beta) (cos beta,
sin beta)`` - the envelope is tangent to the link - with curvature radius
``rho = L (3 cos(alpha - 2 beta) + cos alpha) / (2 sin alpha)``. The tangency point lies
``s = L sin(beta) cos(alpha - beta) / sin(alpha)`` from the rear joint.

All of this divides by ``sin(alpha)``; the module uses instead the *slide parameter*
``u = sin(beta - alpha/2) / sin(alpha/2)`` in ``[-1, 1]`` (``u = -1``: link on the
incoming segment, ``u = +1``: on the outgoing one; for a straight corner ``u = (b - a) /
L``). With ``sigma = sin(alpha/2)``, ``kappa = cos(alpha/2)``, ``w = sqrt(1 - sigma^2
u^2)`` and ``h = (L/2) tan(alpha/2)``, in the *bisector frame* (``x'`` along ``d1 + d2``,
``y'`` along ``d2 - d1``)::

    X'(u) = ( L u (2 - sigma^2 (1 + u^2)) / (2 kappa),  h (1 + u^2) w )
    a(u)  = L (w - kappa u) / (2 kappa),      b(u) = L (w + kappa u) / (2 kappa)
    s(u)  = L (w + kappa u) (kappa w + sigma^2 u) / (2 kappa)
    signed distance of a point (x', y') to the link's line:
    f(u)  = -sigma u x' + w y' - h (1 - u^2)

which are all regular at ``alpha = 0`` (where ``X' = (L u, 0)``: the straight limit is
the segment ``[-L, L]``). The points needing care:

* **alpha > 90 deg.** ``a`` then exceeds ``L`` at the start of the slide (``a`` peaks at
  ``L / sin(alpha)``): the rear joint first retreats *behind* ``T_{i-1}``. With both
  joints confined to the two segments (``a, b <= L``) the slide is impossible for
  ``alpha > 90 deg`` (the admissible set is disconnected). This module then uses the
  *ray model*: the two segment lines are extended straight as far as needed
  (``a_max = L / sin(alpha)``); the envelope part that bounds the swept region is
  ``beta in [alpha - pi/2, pi/2]`` (outside it the tangency point falls off the link)
  and meets the axes at ``a_max`` with a corner. Deflections above :data:`ALPHA_MAX`
  are refused.
* **The link solid.** The exact planar section is the Minkowski sum
  ``Omega = S (+) disk(d_w)`` of the swept centreline region ``S`` (between the polyline
  ``P1 -> O -> P2`` and the envelope) with the link radius. Its inner boundary is the
  offset curve ``X + d_w n`` only where ``rho >= d_w``; near the ends (``rho(end) < d_w``,
  e.g. the default 100 mm arm at ``alpha > 79 deg``) the naive offset has a swallowtail
  and the true boundary is the end-joint circle until it meets the offset curve. Both
  are handled exactly.
* **Segment lengths.** Only the directions of the two segments enter; the link covers
  the last ``L`` of the incoming and the first ``L`` of the outgoing segment. A segment
  shorter than ``L`` would push a joint onto the neighbouring segment, which one corner
  cannot see: :meth:`SafetyEnvelope.from_nodes` raises :class:`BadInputError` then
  (``length_rtol`` relaxes or disables the check).

Exact queries
-------------
A point of the wedge ``W`` (the cone at ``O`` spanned by ``-d1`` and ``d2``) lies on a
link position iff ``f(u)`` changes sign on ``[-1, 1]`` (a line crossing both rays meets
``W`` exactly in the link), so ``S = W n T n {min_u f(u) <= 0}`` with ``T`` the triangle
``P1 O P2``. ``f'' = 2h - y' sigma^2 / w^3`` decreases with ``|u|``: ``f`` is convex in
the middle and concave outside, so its local minima are the two ends and one Newton
root - an exact, vectorised minimisation. ``d|p - X(u)|^2 / du = 2 rho f'``, so the
same candidates give the distance to the envelope; outside ``W`` the nearest point of
``S`` is on the polyline.

Regions
-------
*Exact 3DSE* (what :meth:`SafetyEnvelope.contains` tests)::

    { p : dist_2D((x, y), S) <= d_w  and  |z| <= d_w }

It contains every swept capsule (cylinder + end spheres of radius ``d_w``), and in the
corner plane it is exactly their union. (The swept *solid* is the rounder
``S (+) ball(d_w)``; the prism follows the paper's height planes ``C_h``.)

*Paper's eq. (11)* (``C_I`` inner-envelope offset, ``C_o1: y >= -d_w``,
``C_o2: sin(a) x - cos(a) y <= d_w``, ``C_h: |z| <= d_w``, plus end caps) describes a
slightly larger region: a sharp outer corner instead of the arc of radius ``d_w``
around ``O`` (at most ``d_w (sec(alpha/2) - 1)`` larger), and the untrimmed offset
curve near the ends.

Smooth form
-----------
:func:`smooth_clearance` / :func:`smooth_clearance_casadi` give a C^1 function
``g(T_{i-1}, T_i, T_{i+1}, p)`` with the guarantee ``g(p) <= dist(p, 3DSE)`` for every
``p`` outside the exact region and ``g(p) <= 0`` inside: ``g >= delta`` certifies a
clearance of at least ``delta``. See :class:`SmoothOptions` for the construction and
the conservative margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrm_opt._linalg import cross3
from hrm_opt.exceptions import BadInputError

__all__ = [
    "ALPHA_MAX",
    "STRAIGHT_TOL",
    "slide_angle",
    "envelope_range",
    "link_ends",
    "envelope_point",
    "tangent_offset",
    "envelope_curve",
    "curvature_radius",
    "deflection_angle",
    "SafetyEnvelope",
    "deviation_hausdorff",
    "pipeline_radius",
    "EnvelopeSummary",
    "summarize",
    "SmoothOptions",
    "SmoothClearance",
    "smooth_clearance",
    "smooth_clearance_casadi",
    "clearance_function",
    "tightness_gap",
    "conservative_margin",
    "plot_envelope",
    "envelope_points",
    "segment_points",
    "corner_rear_range",
]

#: Largest deflection angle accepted, [rad] (150 deg; the ray model then needs the
#: segment lines straight over ``2 L``).
ALPHA_MAX = math.radians(150.0)
#: ``|d1 x d2|`` below which a corner counts as straight and its normal is arbitrary.
STRAIGHT_TOL = 1e-9
# sigma = sin(alpha/2) below which planar queries use the straight-segment formulas
_SIGMA_ZERO = 1e-12
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(64)


# ---------------------------------------------------------------------------------------
# input validation
# ---------------------------------------------------------------------------------------
def _check_alpha(alpha: float, name: str = "alpha") -> float:
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise BadInputError(f"must be a number, got {alpha!r}", field=name) from None
    if not math.isfinite(a) or a < 0.0 or a > ALPHA_MAX:
        raise BadInputError(
            f"deflection angle must lie in [0, {math.degrees(ALPHA_MAX):.0f} deg], got "
            f"{math.degrees(a) if math.isfinite(a) else a} deg",
            field=name,
        )
    # below STRAIGHT_TOL the corner is straight (sin(alpha) underflows the sine rule)
    return 0.0 if a < STRAIGHT_TOL else a


def _check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(f"must be a number, got {value!r}", field=name) from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        kind = "non-negative" if allow_zero else "positive"
        raise BadInputError(f"must be a {kind} finite length [m], got {value!r}", field=name)
    return v


def _as_points(points: Any, name: str = "points", dim: int = 3) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape[0] == dim:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != dim:
        raise BadInputError(f"expected an (m, {dim}) array, got shape {p.shape}", field=name)
    if not np.all(np.isfinite(p)):
        raise BadInputError("contains non-finite values", field=name)
    return p


def _as_vec3(v: Any, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise BadInputError(f"expected a finite 3-vector, got {v!r}", field=name)
    return a


# ---------------------------------------------------------------------------------------
# closed forms in the corner plane (slide parameter u)
# ---------------------------------------------------------------------------------------
def envelope_range(alpha: float) -> float:
    """Half-range ``u_max`` of the slide parameter on which the envelope bounds ``S``.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].

    Returns
    -------
    float
        ``1`` for ``alpha <= pi/2``, ``cot(alpha/2)`` beyond (ray model), [-].
    """
    a = _check_alpha(alpha)
    if a <= 0.5 * math.pi:
        return 1.0
    return math.cos(0.5 * a) / math.sin(0.5 * a)


def slide_angle(alpha: float, u: Any) -> np.ndarray:
    """Link direction angle ``beta`` for slide parameters ``u``.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    u : array_like
        Slide parameter(s) in ``[-1, 1]``, [-].

    Returns
    -------
    ndarray
        ``beta = alpha/2 + asin(sin(alpha/2) u)``, same shape as ``u``, [rad].
    """
    a = _check_alpha(alpha)
    uu = np.asarray(u, dtype=float)
    return 0.5 * a + np.arcsin(np.clip(math.sin(0.5 * a) * uu, -1.0, 1.0))


def link_ends(alpha: float, link_length: float, u: Any) -> tuple[np.ndarray, np.ndarray]:
    """Rear and front joint of the link at slide parameter ``u`` (corner-plane frame).

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length : float
        Link length ``L``, [m].
    u : array_like, shape (...)
        Slide parameter(s) in ``[-1, 1]``, [-].

    Returns
    -------
    rear, front : ndarray, shape (..., 2)
        ``(-a, 0)`` and ``b (cos alpha, sin alpha)``, [m].
    """
    c = _Corner2D(_check_alpha(alpha), _check_positive(link_length, "link_length"))
    uu = np.asarray(u, dtype=float)
    a, b = c.rear_front(uu)
    rear = np.stack([-a, np.zeros_like(a)], axis=-1)
    front = b[..., None] * np.array([c.cos_a, c.sin_a])
    return rear, front


def envelope_point(alpha: float, link_length: float, u: Any) -> np.ndarray:
    """Closed-form envelope point ``X(u)`` of the centreline sweep (corner-plane frame).

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length : float
        Link length ``L``, [m].
    u : array_like, shape (...)
        Slide parameter(s), [-].

    Returns
    -------
    ndarray, shape (..., 2)
        Envelope points, [m]. The link at ``u`` touches the envelope there.
    """
    c = _Corner2D(_check_alpha(alpha), _check_positive(link_length, "link_length"))
    return c.env(np.asarray(u, dtype=float))


def tangent_offset(alpha: float, link_length: float, u: Any) -> np.ndarray:
    """Distance from the rear joint, along the link, to its tangency point ``X(u)``.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length : float
        Link length ``L``, [m].
    u : array_like
        Slide parameter(s), [-].

    Returns
    -------
    ndarray
        ``s(u) = L sin(beta) cos(alpha - beta) / sin(alpha)``, [m]; within ``[0, L]``
        exactly for ``|u| <= envelope_range(alpha)``. Straight corner: ``L (1 + u)/2``.
    """
    c = _Corner2D(_check_alpha(alpha), _check_positive(link_length, "link_length"))
    uu = np.asarray(u, dtype=float)
    w = c.w(uu)
    return c.L * (w + c.kappa * uu) * (c.kappa * w + c.s2 * uu) / (2.0 * c.kappa)


def curvature_radius(alpha: float, link_length: float, u: Any) -> np.ndarray:
    """Curvature radius ``rho(u)`` of the envelope, [m] (``inf`` for a straight corner)."""
    c = _Corner2D(_check_alpha(alpha), _check_positive(link_length, "link_length"))
    uu = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore"):
        return c.rho_sigma(uu) / c.sigma if c.sigma > 0 else np.full(uu.shape, np.inf)


def envelope_curve(alpha: float, link_length: float, n: int = 200) -> np.ndarray:
    """The envelope ``E`` of the centreline sweep, the inner boundary of ``S``.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad]; ``0`` gives the segment ``[-L, L]`` on ``x``.
    link_length : float
        Link length ``L``, [m].
    n : int
        Number of points (uniform in the slide parameter), >= 2.

    Returns
    -------
    ndarray, shape (n, 2)
        Points from the rear end ``P1`` (``(-L, 0)``, or ``(-L/sin alpha, 0)`` beyond 90
        deg) to the front end ``P2``, in the corner-plane frame, [m].
    """
    if int(n) < 2:
        raise BadInputError(f"need at least 2 points, got {n}", field="n")
    c = _Corner2D(_check_alpha(alpha), _check_positive(link_length, "link_length"))
    return c.env(np.linspace(-c.u_max, c.u_max, int(n)))


def deflection_angle(t_prev: Any, t_corner: Any, t_next: Any) -> float:
    """Deflection angle between ``T_i - T_{i-1}`` and ``T_{i+1} - T_i``, [rad]."""
    v1 = _as_vec3(t_corner, "t_corner") - _as_vec3(t_prev, "t_prev")
    v2 = _as_vec3(t_next, "t_next") - _as_vec3(t_corner, "t_corner")
    n1, n2 = np.linalg.norm(v1), np.linalg.norm(v2)
    if n1 == 0.0 or n2 == 0.0:
        raise BadInputError("two consecutive nodes coincide", field="nodes")
    d1, d2 = v1 / n1, v2 / n2
    return float(math.atan2(np.linalg.norm(cross3(d1, d2)), float(d1 @ d2)))


# ---------------------------------------------------------------------------------------
# exact planar geometry of one corner
# ---------------------------------------------------------------------------------------
def _seg_dist(qx, qy, ax, ay, bx, by):
    """Distance of points to the segment a-b (vectorised over q)."""
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    px, py = qx - ax, qy - ay
    if ll == 0.0:
        return np.hypot(px, py)
    t = np.clip((px * dx + py * dy) / ll, 0.0, 1.0)
    return np.hypot(px - t * dx, py - t * dy)


class _Corner2D:
    """Exact planar queries for one corner (deflection ``alpha``, link length ``L``)."""

    def __init__(self, alpha: float, L: float):
        self.alpha = float(alpha)
        self.L = float(L)
        self.sigma = math.sin(0.5 * alpha)
        self.kappa = math.cos(0.5 * alpha)
        self.s2 = self.sigma * self.sigma
        self.sin_a = math.sin(alpha)
        self.cos_a = math.cos(alpha)
        self.h = L * self.sigma / (2.0 * self.kappa)
        self.straight = self.sigma < _SIGMA_ZERO
        self.wide = alpha > 0.5 * math.pi
        self.u_max = self.kappa / self.sigma if self.wide else 1.0
        self.a_max = L / self.sin_a if self.wide else L
        self.beta0 = max(0.0, alpha - 0.5 * math.pi)
        self.p1 = np.array([-self.a_max, 0.0])
        self.p2 = self.a_max * np.array([self.cos_a, self.sin_a])

    # -- frames -------------------------------------------------------------------------
    def to_bis(self, x, y):
        return self.kappa * x + self.sigma * y, -self.sigma * x + self.kappa * y

    def from_bis(self, xb, yb):
        return self.kappa * xb - self.sigma * yb, self.sigma * xb + self.kappa * yb

    # -- closed forms -------------------------------------------------------------------
    def w(self, u):
        return np.sqrt(np.maximum(1.0 - self.s2 * u * u, 0.0))

    def env(self, u):
        u = np.asarray(u, dtype=float)
        w = self.w(u)
        xb = self.L / (2.0 * self.kappa) * u * (2.0 - self.s2 * (1.0 + u * u))
        yb = self.h * (1.0 + u * u) * w
        x, y = self.from_bis(xb, yb)
        return np.stack([x, y], axis=-1)

    def sin_cos_beta(self, u):
        w = self.w(u)
        return self.sigma * (w + self.kappa * u), self.kappa * w - self.s2 * u

    def normal(self, u):
        sb, cb = self.sin_cos_beta(np.asarray(u, dtype=float))
        return np.stack([-sb, cb], axis=-1)

    def direction(self, u):
        sb, cb = self.sin_cos_beta(np.asarray(u, dtype=float))
        return np.stack([cb, sb], axis=-1)

    def rear_front(self, u):
        w = self.w(u)
        return (
            self.L * (w - self.kappa * u) / (2.0 * self.kappa),
            self.L * (w + self.kappa * u) / (2.0 * self.kappa),
        )

    def rho_sigma(self, u):
        """``rho(u) * sigma`` (regular at alpha = 0), [m]."""
        return self.L * (2.0 - self.s2 - 3.0 * self.s2 * u * u) / (2.0 * self.kappa)

    def offset(self, u, r):
        return self.env(u) + r * self.normal(u)

    def offset_deriv(self, u, r):
        """``dQ/du`` of the offset ``Q = X + r n``, [m]."""
        u = np.asarray(u, dtype=float)
        fac = (self.rho_sigma(u) - r * self.sigma) / self.w(u)
        return fac[..., None] * self.direction(u)

    # -- minimisation of the line family ------------------------------------------------
    def _f(self, xb, yb, u):
        return -xb * self.sigma * u + yb * self.w(u) - self.h * (1.0 - u * u)

    def candidates(self, xb, yb, lo: float, hi: float) -> np.ndarray:
        """All local minimisers of ``f(u; x', y')`` over ``[lo, hi]``, shape (3, m).

        ``f''(u) = 2h - y' sigma^2 / w^3`` decreases with ``|u|`` for ``y' > 0``, so ``f``
        is convex on ``|u| < u_c`` and concave outside: the local minima are ``lo``,
        ``hi`` and the minimum of the convex part (safeguarded Newton on ``f'``). Since
        ``d|p - X(u)|^2/du = 2 rho(u) f'(u)`` with ``rho > 0``, they are also the local
        minima of the distance to the envelope.
        """
        xb = np.asarray(xb, dtype=float)
        yb = np.asarray(yb, dtype=float)
        m = xb.shape[0]
        s, L = self.sigma, self.L
        gamma = yb * s * self.kappa / L
        uc = np.full(m, np.inf)
        pos = gamma > 0.0
        uc[gamma >= 1.0] = -np.inf
        mid = pos & (gamma < 1.0)
        uc[mid] = np.sqrt(np.maximum(1.0 - np.cbrt(gamma[mid]) ** 2, 0.0)) / s
        j0 = np.maximum(lo, -uc)
        j1 = np.minimum(hi, uc)
        has = j0 < j1
        uj = np.full(m, float(lo))
        if np.any(has):
            idx = np.nonzero(has)[0]
            uj[idx] = self._convex_min(xb[idx], yb[idx], j0[idx], j1[idx])
        return np.stack([np.full(m, float(lo)), np.full(m, float(hi)), uj])

    def min_f(self, xb, yb, lo: float, hi: float) -> np.ndarray:
        """Global minimum of ``f(u; x', y')`` over ``[lo, hi]``, shape (m,)."""
        xb = np.asarray(xb, dtype=float)
        yb = np.asarray(yb, dtype=float)
        if self.straight:
            return yb.copy()
        cu = self.candidates(xb, yb, lo, hi)
        return np.min(self._f(xb[None, :], yb[None, :], cu), axis=0)

    def _fprime(self, xb, yb, u):
        w = np.sqrt(1.0 - self.s2 * u * u)
        return -xb * self.sigma - yb * self.s2 * u / w + 2.0 * self.h * u

    def _convex_min(self, xb, yb, a, b):
        s, s2, h = self.sigma, self.s2, self.h
        fa, fb = self._fprime(xb, yb, a), self._fprime(xb, yb, b)
        out = np.where(fa >= 0.0, a, b)
        act = np.nonzero((fa < 0.0) & (fb > 0.0))[0]
        if act.size == 0:
            return out
        xb_, yb_ = xb[act], yb[act]
        lo, hi = a[act].copy(), b[act].copy()
        # small-alpha estimate of the stationary point, then safeguarded Newton
        u = np.clip(xb_ / (self.L / self.kappa - yb_ * s), lo, hi)
        u = np.where((u > lo) & (u < hi), u, 0.5 * (lo + hi))
        res = np.empty(act.size)
        live = np.arange(act.size)
        for _ in range(100):
            w = np.sqrt(1.0 - s2 * u * u)
            g = -xb_ * s - yb_ * s2 * u / w + 2.0 * h * u
            gp = 2.0 * h - yb_ * s2 / (w * w * w)
            lo = np.where(g < 0.0, u, lo)
            hi = np.where(g > 0.0, u, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                un = u - g / gp
            bad = ~((un > lo) & (un < hi))
            un = np.where(bad, 0.5 * (lo + hi), un)
            done = (np.abs(un - u) <= 1e-15) | (hi - lo <= 1e-15) | (g == 0.0)
            u = un
            if np.any(done):
                res[live[done]] = u[done]
                keep = ~done
                live, u, lo, hi = live[keep], u[keep], lo[keep], hi[keep]
                xb_, yb_ = xb_[keep], yb_[keep]
                if live.size == 0:
                    break
        if live.size:
            res[live] = u
        out[act] = res
        return out

    # -- membership and distance to the centreline region S ------------------------------
    def in_wedge(self, x, y):
        return (y >= 0.0) & (-self.sin_a * x + self.cos_a * y >= 0.0)

    def dist_polyline(self, x, y):
        """Distance to ``A u B = [P1, O] u [O, P2]`` (A on the x axis)."""
        am = self.a_max
        ex = x - np.clip(x, -am, 0.0)
        s = self.cos_a * x + self.sin_a * y
        t = self.cos_a * y - self.sin_a * x
        es = s - np.clip(s, 0.0, am)
        return np.sqrt(np.minimum(ex * ex + y * y, es * es + t * t))

    def _env_queries(self, x, y, xb, yb):
        """For points of the wedge: (in S, distance to the envelope E)."""
        cu = self.candidates(xb, yb, -self.u_max, self.u_max)
        if self.wide:
            cs = self.candidates(xb, yb, -1.0, 1.0)
        else:
            cs = cu
        fs = np.min(self._f(xb[None, :], yb[None, :], cs), axis=0)
        tol = 1e-13 * self.L
        in_t = (yb <= self.a_max * self.sigma + tol) & (np.abs(xb) <= self.a_max * self.kappa + tol)
        ins = in_t & (fs <= 0.0)
        pts = self.env(cu)  # (3, m, 2)
        de = np.min(np.hypot(x[None, :] - pts[..., 0], y[None, :] - pts[..., 1]), axis=0)
        return ins, de

    def dist_S(self, x, y):
        """Exact in-plane distance of points to the swept centreline region ``S``.

        Outside the wedge ``W`` the nearest point of ``S`` lies on the polyline
        (``S`` lies in the quadrant at each end joint); inside it is the polyline or
        the envelope ``E``, whose local minimisers :meth:`candidates` enumerates.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        d = self.dist_polyline(x, y)
        if self.straight:
            return d
        inw = np.nonzero(self.in_wedge(x, y))[0]
        if inw.size == 0:
            return d
        xi, yi = x[inw], y[inw]
        xb, yb = self.to_bis(xi, yi)
        ins, de = self._env_queries(xi, yi, xb, yb)
        d[inw] = np.where(ins, 0.0, np.minimum(d[inw], de))
        return d

    def contains(self, x, y, r):
        """In-plane membership ``dist(q, S) <= r`` (vectorised, with quick tests)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        out = np.zeros(x.shape, dtype=bool)
        xmin = min(self.p1[0], self.p2[0]) - r
        xmax = max(0.0, self.p2[0]) + r
        ymax = self.p2[1] + r
        idx = np.nonzero((x >= xmin) & (x <= xmax) & (y >= -r) & (y <= ymax))[0]
        if idx.size == 0:
            return out
        xc, yc = x[idx], y[idx]
        xb, yb = self.to_bis(xc, yc)
        inw = self.in_wedge(xc, yc)
        # W below y' = h lies under the envelope's lowest point: inside S
        acc = inw & (yb <= self.h)
        left = np.nonzero(~acc)[0]
        near = self.dist_polyline(xc[left], yc[left]) <= r
        acc[left[near]] = True
        if not self.straight:
            rest = left[~near]
            rest = rest[inw[rest] & (yb[rest] <= self.a_max * self.sigma + r)]
            if rest.size:
                ins, de = self._env_queries(xc[rest], yc[rest], xb[rest], yb[rest])
                acc[rest] = ins | (de <= r)
        out[idx] = acc
        return out

    # -- boundary of Omega = S (+) disk(r) ----------------------------------------------
    def boundary(self, r: float) -> list[_Piece]:
        """Exact boundary of ``Omega`` as CCW pieces (lines, arcs, offset curve)."""
        a = self.alpha
        p1, p2 = self.p1, self.p2
        nout = np.array([self.sin_a, -self.cos_a])  # outward normal of the outgoing side
        pieces: list[_Piece] = [
            _Line(np.array([p1[0], -r]), np.array([0.0, -r])),
        ]
        if a > 0.0:
            pieces.append(_Arc(np.zeros(2), r, -0.5 * math.pi, a - 0.5 * math.pi))
        pieces.append(_Line(r * nout, p2 + r * nout))
        us, th1 = self.junction(r)
        th2 = math.pi + a - th1  # mirror image of the rear junction angle
        pieces.append(_Arc(p2, r, a - 0.5 * math.pi, th2))
        if us is not None and us > 0.0:
            pieces.append(_Offset(self, r, us, -us))
        pieces.append(_Arc(p1, r, th1, 1.5 * math.pi))
        return pieces

    def swallowtail(self, r: float) -> bool:
        """True when the end curvature radius is below ``r`` (offset needs trimming)."""
        return bool(self.rho_sigma(self.u_max) < r * self.sigma)

    def junction(self, r: float) -> tuple[float | None, float]:
        """Valid offset range ``[-u_s, u_s]`` and the rear end-circle junction angle.

        Returns ``(u_s, theta1)``: ``u_s = None`` when the offset curve is entirely
        inside ``Omega`` (the two end circles then meet on the bisector).
        """
        um = self.u_max
        if not self.swallowtail(r):
            return um, 0.5 * math.pi + self.beta0
        from scipy.optimize import brentq

        def F(u):  # inside (< 0) / outside (> 0) the rear joint's circle
            q = self.offset(np.array([u]), r)[0]
            return float(np.sum((q - self.p1) ** 2) - r * r)

        grid = np.linspace(-um, 0.0, 4001)
        q = self.offset(grid, r)
        fv = np.sum((q - self.p1) ** 2, axis=1) - r * r
        pos = np.nonzero(fv[1:] > 0.0)[0]
        if pos.size == 0:
            # whole offset inside: end circles meet on the bisector (x' = 0)
            yb = self.a_max * self.sigma + math.sqrt(max(r * r - (self.a_max * self.kappa) ** 2, 0))
            mx, my = self.from_bis(0.0, yb)
            th = math.atan2(my - self.p1[1], mx - self.p1[0])
            return None, th % (2.0 * math.pi)
        i = pos[0] + 1
        u_lo, u_hi = grid[i - 1], grid[i]
        us = brentq(F, u_lo, u_hi, xtol=1e-15, rtol=1e-15) if fv[i - 1] < 0.0 else u_lo
        m = self.offset(np.array([us]), r)[0]
        th = math.atan2(m[1] - self.p1[1], m[0] - self.p1[0]) % (2.0 * math.pi)
        return -us, th


# -- boundary pieces ----------------------------------------------------------------------
class _Piece:
    def sample(self, n: int) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def length(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def green(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class _Line(_Piece):
    def __init__(self, p0, p1):
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)

    def sample(self, n):
        t = np.linspace(0.0, 1.0, n)[:, None]
        return self.p0 + t * (self.p1 - self.p0)

    def length(self):
        return float(np.hypot(*(self.p1 - self.p0)))

    def green(self):
        return 0.5 * float(self.p0[0] * self.p1[1] - self.p1[0] * self.p0[1])


class _Arc(_Piece):
    def __init__(self, c, r, th0, th1):
        self.c, self.r, self.th0, self.th1 = np.asarray(c, float), float(r), th0, th1

    def sample(self, n):
        th = np.linspace(self.th0, self.th1, n)
        return self.c + self.r * np.stack([np.cos(th), np.sin(th)], axis=1)

    def length(self):
        return abs(self.th1 - self.th0) * self.r

    def green(self):
        r, (cx, cy), t0, t1 = self.r, self.c, self.th0, self.th1
        return 0.5 * (
            r * r * (t1 - t0)
            + r * (cx * (math.sin(t1) - math.sin(t0)) - cy * (math.cos(t1) - math.cos(t0)))
        )


class _Offset(_Piece):
    """Offset curve ``X(u) + r n(u)`` from ``u0`` to ``u1``."""

    def __init__(self, corner: _Corner2D, r: float, u0: float, u1: float):
        self.c, self.r, self.u0, self.u1 = corner, r, u0, u1

    def sample(self, n):
        return self.c.offset(np.linspace(self.u0, self.u1, n), self.r)

    def _quad(self, fn):
        u = 0.5 * (self.u0 + self.u1) + 0.5 * (self.u1 - self.u0) * _GAUSS_T
        return 0.5 * (self.u1 - self.u0) * float(np.sum(_GAUSS_W * fn(u)))

    def length(self):
        return abs(self._quad(lambda u: np.linalg.norm(self.c.offset_deriv(u, self.r), axis=1)))

    def green(self):
        def g(u):
            q = self.c.offset(u, self.r)
            dq = self.c.offset_deriv(u, self.r)
            return 0.5 * (q[:, 0] * dq[:, 1] - q[:, 1] * dq[:, 0])

        return self._quad(g)


def _sample_pieces(pieces: list[_Piece], n: int) -> np.ndarray:
    """Polygon (CCW, no repeated vertex) through all pieces with about ``n`` vertices."""
    lengths = np.array([p.length() for p in pieces])
    total = float(lengths.sum()) or 1.0
    out = []
    for p, ln in zip(pieces, lengths, strict=True):
        k = max(2, int(round(n * ln / total)) + 1)
        pts = p.sample(k)
        out.append(pts[:-1])
    poly = np.concatenate(out, axis=0)
    # drop (near-)duplicate consecutive vertices (zero-length pieces)
    keep = np.ones(len(poly), dtype=bool)
    step = np.linalg.norm(np.diff(poly, axis=0, append=poly[:1]), axis=1)
    keep[1:] = step[:-1] > 1e-12 * total
    return poly[keep]


# ---------------------------------------------------------------------------------------
# the 3DSE of one corner
# ---------------------------------------------------------------------------------------
def _frame_from_directions(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose columns are the corner frame's x, y, z in world."""
    x = d1 / np.linalg.norm(d1)
    zc = cross3(x, d2)
    nz = np.linalg.norm(zc)
    if nz > STRAIGHT_TOL:
        z = zc / nz
        # re-orthogonalise: for nearly straight corners zc carries cancellation error
        z = z - (z @ x) * x
        z /= np.linalg.norm(z)
        y = cross3(z, x)
    else:
        k = int(np.argmin(np.abs(x)))
        e = np.zeros(3)
        e[k] = 1.0
        y = e - (e @ x) * x
        y /= np.linalg.norm(y)
        z = cross3(x, y)
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class SafetyEnvelope:
    """The exact 3DSE of one corner: ``{p : dist_2D(p_xy, S) <= d_w, |z| <= d_w}``.

    Attributes
    ----------
    alpha : float
        Deflection angle at the corner, [rad], in ``[0, ALPHA_MAX]``.
    origin : (3,) ndarray
        Corner node ``T_i`` in world coordinates, [m].
    rotation : (3, 3) ndarray
        Columns are the corner frame's ``x`` (incoming direction), ``y`` (towards the
        outgoing side) and ``z`` (corner-plane normal) in world. For a straight corner
        (``|d1 x d2| <= STRAIGHT_TOL``) ``y`` is the deterministic perpendicular built
        from the world axis least aligned with ``x``.
    link_length : float
        Link length ``L = L_D``, [m].
    link_radius : float
        Link radius ``d_w``, [m].
    nodes : (3, 3) ndarray or None
        ``(T_{i-1}, T_i, T_{i+1})`` when built with :meth:`from_nodes`, [m].

    Notes
    -----
    Segments longer than ``L`` are fine: the link covers only the last ``L`` of the
    incoming and the first ``L`` of the outgoing segment. For ``alpha > pi/2`` the ray
    model applies (see the module docstring).
    """

    alpha: float
    origin: np.ndarray
    rotation: np.ndarray
    link_length: float
    link_radius: float
    nodes: np.ndarray | None = None
    _c: _Corner2D = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a = _check_alpha(self.alpha)
        L = _check_positive(self.link_length, "link_length")
        r = _check_positive(self.link_radius, "link_radius")
        o = _as_vec3(self.origin, "origin")
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise BadInputError("must be a (3, 3) rotation matrix", field="rotation")
        if np.linalg.det(R) < 0:
            raise BadInputError("must be right-handed (det = +1)", field="rotation")
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "link_length", L)
        object.__setattr__(self, "link_radius", r)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "_c", _Corner2D(a, L))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_nodes(
        cls,
        t_prev: Any,
        t_corner: Any,
        t_next: Any,
        link_length: float,
        link_radius: float,
        length_rtol: float | None = 1e-6,
    ) -> SafetyEnvelope:
        """Build the 3DSE of the corner ``T_i`` from three consecutive path nodes.

        Parameters
        ----------
        t_prev, t_corner, t_next : (3,) array_like
            Nodes ``T_{i-1}``, ``T_i``, ``T_{i+1}``, [m].
        link_length : float
            Link length ``L``, [m].
        link_radius : float
            Link radius ``d_w``, [m].
        length_rtol : float or None
            Both segments must be at least ``L (1 - length_rtol)`` long, otherwise a
            joint would leave its segment (onto the neighbouring one, which this
            single-corner model does not see) and :class:`BadInputError` is raised;
            ``None`` skips the check (the envelope then still uses ``L``).

        Returns
        -------
        SafetyEnvelope
        """
        t0 = _as_vec3(t_prev, "t_prev")
        t1 = _as_vec3(t_corner, "t_corner")
        t2 = _as_vec3(t_next, "t_next")
        L = _check_positive(link_length, "link_length")
        v1, v2 = t1 - t0, t2 - t1
        l1, l2 = float(np.linalg.norm(v1)), float(np.linalg.norm(v2))
        if l1 == 0.0 or l2 == 0.0:
            raise BadInputError("two consecutive nodes coincide", field="nodes")
        if length_rtol is not None:
            lim = L * (1.0 - float(length_rtol))
            for name, ln in (("t_prev", l1), ("t_next", l2)):
                if ln < lim:
                    raise BadInputError(
                        f"segment to {name} is {ln:.6g} m, shorter than the link length "
                        f"{L:.6g} m: resample the path at L_D spacing (or pass length_rtol)",
                        field=name,
                    )
        d1, d2 = v1 / l1, v2 / l2
        alpha = float(math.atan2(np.linalg.norm(cross3(d1, d2)), float(d1 @ d2)))
        return cls(
            alpha=alpha,
            origin=t1,
            rotation=_frame_from_directions(d1, d2),
            link_length=L,
            link_radius=link_radius,
            nodes=np.stack([t0, t1, t2]),
        )

    # -- frames -------------------------------------------------------------------------
    def to_local(self, points: Any) -> np.ndarray:
        """World points (m, 3) to the corner frame (m, 3), [m]."""
        p = _as_points(points)
        return (p - self.origin) @ self.rotation

    def to_world(self, local: Any) -> np.ndarray:
        """Corner-frame points (m, 3) to world (m, 3), [m]."""
        q = _as_points(local, "local")
        return self.origin + q @ self.rotation.T

    # -- exact queries ------------------------------------------------------------------
    def contains(self, points: Any) -> np.ndarray:
        """Exact membership of world points, shape (m,) bool.

        Parameters
        ----------
        points : (m, 3) array_like
            World points, [m].
        """
        q = self.to_local(points)
        r = self.link_radius
        out = np.zeros(q.shape[0], dtype=bool)
        k = np.nonzero(np.abs(q[:, 2]) <= r)[0]
        if k.size:
            out[k] = self._c.contains(q[k, 0], q[k, 1], r)
        return out

    def signed_distance(self, points: Any) -> np.ndarray:
        """Signed Euclidean distance to the 3DSE, shape (m,), [m]; negative inside.

        Exact for every point outside the region. Inside it returns
        ``max(dist_2D(p_xy, S) - d_w, |z| - d_w)``, which has the right sign and is
        never below the true value: the penetration depth is under- (never over-)
        estimated.
        """
        q = self.to_local(points)
        r = self.link_radius
        d2 = self._c.dist_S(q[:, 0], q[:, 1]) - r
        dz = np.abs(q[:, 2]) - r
        outside = (d2 > 0.0) | (dz > 0.0)
        return np.where(
            outside,
            np.hypot(np.maximum(d2, 0.0), np.maximum(dz, 0.0)),
            np.maximum(d2, dz),
        )

    def centreline_distance(self, points: Any) -> np.ndarray:
        """In-plane distance of the points' projections to ``S``, shape (m,), [m]."""
        q = self.to_local(points)
        return self._c.dist_S(q[:, 0], q[:, 1])

    # -- shape --------------------------------------------------------------------------
    def outline(self, n: int = 400) -> np.ndarray:
        """Boundary of the planar section ``Omega`` (CCW polygon), shape (k, 2), [m]."""
        return _sample_pieces(self._c.boundary(self.link_radius), int(n))

    def area(self) -> float:
        """In-plane area of ``Omega = S (+) disk(d_w)``, [m^2] (Green's theorem, exact
        pieces, 64-point Gauss-Legendre on the offset curve)."""
        return float(sum(p.green() for p in self._c.boundary(self.link_radius)))

    def centreline_area(self) -> float:
        """Area of the swept centreline region ``S``, [m^2]."""
        return _centreline_area(self._c)

    def volume(self) -> float:
        """Volume of the 3DSE prism ``Omega x [-d_w, d_w]``, [m^3]."""
        return self.area() * 2.0 * self.link_radius

    def mesh(self, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
        """Closed, outward-oriented triangle mesh of the 3DSE in world coordinates.

        ``Omega`` is star-shaped with respect to ``O`` (``S`` is, and Minkowski sums
        with a centred disk keep that), so caps are fans around ``O``.

        Parameters
        ----------
        n : int
            Approximate number of outline vertices.

        Returns
        -------
        vertices : (V, 3) ndarray
            World coordinates, [m].
        faces : (F, 3) ndarray of int
            Vertex indices, counter-clockwise seen from outside.
        """
        poly = self.outline(n)
        k = len(poly)
        r = self.link_radius
        top = np.column_stack([poly, np.full(k, r)])
        bot = np.column_stack([poly, np.full(k, -r)])
        verts = np.vstack([top, bot, [[0.0, 0.0, r], [0.0, 0.0, -r]]])
        it, ib = np.arange(k), np.arange(k) + k
        jt, jb = np.roll(it, -1), np.roll(ib, -1)
        ct, cb = 2 * k, 2 * k + 1
        faces = np.vstack(
            [
                np.column_stack([np.full(k, ct), it, jt]),
                np.column_stack([np.full(k, cb), jb, ib]),
                np.column_stack([ib, jb, jt]),
                np.column_stack([ib, jt, it]),
            ]
        )
        return self.to_world(verts), faces.astype(np.int64)

    def convex_pieces(self, n: int = 64) -> list[np.ndarray]:
        """The region as a union of convex prisms (vertex arrays (V, 3), world, [m]).

        Each piece is the prism over a fan triangle ``(O, v_j, v_{j+1})`` of a coarser
        outline merged greedily while the union stays convex; useful for convex-only
        collision back-ends. The union covers the sampled outline polygon.
        """
        poly = self.outline(n)
        pieces: list[np.ndarray] = []
        cur = [np.zeros(2), poly[0]]
        for j in range(1, len(poly) + 1):
            nxt = poly[j % len(poly)]
            trial = np.array([*cur, nxt])
            if len(trial) > 3 and not _is_convex_ccw(trial):
                pieces.append(np.array(cur))
                cur = [np.zeros(2), cur[-1], nxt]
            else:
                cur.append(nxt)
        pieces.append(np.array(cur))
        r = self.link_radius
        out = []
        for pc in pieces:
            pts = np.vstack([np.column_stack([pc, np.full(len(pc), s)]) for s in (r, -r)])
            out.append(self.to_world(pts))
        return out

    # -- smooth form --------------------------------------------------------------------
    def smooth_clearance(self, points: Any, options: SmoothOptions | None = None):
        """Smooth conservative clearance of world points (needs :meth:`from_nodes`).

        See :func:`smooth_clearance`.
        """
        if self.nodes is None:
            raise BadInputError("built without nodes; use SafetyEnvelope.from_nodes", field="nodes")
        return smooth_clearance(self.nodes, points, self.link_length, self.link_radius, options)


def _is_convex_ccw(poly: np.ndarray) -> bool:
    d = np.diff(poly, axis=0, append=poly[:1])
    cr = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cr >= -1e-15))


def _centreline_area(c: _Corner2D) -> float:
    """Area of ``S`` by Green's theorem: the path P1 -> O -> P2 contributes nothing
    (both legs are radial from O), then the envelope from P2 back to P1."""
    if c.straight:
        return 0.0
    um = c.u_max
    u = -um * _GAUSS_T  # nodes from +um to -um
    x = c.env(u)
    dx = (c.rho_sigma(u) / c.w(u))[:, None] * c.direction(u)
    g = 0.5 * (x[:, 0] * dx[:, 1] - x[:, 1] * dx[:, 0])
    return -um * float(np.sum(_GAUSS_W * g))


# ---------------------------------------------------------------------------------------
# deviation L_H and the virtual guiding pipeline
# ---------------------------------------------------------------------------------------
def deviation_hausdorff(alpha: float, link_length: float) -> float:
    """Hausdorff distance ``L_H`` between the swept centreline region and the polyline.

    The polyline is ``T_{i-1} T_i T_{i+1}`` with both segments ``L`` long. For
    ``alpha <= pi/2`` the farthest swept point is the envelope midpoint (``beta =
    alpha/2``), whose distance to both segments is ``L_H = (L/2) sin(alpha/2)``. Beyond
    90 deg (ray model) the value is found numerically and includes the retreat of the
    rear joint behind ``T_{i-1}``.

    Parameters
    ----------
    alpha : float
        Deflection angle, [rad].
    link_length : float
        Link length ``L``, [m].

    Returns
    -------
    float
        ``L_H``, [m]; linear in ``L``.
    """
    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    if a <= 0.5 * math.pi:
        return 0.5 * L * math.sin(0.5 * a)
    c = _Corner2D(a, L)
    end = L * np.array([c.cos_a, c.sin_a])

    def dist(u):
        q = c.env(np.atleast_1d(u))
        d_in = _seg_dist(q[:, 0], q[:, 1], -L, 0.0, 0.0, 0.0)
        d_out = _seg_dist(q[:, 0], q[:, 1], 0.0, 0.0, end[0], end[1])
        return np.minimum(d_in, d_out)

    from scipy.optimize import minimize_scalar

    g = np.linspace(-c.u_max, c.u_max, 4001)
    d = dist(g)
    i = int(np.argmax(d))
    lo, hi = g[max(i - 1, 0)], g[min(i + 1, len(g) - 1)]
    best = float(d[i])
    if hi > lo:
        res = minimize_scalar(
            lambda u: -float(dist(u)[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-13},
        )
        best = max(best, -float(res.fun))
    # the rear joint retreats to a_max behind O, i.e. a_max - L behind T_{i-1}
    return max(best, c.a_max - L)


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


# ---------------------------------------------------------------------------------------
# smooth conservative clearance (numpy and CasADi from one generic definition)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SmoothOptions:
    r"""Construction of the smooth clearance ``g`` (defaults are the ones quoted).

    ``g`` is a smooth max of eight *certificates* ``c_k``; each is ``<= 0`` on the exact
    region and ``<= dist(p, region)`` outside, so ``g >= delta`` proves a clearance of
    ``delta``. In the corner plane (bisector coordinates ``x', y'``):

    * ``C_I`` inner envelope: ``min_u f(u) - d_w`` bounded below by sampling
      ``n_lines`` link lines ``u_j`` uniform in ``[-1, 1]``:
      ``smin_j f(u_j) - d_w - M_+ Delta^2 / 8`` with ``Delta = 2 / (n_lines - 1)`` and
      ``M = 2h - sigma^2 y'_+ >= f''`` (for ``y' < 0`` the certificate is negative
      anyway since ``u = 0`` is sampled);
    * ``C_o1``, ``C_o2``: the outer offset lines (paper's eq. (11));
    * outer arc: ``|q| - d_w`` inside the normal cone of the corner (exact rounded
      corner instead of the paper's sharp one);
    * chord ``P1 P2`` offset by ``d_w``;
    * behind each end joint ``P``: ``|q - P| - d_w`` inside the sector of directions
      ``[pi/2 + psi, 3 pi/2]`` (corner frame, rear joint; mirrored at the front). With
      ``psi = max(0, alpha - pi/2)`` this is exact where the offset curve needs no
      trimming (``rho_end >= d_w``); over ``rho_end / d_w in [1 + gate_width, 1]`` the
      sector shrinks smoothly to the normal cone of the hull (``psi = alpha/2``),
      which is always valid;
    * ``C_h``: ``|z| - d_w``.

    The smooth max/min are C^1 piecewise polynomials that equal max/min once the
    arguments differ by more than the smoothing length ``w``: ``smax <= max`` (loss
    at most ``2 w / 27``), ``smin <= min`` (loss at most ``w / 4``); no ``log(K)/t``
    offset is paid. For near-straight corners (``alpha < straight_blend[0]``) the
    corner plane is undefined and ``g`` is the clearance of the roll-invariant tube
    of radius ``L_H + sqrt(2) d_w`` around both segments, blended (C^1 convex
    combination of the two valid bounds) into the corner form up to
    ``straight_blend[1]``.

    *Conservative margin* ``mu``: ``g(p) < 0`` only if ``dist(p, region) < mu``. In the
    corner plane ``mu <= M_+ Delta^2 / 8 + O(w)`` along the inner envelope (about
    ``(2 - sigma^2) h / (2 (n_lines - 1)^2)``), ``O(w)`` elsewhere, except where the
    swallowtail gate is active (``rho_end < d_w (1 + gate_width)``, e.g. the default
    arm above 79 deg): there the wedge between the end-joint circle, the line
    ``y = d_w`` and the chord offset is not certified, up to about
    ``d_w (sec(alpha/4) - 1)`` deep (8 % of ``d_w`` at 90 deg). Below
    ``straight_blend[0]`` it is the tube's ``(sqrt(2) - 1) d_w + L_H`` (the price of a
    square prism section whose roll is undefined). At the prism edges the margin grows
    by ``sqrt(2)`` (max of two distances). :func:`conservative_margin` measures ``mu``
    in the corner plane; for ``L = 0.1285``, ``d_w = 0.05`` and the defaults:
    0.05 / 0.10 / 0.18 / 0.21 mm at 10 / 30 / 60 / 75 deg, 3.6-3.7 mm at 85-90 deg.

    Attributes
    ----------
    n_lines : int
        Odd number (>= 3) of sampled link lines for ``C_I``. Default 13.
    smoothing : float or None
        Smoothing length ``w`` of the smooth max/min and of the safe abs/sqrt, [m].
        ``None``: ``1e-3 * link_length``.
    straight_blend : (float, float)
        Deflection interval over which the straight-tube form is blended into the
        corner form, [rad]. Default (0.5 deg, 2 deg).
    gate_width : float
        Relative width of the swallowtail gate, [-]. Default 0.25.
    """

    n_lines: int = 13
    smoothing: float | None = None
    straight_blend: tuple[float, float] = (math.radians(0.5), math.radians(2.0))
    gate_width: float = 0.25

    def __post_init__(self) -> None:
        if int(self.n_lines) != self.n_lines or self.n_lines < 3 or self.n_lines % 2 == 0:
            raise BadInputError(f"must be an odd integer >= 3, got {self.n_lines}", field="n_lines")
        if self.smoothing is not None:
            _check_positive(self.smoothing, "smoothing")
        lo, hi = self.straight_blend
        if not (0.0 < lo < hi < 0.25 * math.pi):
            raise BadInputError("need 0 < lo < hi < 45 deg", field="straight_blend")
        if not self.gate_width > 0.0:
            raise BadInputError("must be positive", field="gate_width")


@dataclass(frozen=True)
class SmoothClearance:
    """Value and gradients of the smooth clearance for ``m`` points.

    Attributes
    ----------
    value : (m,) ndarray
        ``g``, [m]; ``g <= dist(p, 3DSE)`` outside, ``g <= 0`` inside.
    grad_nodes : (m, 3, 3) ndarray
        ``dg / dT`` with rows ``T_{i-1}, T_i, T_{i+1}``, [-].
    grad_point : (m, 3) ndarray
        ``dg / dp``, [-].
    """

    value: np.ndarray
    grad_nodes: np.ndarray
    grad_point: np.ndarray


class _Dual:
    """Forward-mode dual numbers over numpy arrays: value (m,), derivative (m, n)."""

    __slots__ = ("v", "d")
    __array_ufunc__ = None  # numpy scalars defer to the reflected operators

    def __init__(self, v, d):
        self.v = v
        self.d = d

    def __add__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.v + o.v, self.d + o.d)
        return _Dual(self.v + o, self.d)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.v - o.v, self.d - o.d)
        return _Dual(self.v - o, self.d)

    def __rsub__(self, o):
        return _Dual(o - self.v, -self.d)

    def __neg__(self):
        return _Dual(-self.v, -self.d)

    def __mul__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.v * o.v, self.d * o.v[:, None] + o.d * self.v[:, None])
        return _Dual(self.v * o, self.d * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, _Dual):
            q = self.v / o.v
            return _Dual(q, (self.d - o.d * q[:, None]) / o.v[:, None])
        return _Dual(self.v / o, self.d / o)

    def __rtruediv__(self, o):
        q = o / self.v
        return _Dual(q, -self.d * (q / self.v)[:, None])

    def _cmp(self, o, op):
        return op(self.v, o.v if isinstance(o, _Dual) else o)

    def __lt__(self, o):
        return self._cmp(o, np.less)

    def __le__(self, o):
        return self._cmp(o, np.less_equal)

    def __gt__(self, o):
        return self._cmp(o, np.greater)

    def __ge__(self, o):
        return self._cmp(o, np.greater_equal)


class _DualOps:
    @staticmethod
    def sqrt(x):
        v = np.sqrt(x.v)
        return _Dual(v, x.d * (0.5 / v)[:, None])

    @staticmethod
    def sin(x):
        return _Dual(np.sin(x.v), x.d * np.cos(x.v)[:, None])

    @staticmethod
    def cos(x):
        return _Dual(np.cos(x.v), -x.d * np.sin(x.v)[:, None])

    @staticmethod
    def atan2(y, x):
        r2 = y.v * y.v + x.v * x.v
        return _Dual(np.arctan2(y.v, x.v), (x.v[:, None] * y.d - y.v[:, None] * x.d) / r2[:, None])

    @staticmethod
    def fabs(x):
        return _Dual(np.abs(x.v), x.d * np.sign(x.v)[:, None])

    @staticmethod
    def if_else(c, a, b):
        c = np.asarray(c, dtype=bool)
        ref = a if isinstance(a, _Dual) else b
        if not isinstance(ref, _Dual):
            return np.where(c, a, b)
        m, n = ref.d.shape
        av, ad = (a.v, a.d) if isinstance(a, _Dual) else (np.broadcast_to(a, (m,)), 0.0)
        bv, bd = (b.v, b.d) if isinstance(b, _Dual) else (np.broadcast_to(b, (m,)), 0.0)
        return _Dual(np.where(c, av, bv), np.where(c[:, None], ad, bd))

    @staticmethod
    def fmin(a, b):
        return _DualOps.if_else(a <= b, a, b)

    @staticmethod
    def fmax(a, b):
        return _DualOps.if_else(a >= b, a, b)


class _ValueOps:
    sqrt = staticmethod(np.sqrt)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan2 = staticmethod(np.arctan2)
    fabs = staticmethod(np.abs)
    if_else = staticmethod(np.where)
    fmin = staticmethod(np.minimum)
    fmax = staticmethod(np.maximum)


def _casadi_ops():
    import casadi as ca

    class _CasadiOps:
        sqrt = staticmethod(ca.sqrt)
        sin = staticmethod(ca.sin)
        cos = staticmethod(ca.cos)
        atan2 = staticmethod(ca.atan2)
        fabs = staticmethod(ca.fabs)
        fmin = staticmethod(ca.fmin)
        fmax = staticmethod(ca.fmax)

        @staticmethod
        def if_else(c, a, b):
            return ca.if_else(c, a, b)

    return _CasadiOps


# -- smooth primitives (generic over the backend B) ---------------------------------------
# Written with fabs/fmax only (no if_else), min/max as (a + b -+ |a - b|) / 2 so that the
# derivative at a tie is the symmetric one.
def _smax_lb(B, a, b, w):
    """C^1 smooth max, ``max - 2w/27 <= smax <= max``, exact when ``|a - b| >= w``."""
    s = B.fabs(a - b)
    t = B.fmax(w - s, 0.0)
    return 0.5 * (a + b + s) - s * t * t / (2.0 * w * w)


def _smin_lb(B, a, b, w):
    """C^1 smooth min, ``min - w/4 <= smin <= min``, exact when ``|a - b| >= w``."""
    s = B.fabs(a - b)
    t = B.fmax(w - s, 0.0)
    return 0.5 * (a + b - s) - t * t / (4.0 * w)


def _smax_ub(B, a, b, w):
    """C^1 smooth max, ``max <= smax <= max + w/4``, exact when ``|a - b| >= w``."""
    s = B.fabs(a - b)
    t = B.fmax(w - s, 0.0)
    return 0.5 * (a + b + s) + t * t / (4.0 * w)


def _abs_lb(B, x, w):
    return _smax_lb(B, x, -x, 2.0 * w)


def _abs_ub(B, x, w):
    return _smax_ub(B, x, -x, 2.0 * w)


def _sqrt_lb(B, s, d):
    """C^1 lower bound of ``sqrt(s)`` (``s >= 0``), exact for ``s >= d^2``.

    Below ``d^2`` it is ``3 s / (2 d) - s^2 / (2 d^3) <= sqrt(s)``.
    """
    d2 = d * d
    t = B.fmin(s, d2)
    return B.sqrt(B.fmax(s, d2)) - d + 1.5 * t / d - t * t / (2.0 * d2 * d)


def _smoothstep(B, x):
    xc = B.fmin(B.fmax(x, 0.0), 1.0)
    return xc * xc * (3.0 - 2.0 * xc)


def _reduce(B, fn, items, w):
    items = list(items)
    while len(items) > 1:
        nxt = [fn(B, items[i], items[i + 1], w) for i in range(0, len(items) - 1, 2)]
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a, b):
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


_EPS_SIG = 1e-12


def _clearance_generic(B, t0, t1, t2, p, L, r, opt: SmoothOptions, w):
    """The smooth clearance, written once for every backend ``B``.

    ``t0, t1, t2, p`` are 3-tuples of backend scalars (or of rows, one entry per point).
    """
    # -- corner quantities (shared by all points) --
    v1, v2 = _sub(t1, t0), _sub(t2, t1)
    l1 = B.sqrt(_dot(v1, v1) + _EPS_SIG**2)
    l2 = B.sqrt(_dot(v2, v2) + _EPS_SIG**2)
    d1 = (v1[0] / l1, v1[1] / l1, v1[2] / l1)
    d2 = (v2[0] / l2, v2[1] / l2, v2[2] / l2)
    sv = _sub(d2, d1)
    mv = (d1[0] + d2[0], d1[1] + d2[1], d1[2] + d2[2])
    s2 = 0.25 * _dot(sv, sv)  # sin^2(alpha/2)
    sig = B.sqrt(s2 + _EPS_SIG**2)
    kap = B.sqrt(0.25 * _dot(mv, mv) + _EPS_SIG**2)
    cosa = _dot(d1, d2)
    sina = 2.0 * sig * kap
    zc = _cross(d1, d2)
    h = L * sig / (2.0 * kap)
    amax = B.if_else(cosa >= 0.0, L, L / sina)
    mvx = (mv[0] / (2.0 * kap), mv[1] / (2.0 * kap), mv[2] / (2.0 * kap))
    svy = (sv[0] / (2.0 * sig), sv[1] / (2.0 * sig), sv[2] / (2.0 * sig))
    zcz = (zc[0] / sina, zc[1] / sina, zc[2] / sina)
    n = opt.n_lines
    us = [float(u) for u in np.linspace(-1.0, 1.0, n)]
    wj = [B.sqrt(B.fmax(1.0 - s2 * (u * u), 1e-12)) for u in us]
    su = [sig * u for u in us]
    cj = [h * (1.0 - u * u) for u in us]
    corr = 0.125 * (2.0 / (n - 1)) ** 2
    half = B.atan2(sig, kap)  # alpha / 2
    beta_hat = _smax_ub(B, 0.0 * sig, 2.0 * half - 0.5 * math.pi, w / L)
    rho_end = B.if_else(cosa >= 0.0, 2.0 * L * cosa, -L * cosa) / sina
    gate = 1.0 - _smoothstep(B, (rho_end / r - 1.0) / opt.gate_width)
    psi = beta_hat + gate * (half - beta_hat)
    cpsi, spsi = B.cos(0.5 * psi), B.sin(0.5 * psi)
    mx, my = kap * cpsi + sig * spsi, kap * spsi - sig * cpsi  # d1 rotated by psi/2
    p1x, p1y = -amax * kap, amax * sig

    # -- per point --
    rel = _sub(p, t1)
    xb = _dot(rel, mvx)
    yb = _dot(rel, svy)
    zb = _dot(rel, zcz)
    # inner envelope (C_I)
    fs = [wj[j] * yb - su[j] * xb - cj[j] for j in range(n)]
    ypos = 0.5 * (yb + _abs_lb(B, yb, w))
    curv = _smax_ub(B, 2.0 * h - s2 * ypos, 0.0 * h, w)
    c_in = _reduce(B, _smin_lb, fs, w) - r - corr * curv
    # outer lines (C_o1, C_o2) and the rounded outer corner
    c_o1 = -kap * yb - sig * xb - r  # -y
    c_o2 = -kap * yb + sig * xb - r  # -n(alpha).q
    q_d1 = kap * xb - sig * yb
    q_d2 = kap * xb + sig * yb
    c_arc = _smin_lb(
        B, _sqrt_lb(B, xb * xb + yb * yb, w) - r, 0.5 * (q_d1 - q_d2 - B.fabs(q_d1 + q_d2)), w
    )
    # chord P1 P2
    c_ch = yb - amax * sig - r
    # behind the end joints (front: mirror x' -> -x')
    ends = []
    for sgn in (1.0, -1.0):
        gx = sgn * xb - p1x
        gy = yb - p1y
        dist = _sqrt_lb(B, gx * gx + gy * gy, w)
        along = gx * mx + gy * my
        perp = gy * mx - gx * my
        cut = -along * cpsi - _abs_ub(B, perp, w) * spsi
        ends.append(_smin_lb(B, dist - r, cut, w))
    # height planes (C_h)
    c_h = _abs_lb(B, zb, w) - r
    g_frame = _reduce(B, _smax_lb, [c_in, c_o1, c_o2, c_arc, c_ch, ends[0], ends[1], c_h], w)

    # near-straight corners: roll-invariant tube of radius L_H + sqrt(2) r around the
    # two segments (smooth min of the squared distances, then a lower-bound sqrt)
    rr = _dot(rel, rel)
    ta, tb = _dot(rel, d1), _dot(rel, d2)
    ra = B.fmin(B.fmax(ta, -amax), 0.0 * amax)
    rb = B.fmin(B.fmax(tb, 0.0 * amax), amax)
    da2 = rr - ra * (2.0 * ta - ra)
    db2 = rr - rb * (2.0 * tb - rb)
    dmin = _sqrt_lb(B, B.fmax(_smin_lb(B, da2, db2, w * L), 0.0 * rr), w)
    g_round = dmin - (0.5 * L * sig + math.sqrt(2.0) * r)
    lo, hi = (math.sin(0.5 * a) ** 2 for a in opt.straight_blend)
    wt = _smoothstep(B, (s2 - lo) / (hi - lo))
    return wt * g_frame + (1.0 - wt) * g_round


def _smooth_args(link_length, link_radius, options):
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    opt = options if options is not None else SmoothOptions()
    if not isinstance(opt, SmoothOptions):
        raise BadInputError("must be a SmoothOptions instance", field="options")
    w = opt.smoothing if opt.smoothing is not None else 1e-3 * L
    return L, r, opt, w


def _nodes3(nodes_triple: Any) -> np.ndarray:
    t = np.asarray(nodes_triple, dtype=float)
    if t.shape != (3, 3) or not np.all(np.isfinite(t)):
        raise BadInputError(
            f"expected a finite (3, 3) array of nodes (T_prev, T_i, T_next), got {t.shape}",
            field="nodes_triple",
        )
    return t


def smooth_clearance(
    nodes_triple: Any,
    points: Any,
    link_length: float,
    link_radius: float,
    options: SmoothOptions | None = None,
    gradient: bool = True,
) -> SmoothClearance | np.ndarray:
    """Smooth conservative clearance of points from one corner's 3DSE (numpy).

    Parameters
    ----------
    nodes_triple : (3, 3) array_like
        Rows ``T_{i-1}, T_i, T_{i+1}``, [m].
    points : (m, 3) array_like
        World points, [m].
    link_length, link_radius : float
        ``L`` and ``d_w``, [m].
    options : SmoothOptions, optional
        Construction parameters.
    gradient : bool
        Return a :class:`SmoothClearance` with gradients (forward-mode dual numbers);
        ``False`` returns only the values, shape (m,).

    Returns
    -------
    SmoothClearance or ndarray
        ``g <= dist(p, 3DSE)`` for points outside, ``g <= 0`` inside; C^1 in the
        nodes and the point. Same function as :func:`smooth_clearance_casadi`.
    """
    L, r, opt, w = _smooth_args(link_length, link_radius, options)
    t = _nodes3(nodes_triple)
    p = _as_points(points)
    m = p.shape[0]
    if not gradient:
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = [tuple(np.full(m, t[i, k]) for k in range(3)) for i in range(3)]
            pp = tuple(p[:, k] for k in range(3))
            return np.asarray(_clearance_generic(_ValueOps, *tt, pp, L, r, opt, w), dtype=float)
    value = np.empty(m)
    gn = np.empty((m, 3, 3))
    gp = np.empty((m, 3))
    chunk = 4096
    for s in range(0, m, chunk):
        e = min(m, s + chunk)
        k = e - s
        eye = np.eye(12)
        tt = [
            tuple(
                _Dual(np.full(k, t[i, c]), np.broadcast_to(eye[3 * i + c], (k, 12)))
                for c in range(3)
            )
            for i in range(3)
        ]
        pp = tuple(_Dual(p[s:e, c], np.broadcast_to(eye[9 + c], (k, 12))) for c in range(3))
        with np.errstate(divide="ignore", invalid="ignore"):
            g = _clearance_generic(_DualOps, *tt, pp, L, r, opt, w)
        value[s:e] = g.v
        gn[s:e] = g.d[:, :9].reshape(k, 3, 3)
        gp[s:e] = g.d[:, 9:]
    return SmoothClearance(value=value, grad_nodes=gn, grad_point=gp)


def smooth_clearance_casadi(
    t_prev: Any,
    t_corner: Any,
    t_next: Any,
    p: Any,
    link_length: float,
    link_radius: float,
    options: SmoothOptions | None = None,
) -> Any:
    """Smooth conservative clearance as a CasADi expression.

    Parameters
    ----------
    t_prev, t_corner, t_next : casadi SX/MX/DM (3, 1)
        Nodes ``T_{i-1}, T_i, T_{i+1}``, [m] (e.g. decision variables).
    p : casadi SX/MX/DM (3, M)
        Points, one per column, [m]; the corner quantities are shared between them.
    link_length, link_radius : float
        ``L`` and ``d_w``, [m] (numbers, not symbols).
    options : SmoothOptions, optional

    Returns
    -------
    casadi expression (1, M)
        ``g`` of each point; identical to :func:`smooth_clearance`.
    """
    L, r, opt, w = _smooth_args(link_length, link_radius, options)
    B = _casadi_ops()
    for name, v in (("t_prev", t_prev), ("t_corner", t_corner), ("t_next", t_next)):
        if tuple(v.shape) != (3, 1):
            raise BadInputError(f"expected a (3, 1) vector, got {v.shape}", field=name)
    if p.shape[0] != 3:
        raise BadInputError(f"expected a (3, M) matrix, got {p.shape}", field="p")
    tt = [tuple(v[k] for k in range(3)) for v in (t_prev, t_corner, t_next)]
    pp = tuple(p[k, :] for k in range(3))
    return _clearance_generic(B, *tt, pp, L, r, opt, w)


def clearance_function(
    link_length: float,
    link_radius: float,
    n_points: int,
    options: SmoothOptions | None = None,
    jit: bool = False,
) -> Any:
    """A ``casadi.Function`` returning value and per-point gradients for ``n_points``.

    Inputs ``(t_prev (3,1), t_corner (3,1), t_next (3,1), P (3, n))``; outputs
    ``g (1, n)``, ``dg_dnodes (9, n)`` (column ``j``: gradient of ``g_j`` w.r.t.
    ``(t_prev, t_corner, t_next)`` stacked) and ``dg_dp (3, n)``. Built as one point's
    reverse-mode gradient mapped over the columns (cheapest for many points).

    Parameters
    ----------
    link_length, link_radius : float
        ``L`` and ``d_w``, [m].
    n_points : int
        Number of point columns.
    options : SmoothOptions, optional
    jit : bool
        Compile the single-point function with CasADi's JIT (needs a C compiler;
        about 9x faster than the virtual machine, see ``hrm-opt bench``).
    """
    import casadi as ca

    L, r, opt, _ = _smooth_args(link_length, link_radius, options)
    if int(n_points) < 1:
        raise BadInputError(f"must be a positive integer, got {n_points}", field="n_points")
    t0, t1, t2, q = (ca.SX.sym(n, 3) for n in ("t_prev", "t_corner", "t_next", "p"))
    g = smooth_clearance_casadi(t0, t1, t2, q, L, r, opt)
    x = ca.vertcat(t0, t1, t2)
    fopts: dict[str, Any] = {}
    if jit:
        fopts = {
            "jit": True,
            "compiler": "shell",
            "jit_options": {"flags": ["-O3", "-march=native"]},
        }
    one = ca.Function(
        "clearance_3dse_1",
        [t0, t1, t2, q],
        [g, ca.gradient(g, x), ca.gradient(g, q)],
        ["t_prev", "t_corner", "t_next", "p"],
        ["g", "dg_dnodes", "dg_dp"],
        fopts,
    )
    return one.map(int(n_points))


# ---------------------------------------------------------------------------------------
# verification helpers the lead can quote
# ---------------------------------------------------------------------------------------
def _swept_segments(alpha: float, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Link positions by the sine rule on a uniform grid of the link angle beta.

    Written independently of the slide-parameter formulas used everywhere else.
    """
    if alpha == 0.0:
        a = np.linspace(L, 0.0, n)
        b = L - a
    else:
        beta = np.linspace(0.0, alpha, n)
        a = L * np.sin(alpha - beta) / math.sin(alpha)
        b = L * np.sin(beta) / math.sin(alpha)
    rear = np.stack([-a, np.zeros_like(a)], axis=1)
    front = b[:, None] * np.array([math.cos(alpha), math.sin(alpha)])
    return rear, front


def _refined_sweep_dist(alpha: float, L: float, q: np.ndarray, n: int = 4001) -> np.ndarray:
    """Distance of points (m, 2) to the union of swept link centrelines: dense beta grid,
    then a bounded scalar minimisation around the best grid position (independent of
    the envelope formulas)."""
    from scipy.optimize import minimize_scalar

    rear, front = _swept_segments(alpha, L, n)
    d = front - rear
    ll = np.maximum(np.sum(d * d, axis=1), 1e-300)
    out = np.empty(len(q))
    for s in range(0, len(q), 64):
        qq = q[s : s + 64, None, :] - rear[None]
        t = np.clip(np.sum(qq * d[None], axis=2) / ll, 0.0, 1.0)
        dd = np.linalg.norm(qq - t[..., None] * d[None], axis=2)
        out[s : s + 64] = np.min(dd, axis=1)
        if alpha == 0.0:
            continue
        for i, k in enumerate(np.argmin(dd, axis=1)):
            lo = alpha * max(k - 1, 0) / (n - 1)
            hi = alpha * min(k + 1, n - 1) / (n - 1)
            pt = q[s + i]

            def fn(beta, pt=pt):
                a = L * math.sin(alpha - beta) / math.sin(alpha)
                b = L * math.sin(beta) / math.sin(alpha)
                r0 = np.array([-a, 0.0])
                e = b * np.array([math.cos(alpha), math.sin(alpha)]) - r0
                tt = min(max(float(np.dot(pt - r0, e) / max(e @ e, 1e-300)), 0.0), 1.0)
                return float(np.linalg.norm(pt - r0 - tt * e))

            res = minimize_scalar(fn, bounds=(lo, hi), method="bounded", options={"xatol": 1e-14})
            out[s + i] = min(out[s + i], float(res.fun))
    return out


def tightness_gap(alpha: float, link_length: float, link_radius: float, n: int = 400) -> float:
    """Worst tightness gap of the exact 3DSE section against a brute-force sweep.

    ``n`` points on the boundary of ``Omega`` (from the exact boundary pieces) are
    compared with the distance to the union of swept link centrelines computed by
    brute force (sine-rule positions on a dense ``beta`` grid, refined by a bounded
    1-D minimisation): every boundary point should lie exactly ``d_w`` from the sweep,
    i.e. on the boundary of some swept capsule section and inside none.

    Returns
    -------
    float
        ``max |dist(q, sweep) - d_w|`` over the boundary samples, [m].
    """
    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    poly = _sample_pieces(_Corner2D(a, L).boundary(r), int(n))
    d = _refined_sweep_dist(a, L, poly)
    return float(np.max(np.abs(d - r)))


def conservative_margin(
    alpha: float,
    link_length: float,
    link_radius: float,
    options: SmoothOptions | None = None,
    n: int = 300,
) -> float:
    """Estimated conservative margin ``mu`` of the smooth clearance in the corner plane.

    For ``n`` points ``q`` on the boundary of ``Omega`` (outward normal ``nu``), finds by
    bisection the smallest ``delta`` with ``g(q + delta nu) >= 0``; ``mu`` is the
    largest such ``delta`` (capped by the exact distance of ``q + delta nu`` to the
    region).

    Returns
    -------
    float
        ``mu``, [m]: points of the corner plane farther than ``mu`` from the region
        have ``g >= 0`` (sampled estimate).
    """
    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    env = SafetyEnvelope(a, np.zeros(3), np.eye(3), L, r)
    d1 = np.array([1.0, 0.0, 0.0])
    d2 = np.array([math.cos(a), math.sin(a), 0.0])
    nodes = np.stack([-L * d1, np.zeros(3), L * d2])
    poly = env.outline(int(n))
    tang = np.roll(poly, -1, axis=0) - np.roll(poly, 1, axis=0)
    nu = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
    nu /= np.linalg.norm(nu, axis=1, keepdims=True)

    def g_at(dl):
        q = poly + dl[:, None] * nu
        pts = np.column_stack([q, np.zeros(len(q))])
        return smooth_clearance(nodes, pts, L, r, options, gradient=False)

    lo = np.zeros(len(poly))
    hi = np.full(len(poly), 0.5 * r + 0.05 * L)
    hi = np.where(g_at(hi) >= 0.0, hi, 4.0 * r + L)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        pos = g_at(mid) >= 0.0
        hi = np.where(pos, mid, hi)
        lo = np.where(pos, lo, mid)
    pts = np.column_stack([poly + hi[:, None] * nu, np.zeros(len(poly))])
    sd = env.signed_distance(pts)
    return float(np.max(np.minimum(hi, np.maximum(sd, 0.0))))


# ---------------------------------------------------------------------------------------
# drawing
# ---------------------------------------------------------------------------------------
def plot_envelope(
    alpha: float,
    link_length: float,
    link_radius: float,
    ax: Any = None,
    n_positions: int = 7,
    scale: float = 1.0,
    color: str | None = None,
    label: str | None = None,
    show_links: bool = True,
    show_pipeline: bool = False,
) -> Any:
    """Draw one corner in its corner-plane frame (matplotlib, imported here only).

    Draws the reference polyline, ``n_positions`` link positions (centreline and
    capsule outline), the centreline envelope ``E``, the 3DSE section outline and,
    optionally, the pipeline section of radius ``L_H + d_w``.

    Parameters
    ----------
    alpha, link_length, link_radius : float
        Deflection [rad], ``L`` and ``d_w`` [m].
    ax : matplotlib Axes, optional
        Target axes (a new figure if omitted).
    n_positions : int
        Number of link positions drawn (0 for none).
    scale : float
        Factor applied to lengths (1000 draws in mm).
    color, label : str, optional
        Colour and legend label of the 3DSE outline.
    show_links, show_pipeline : bool
        Draw link positions / the pipeline section.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt

    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    if ax is None:
        _, ax = plt.subplots()
    c = _Corner2D(a, L)
    env = SafetyEnvelope(a, np.zeros(3), np.eye(3), L, r)
    s = float(scale)
    poly = np.vstack([[-L, 0.0], [0.0, 0.0], L * np.array([c.cos_a, c.sin_a])])
    ax.plot(poly[:, 0] * s, poly[:, 1] * s, "k--", lw=1.0)
    if show_links and n_positions > 0:
        a_, b_ = c.rear_front(np.linspace(-1.0, 1.0, int(n_positions)))
        for ai, bi in zip(a_, b_, strict=True):
            p0 = np.array([-ai, 0.0])
            p1 = bi * np.array([c.cos_a, c.sin_a])
            ax.plot([p0[0] * s, p1[0] * s], [p0[1] * s, p1[1] * s], color="0.55", lw=0.8)
            cap = _capsule_boundary(p0, p1, r, 80)
            cap = np.vstack([cap, cap[:1]])
            ax.plot(cap[:, 0] * s, cap[:, 1] * s, color="0.8", lw=0.5)
    e = envelope_curve(a, L, 200)
    ax.plot(e[:, 0] * s, e[:, 1] * s, color=color or "C1", lw=1.0, ls=":")
    o = env.outline(600)
    o = np.vstack([o, o[:1]])
    ax.plot(o[:, 0] * s, o[:, 1] * s, color=color or "C0", lw=1.5, label=label)
    if show_pipeline:
        R = deviation_hausdorff(a, L) + r
        for p0, p1 in ((poly[0], poly[1]), (poly[1], poly[2])):
            cap = _capsule_boundary(p0, p1, R, 200)
            cap = np.vstack([cap, cap[:1]])
            ax.plot(cap[:, 0] * s, cap[:, 1] * s, color="C3", lw=0.8, ls="-.")
    ax.set_aspect("equal")
    return ax


# ---------------------------------------------------------------------------------------
# Node-space parametrisation: the same closed forms as functions of the three nodes, in
# numpy or CasADi (one code path, two array backends), for the optimisers.
#
# Parametrised by the rear distance ``a`` in ``[0, L]`` (no division by sin(alpha), smooth
# through the straight case): ``b(a) = -a cos(alpha) + sqrt(L^2 - a^2 sin^2(alpha))``,
# ``R(a) = T_i - a u_in``, ``F(a) = T_i + b(a) u_out``, and the tangent point of the line
# family with its envelope ``X = R + t (F - R)`` with ``t = b (d . u_out) / L^2``,
# ``d = F - R`` (from ``t = sin(beta) cos(alpha - beta) / sin(alpha)``, with
# ``sin(beta) / sin(alpha) = b / L`` and ``cos(alpha - beta) = d . u_out / L``). For a right
# angle between the rays it is the astroid's ``t = b^2 / L^2``. Valid for alpha < 90 deg
# (both joints on their segments); tested against :func:`envelope_curve`.
# ---------------------------------------------------------------------------------------


class _NP:
    """numpy array backend of the node-space formulas."""

    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def dot(a, b):
        # keepdims: (n, 3) . (3,) -> (n, 1), so one formula broadcasts over all samples
        return np.sum(a * b, axis=-1, keepdims=True)

    @staticmethod
    def clip(x, lo, hi):
        return np.clip(x, lo, hi)

    @staticmethod
    def fmax(a, b):
        return np.maximum(a, b)


class _CA:
    """CasADi twin of :class:`_NP` (casadi imported on first use)."""

    @staticmethod
    def sqrt(x):
        import casadi as ca

        return ca.sqrt(x)

    @staticmethod
    def dot(a, b):
        import casadi as ca

        return ca.dot(a, b)

    @staticmethod
    def clip(x, lo, hi):
        import casadi as ca

        return ca.fmin(ca.fmax(x, lo), hi)

    @staticmethod
    def fmax(a, b):
        import casadi as ca

        return ca.fmax(a, b)


def _backend(x):
    return _CA if type(x).__module__.startswith("casadi") else _NP


def _unit(v, be, eps=1e-12):
    return v / be.sqrt(be.dot(v, v) + eps * eps)


def corner_rear_range(alpha_cos, link_length: float, front_max: float | None = None):
    """Smallest rear distance ``a_min`` when the front end stops at ``front_max`` [m].

    By the law of cosines ``a = -b cos(alpha) + sqrt(L^2 - b^2 sin^2(alpha))``; the full
    sweep (``front_max = L``) has ``a_min = 0``.
    """
    if front_max is None:
        return 0.0
    be = _backend(alpha_cos)
    b = front_max
    s2 = be.fmax(1.0 - alpha_cos * alpha_cos, 0.0)
    return -b * alpha_cos + be.sqrt(be.fmax(link_length**2 - b * b * s2, 0.0))


def envelope_points(t_prev, t_corner, t_next, link_length: float, fractions, a_min=0.0):
    """Points of the envelope ``E`` of a corner, for rear distances ``a = a_min + s (L - a_min)``.

    Parameters
    ----------
    t_prev, t_corner, t_next : (3,) arrays or CasADi 3-vectors
        The nodes ``T_{i-1}, T_i, T_{i+1}`` [m].
    link_length : float
        ``L`` [m].
    fractions : sequence of float
        Values ``s`` in ``[0, 1]``.
    a_min : float or CasADi scalar
        Smallest rear distance (see :func:`corner_rear_range`), [m].

    Returns
    -------
    list of points or (n, 3) array
        CasADi: one ``(3, 1)`` expression per fraction. numpy: an ``(n, 3)`` array (the
        same formula, broadcast over all fractions at once).
    """
    be = _backend(t_corner)
    L = float(link_length)
    if be is _NP:
        t_prev, t_corner, t_next = (np.asarray(v, dtype=float) for v in (t_prev, t_corner, t_next))
    u_in = _unit(t_corner - t_prev, be)
    u_out = _unit(t_next - t_corner, be)
    c = be.dot(u_in, u_out)
    s2 = be.fmax(1.0 - c * c, 0.0)

    def at(a):
        root = be.sqrt(be.fmax(L * L - a * a * s2, 1e-18))
        b = -a * c + root
        R = t_corner - a * u_in
        F = t_corner + b * u_out
        d = F - R
        t = be.clip(b * be.dot(d, u_out) / (L * L), 0.0, 1.0)
        return R + t * d

    if be is _NP:
        s = np.asarray(fractions, dtype=float)[:, None]
        return at(a_min + s * (L - a_min))
    return [at(a_min + float(s) * (L - a_min)) for s in fractions]


def segment_points(p, q, fractions):
    """Points ``p + s (q - p)`` for the given fractions.

    CasADi: a list of ``(3, 1)`` expressions; numpy: an ``(n, 3)`` array.
    """
    if _backend(p) is _NP and _backend(q) is _NP:
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        return p + np.asarray(fractions, dtype=float)[:, None] * (q - p)
    return [p + float(s) * (q - p) for s in fractions]
