r"""The smooth form of the 3DSE: a C^1 lower bound of the distance of a point to a corner's 3DSE.

``g(T_{i-1}, T_i, T_{i+1}, p)`` is built from the paper's description of the region
(eq. (11)): the inner envelope ``C_I``, the outer envelopes ``C_o1``, ``C_o2`` and the
height planes ``C_h``, with the rounded outer corner and the end caps the exact region
has (:mod:`hrm_opt.geometry.envelope`). It is conservative: ``g(p) <= dist(p, 3DSE)`` for
every ``p`` outside the exact region and ``g(p) <= 0`` inside, so ``g >= delta`` proves a
clearance of at least ``delta``; :class:`SmoothOptions` gives the construction and the
conservative margin. It is the evaluation strategy of the 3DSE corner clearance for
obstacles given as points (mesh surfaces, point clouds;
:mod:`hrm_opt.constraints.corner_clearance`).

Written once, in CasADi (:func:`smooth_clearance_casadi`); numbers come from the same
expression called numerically (:func:`smooth_clearance`, :func:`clearance_function`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hrm_opt.constraints.base import Arg, Constraint
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.envelope import SafetyEnvelope
from hrm_opt.ranges import check_ranges, option

__all__ = [
    "SmoothOptions",
    "SmoothClearance",
    "SmoothEnvelope",
    "smooth_clearance",
    "smooth_clearance_casadi",
    "clearance_function",
    "conservative_margin",
]

_EPS_SIG = 1e-12


def _positive(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInputError(f"must be a number, got {value!r}", field=name) from None
    if not (math.isfinite(v) and v > 0.0):
        raise BadInputError(f"must be a positive finite length [m], got {value!r}", field=name)
    return v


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
        Odd number of sampled link lines for ``C_I``. Default 13; range odd, in [3, 201].
    smoothing : float or None
        Smoothing length ``w`` of the smooth max/min and of the safe abs/sqrt, [m].
        ``None``: ``1e-3 * link_length``; range (0, 0.01] m.
    straight_blend : (float, float)
        Deflection interval over which the straight-tube form is blended into the
        corner form, [rad]. Default (0.5 deg, 2 deg); ``0 < lo < hi < 45 deg``.
    gate_width : float
        Relative width of the swallowtail gate, [-]. Default 0.25; range (0, 1].
    """

    n_lines: int = option(13, ge=3, le=201, odd=True)
    smoothing: float | None = option(None, gt=0.0, le=0.01, unit="m", kind=float)
    straight_blend: tuple[float, float] = (math.radians(0.5), math.radians(2.0))
    gate_width: float = option(0.25, gt=0.0, le=1.0)

    def __post_init__(self) -> None:
        check_ranges(self)
        blend = self.straight_blend
        if not (
            isinstance(blend, tuple | list)
            and len(blend) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in blend)
            and 0.0 < blend[0] < blend[1] < 0.25 * math.pi
        ):
            raise BadInputError(
                f"need two angles 0 < lo < hi < 45 deg [rad], got {blend!r}", field="straight_blend"
            )


# Written with fabs/fmax only (no if_else), min/max as (a + b -+ |a - b|) / 2 so that the
# derivative at a tie is the symmetric one.
def _smax_lb(a, b, w):
    """C^1 smooth max, ``max - 2w/27 <= smax <= max``, exact when ``|a - b| >= w``."""
    s = ca.fabs(a - b)
    t = ca.fmax(w - s, 0.0)
    return 0.5 * (a + b + s) - s * t * t / (2.0 * w * w)


def _smin_lb(a, b, w):
    """C^1 smooth min, ``min - w/4 <= smin <= min``, exact when ``|a - b| >= w``."""
    s = ca.fabs(a - b)
    t = ca.fmax(w - s, 0.0)
    return 0.5 * (a + b - s) - t * t / (4.0 * w)


def _smax_ub(a, b, w):
    """C^1 smooth max, ``max <= smax <= max + w/4``, exact when ``|a - b| >= w``."""
    s = ca.fabs(a - b)
    t = ca.fmax(w - s, 0.0)
    return 0.5 * (a + b + s) + t * t / (4.0 * w)


def _abs_lb(x, w):
    return _smax_lb(x, -x, 2.0 * w)


def _abs_ub(x, w):
    return _smax_ub(x, -x, 2.0 * w)


