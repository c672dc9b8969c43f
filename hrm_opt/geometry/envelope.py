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
The smooth conservative form of the region (a C^1 lower bound of the distance to it,
built from the inner envelope, the outer envelopes and the height planes of eq. (11))
is a constraint of the optimisers and lives in
:mod:`hrm_opt.constraints.smooth_envelope`; it is tested against the exact queries here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrm_opt._linalg import cross3
from hrm_opt.constants import MAX_LINK_SIZE, MIN_LINK_SIZE
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.corner_plane import _Corner2D, _sample_pieces, _seg_dist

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
]

#: Largest deflection angle accepted, [rad] (150 deg; the ray model then needs the
#: segment lines straight over ``2 L``).
ALPHA_MAX = math.radians(150.0)
#: ``|d1 x d2|`` below which a corner counts as straight and its normal is arbitrary.
STRAIGHT_TOL = 1e-9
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
    """A link length or radius [m]: finite, in :data:`~hrm_opt.constants.MIN_LINK_SIZE` ..
    :data:`~hrm_opt.constants.MAX_LINK_SIZE` (or zero, with ``allow_zero``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(f"must be a number, got {value!r}", field=name) from None
    ok = (allow_zero and v == 0.0) or (math.isfinite(v) and MIN_LINK_SIZE <= v <= MAX_LINK_SIZE)
    if not ok:
        zero = "0 or " if allow_zero else ""
        raise BadInputError(
            f"must be a length of {zero}{MIN_LINK_SIZE:g} .. {MAX_LINK_SIZE:g} m, got {value!r}",
            field=name,
        )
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