def _sqrt_lb(s, d):
    """C^1 lower bound of ``sqrt(s)`` (``s >= 0``), exact for ``s >= d^2``.

    Below ``d^2`` it is ``3 s / (2 d) - s^2 / (2 d^3) <= sqrt(s)``.
    """
    d2 = d * d
    t = ca.fmin(s, d2)
    return ca.sqrt(ca.fmax(s, d2)) - d + 1.5 * t / d - t * t / (2.0 * d2 * d)


def _smoothstep(x):
    xc = ca.fmin(ca.fmax(x, 0.0), 1.0)
    return xc * xc * (3.0 - 2.0 * xc)


def _reduce(fn, items, w):
    items = list(items)
    while len(items) > 1:
        nxt = [fn(items[i], items[i + 1], w) for i in range(0, len(items) - 1, 2)]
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


def _clearance_expr(t0, t1, t2, p, L, r, opt: SmoothOptions, w):
    """The smooth clearance ``g`` of one point (3-tuples of CasADi scalars), [m]."""
    # -- corner quantities (shared by all points) --
    v1, v2 = _sub(t1, t0), _sub(t2, t1)
    l1 = ca.sqrt(_dot(v1, v1) + _EPS_SIG**2)
    l2 = ca.sqrt(_dot(v2, v2) + _EPS_SIG**2)
    d1 = (v1[0] / l1, v1[1] / l1, v1[2] / l1)
    d2 = (v2[0] / l2, v2[1] / l2, v2[2] / l2)
    sv = _sub(d2, d1)
    mv = (d1[0] + d2[0], d1[1] + d2[1], d1[2] + d2[2])
    s2 = 0.25 * _dot(sv, sv)  # sin^2(alpha/2)
    sig = ca.sqrt(s2 + _EPS_SIG**2)
    kap = ca.sqrt(0.25 * _dot(mv, mv) + _EPS_SIG**2)
    cosa = _dot(d1, d2)
    sina = 2.0 * sig * kap
    zc = _cross(d1, d2)
    h = L * sig / (2.0 * kap)
    amax = ca.if_else(cosa >= 0.0, L, L / sina)
    mvx = (mv[0] / (2.0 * kap), mv[1] / (2.0 * kap), mv[2] / (2.0 * kap))
    svy = (sv[0] / (2.0 * sig), sv[1] / (2.0 * sig), sv[2] / (2.0 * sig))
    zcz = (zc[0] / sina, zc[1] / sina, zc[2] / sina)
    n = opt.n_lines
    us = [float(u) for u in np.linspace(-1.0, 1.0, n)]
    wj = [ca.sqrt(ca.fmax(1.0 - s2 * (u * u), 1e-12)) for u in us]
    su = [sig * u for u in us]
    cj = [h * (1.0 - u * u) for u in us]
    corr = 0.125 * (2.0 / (n - 1)) ** 2
    half = ca.atan2(sig, kap)  # alpha / 2
    beta_hat = _smax_ub(0.0 * sig, 2.0 * half - 0.5 * math.pi, w / L)
    rho_end = ca.if_else(cosa >= 0.0, 2.0 * L * cosa, -L * cosa) / sina
    gate = 1.0 - _smoothstep((rho_end / r - 1.0) / opt.gate_width)
    psi = beta_hat + gate * (half - beta_hat)
    cpsi, spsi = ca.cos(0.5 * psi), ca.sin(0.5 * psi)
    mx, my = kap * cpsi + sig * spsi, kap * spsi - sig * cpsi  # d1 rotated by psi/2
    p1x, p1y = -amax * kap, amax * sig

    # -- per point --
    rel = _sub(p, t1)
    xb = _dot(rel, mvx)
    yb = _dot(rel, svy)
    zb = _dot(rel, zcz)
    # inner envelope (C_I)
    fs = [wj[j] * yb - su[j] * xb - cj[j] for j in range(n)]
    ypos = 0.5 * (yb + _abs_lb(yb, w))
    curv = _smax_ub(2.0 * h - s2 * ypos, 0.0 * h, w)
    c_in = _reduce(_smin_lb, fs, w) - r - corr * curv
    # outer lines (C_o1, C_o2) and the rounded outer corner
    c_o1 = -kap * yb - sig * xb - r  # -y
    c_o2 = -kap * yb + sig * xb - r  # -n(alpha).q
    q_d1 = kap * xb - sig * yb
    q_d2 = kap * xb + sig * yb
    c_arc = _smin_lb(
        _sqrt_lb(xb * xb + yb * yb, w) - r, 0.5 * (q_d1 - q_d2 - ca.fabs(q_d1 + q_d2)), w
    )
    # chord P1 P2
    c_ch = yb - amax * sig - r
    # behind the end joints (front: mirror x' -> -x')
    ends = []
    for sgn in (1.0, -1.0):
        gx = sgn * xb - p1x
        gy = yb - p1y
        dist = _sqrt_lb(gx * gx + gy * gy, w)
        along = gx * mx + gy * my
        perp = gy * mx - gx * my
        cut = -along * cpsi - _abs_ub(perp, w) * spsi
        ends.append(_smin_lb(dist - r, cut, w))
    # height planes (C_h)
    c_h = _abs_lb(zb, w) - r
    g_frame = _reduce(_smax_lb, [c_in, c_o1, c_o2, c_arc, c_ch, ends[0], ends[1], c_h], w)

    # near-straight corners: roll-invariant tube of radius L_H + sqrt(2) r around the
    # two segments (smooth min of the squared distances, then a lower-bound sqrt)
    rr = _dot(rel, rel)
    ta, tb = _dot(rel, d1), _dot(rel, d2)
    ra = ca.fmin(ca.fmax(ta, -amax), 0.0 * amax)
    rb = ca.fmin(ca.fmax(tb, 0.0 * amax), amax)
    da2 = rr - ra * (2.0 * ta - ra)
    db2 = rr - rb * (2.0 * tb - rb)
    dmin = _sqrt_lb(ca.fmax(_smin_lb(da2, db2, w * L), 0.0 * rr), w)
    g_round = dmin - (0.5 * L * sig + math.sqrt(2.0) * r)
    lo, hi = (math.sin(0.5 * a) ** 2 for a in opt.straight_blend)
    wt = _smoothstep((s2 - lo) / (hi - lo))
    return wt * g_frame + (1.0 - wt) * g_round


def _smooth_args(link_length, link_radius, options):
    L = _positive(link_length, "link_length")
    r = _positive(link_radius, "link_radius")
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


def _one_point_function(L: float, r: float, opt: SmoothOptions, w: float) -> ca.Function:
    """``(t_prev, t_corner, t_next, p) -> g`` for one point, all (3, 1) [m] -> (1, 1) [m]."""
    return points_function(L, r, opt, w, 1)


def points_function(L: float, r: float, opt: SmoothOptions, w: float, n: int) -> ca.Function:
    """``(t_prev, t_corner, t_next (3, 1), P (3, n)) -> g (1, n)`` [m]: the corner's
    quantities computed once, then each point column (built once per size)."""
    key = (L, r, opt, w, int(n))
    fn = _ONE.get(key)
    if fn is None:
        t0, t1, t2 = (ca.SX.sym(s, 3) for s in ("t_prev", "t_corner", "t_next"))
        P = ca.SX.sym("p", 3, int(n))
        tt = [tuple(v[k] for k in range(3)) for v in (t0, t1, t2)]
        g = _clearance_expr(*tt, tuple(P[k, :] for k in range(3)), L, r, opt, w)
        fn = ca.Function(
            f"smooth_3dse_{n}", [t0, t1, t2, P], [g], ["t_prev", "t_corner", "t_next", "p"], ["g"]
        )
        if len(_ONE) > 64:
            _ONE.pop(next(iter(_ONE)))
        _ONE[key] = fn
    return fn


_ONE: dict = {}
_MAPPED: dict = {}


def _points(points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape[0] == 3:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise BadInputError(f"expected an (m, 3) array, got shape {p.shape}", field="points")
    if not np.all(np.isfinite(p)):
        raise BadInputError("contains non-finite values", field="points")
    return p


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


def smooth_clearance(
    nodes_triple: Any,
    points: Any,
    link_length: float,
    link_radius: float,
    options: SmoothOptions | None = None,
    gradient: bool = True,
) -> SmoothClearance | np.ndarray:
    """Smooth conservative clearance of points from one corner's 3DSE, as numbers.

    The CasADi expression of :func:`smooth_clearance_casadi`, mapped over the points and
    evaluated numerically (gradients by CasADi's reverse mode).

    Parameters
    ----------
    nodes_triple : (3, 3) array_like
        Rows ``T_{i-1}, T_i, T_{i+1}``, [m].
    points : (m, 3) array_like
        World points, [m].
    link_length, link_radius : float
        ``L`` and ``d_w``, [m].
    options : SmoothOptions, optional
    gradient : bool
        Return a :class:`SmoothClearance` with gradients; ``False`` returns only the
        values, shape (m,).

    Returns
    -------
    SmoothClearance or ndarray
        ``g <= dist(p, 3DSE)`` for points outside, ``g <= 0`` inside.
    """
    L, r, opt, w = _smooth_args(link_length, link_radius, options)
    t = _nodes3(nodes_triple)
    p = _points(points)
    m = p.shape[0]
    F = _mapped(L, r, opt, w, m, gradient)
    out = F(t[0], t[1], t[2], p.T)
    value = np.asarray(out[0] if gradient else out, dtype=float).reshape(-1)
    if not gradient:
        return value
    gn = np.asarray(out[1], dtype=float).T.reshape(m, 3, 3)
    gp = np.asarray(out[2], dtype=float).T
    return SmoothClearance(value=value, grad_nodes=gn, grad_point=gp)


def _mapped(L, r, opt, w, m: int, gradient: bool, jit: bool = False) -> ca.Function:
    """Values for ``m`` points (:func:`points_function`), or values and per-point
    gradients (one point's reverse-mode gradient mapped over the columns)."""
    if not gradient:
        return points_function(L, r, opt, w, m)
    key = (L, r, opt, w, m, gradient, jit)
    fn = _MAPPED.get(key)
    if fn is None:
        one = _one_point_function(L, r, opt, w)
        t0, t1, t2, q = (ca.SX.sym(n, 3) for n in ("t_prev", "t_corner", "t_next", "p"))
        g = one(t0, t1, t2, q)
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
        fn = one.map(int(m), [True, True, True, False], [False] * one.n_out())
        if len(_MAPPED) > 64:
            _MAPPED.pop(next(iter(_MAPPED)))
        _MAPPED[key] = fn
    return fn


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
        Points, one per column, [m].
    link_length, link_radius : float
        ``L`` and ``d_w``, [m] (numbers, not symbols).
    options : SmoothOptions, optional

    Returns
    -------
    casadi expression (1, M)
        ``g`` of each point.
    """
    L, r, opt, w = _smooth_args(link_length, link_radius, options)
    for name, v in (("t_prev", t_prev), ("t_corner", t_corner), ("t_next", t_next)):
        if tuple(v.shape) != (3, 1):
            raise BadInputError(f"expected a (3, 1) vector, got {v.shape}", field=name)
    if p.shape[0] != 3:
        raise BadInputError(f"expected a (3, M) matrix, got {p.shape}", field="p")
    return points_function(L, r, opt, w, int(p.shape[1]))(t_prev, t_corner, t_next, p)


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
        about 6x faster than the virtual machine, see ``hrm-opt bench``).
    """
    L, r, opt, w = _smooth_args(link_length, link_radius, options)
    if int(n_points) < 1:
        raise BadInputError(f"must be a positive integer, got {n_points}", field="n_points")
    return _mapped(L, r, opt, w, int(n_points), True, jit)


class SmoothEnvelope(Constraint):
    """The smooth form as a registered constraint: ``g(T_{i-1}, T_i, T_{i+1}, p) >= 0`` [m].

    Parameters
    ----------
    link_length, link_radius : float
        ``L`` and ``d_w`` [m].
    options : SmoothOptions, optional
    """

    name = "smooth_3dse"
    units = "m"
    inputs = (Arg("t_prev", (3, 1)), Arg("t_corner", (3, 1)), Arg("t_next", (3, 1)),
              Arg("p", (3, 1)))  # fmt: skip

    def __init__(self, link_length: float, link_radius: float, options=None):
        self.L, self.r, self.opt, self.w = _smooth_args(link_length, link_radius, options)

    def expression(self, t0, t1, t2, p):
        return _one_point_function(self.L, self.r, self.opt, self.w)(t0, t1, t2, p)

    def example(self, rng):
        a = math.radians(rng.uniform(10.0, 80.0))
        d1 = np.array([1.0, 0.0, 0.0])
        d2 = np.array([math.cos(a), math.sin(a), 0.0])
        nodes = np.stack([-self.L * d1, np.zeros(3), self.L * d2]) + 0.01 * rng.normal(size=(3, 3))
        p = np.array([0.3 * self.L, 0.6 * self.L + 1.5 * self.r, 0.2 * self.r])
        return [nodes[0], nodes[1], nodes[2], p + 0.01 * rng.normal(size=3)]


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
    env = SafetyEnvelope(alpha, np.zeros(3), np.eye(3), link_length, link_radius)
    a, L, r = env.alpha, env.link_length, env.link_radius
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
