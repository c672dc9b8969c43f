r"""The 3DSE corner clearance: one definition, two evaluation strategies, one numeric twin.

The constraint says that the region a link sweeps as it slides through the corner
``T_i`` (the corner's 3DSE, :mod:`hrm_opt.geometry.envelope`) keeps at least a margin
``m`` [m] from an obstacle. It is written once here, as CasADi functions of the corner's
nodes ``(T_{i-1}, T_i, T_{i+1})`` (and, at the path's last corner, the fraction ``f`` of
the last link at which the tip stops), and evaluated two ways, chosen by obstacle type:

*Sampled boundary* - analytic obstacles (sphere, capsule, cylinder, box).
    ``K`` boundary samples ``x_k`` of the swept centreline region
    (:mod:`hrm_opt.constraints.corner_samples`: the envelope ``E`` and the straight link
    positions) against the obstacle's smooth signed distance ``sd`` (CasADi): the
    *pieces* ``sd(x_k) - m - rho``, where ``m`` includes the link radius ``d_w`` and
    ``rho`` is half the largest gap between neighbouring samples (``sd`` is
    1-Lipschitz, so the region's boundary between samples is no closer than
    ``rho``); the row is their soft minimum (a lower bound of the minimum). Conservative
    up to the tangent-plane sag of ``sd`` between samples, which is second order.

*Smooth form* - obstacles given as points (mesh surfaces).
    The inner-envelope / outer-envelope / height smooth form ``g``
    (:mod:`hrm_opt.constraints.smooth_envelope`; ``g <= dist(p, 3DSE)``) at obstacle
    points ``p_j``, each with a cover radius ``c_j`` (every obstacle point lies within
    ``c_j`` of some ``p_j``): pieces ``g(T, p_j) - c_j - m``. A mesh's points come from
    a refinement of its triangles (:class:`hrm_opt.geometry.surface.SurfaceHierarchy`)
    that stops wherever a triangle is proven clear, so the points are dense only where
    the surface is near the 3DSE; the optimisers take the critical ones as parameters,
    refreshed between outer iterations.

Both are conservative lower bounds of the clearance of the links' sweep (tested against
the exact 3DSE distance and against each other). They bound slightly different regions:
the sampled pieces the swept capsules ``S (+) ball(d_w)`` themselves, the smooth form the
paper's prism ``Omega x [-d_w, d_w]`` around them (larger by up to ``(sqrt(2) - 1) d_w``
at its edges), so near the prism's edges the smooth form is the more conservative one.

Known limits of the sampled strategy (pre-existing, kept for the published figures): it
samples the boundary of ``S``; a convex obstacle's signed distance can be smallest in the
interior of ``S`` (an obstacle off the corner plane, over the middle of the region), and
``rho`` covers that only because the default sample gaps are large enough.

:class:`SceneClearance` evaluates the same functions numerically against a whole scene
for the geometric method and the scan heuristic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from hrm_opt.constants import BROAD_PHASE_REACH, FAR_PIECE
from hrm_opt.constraints.base import Arg, Constraint
from hrm_opt.constraints.corner_samples import corner_rear_range, envelope_points, segment_points
from hrm_opt.constraints.numeric import Evaluator
from hrm_opt.constraints.smooth_envelope import SmoothOptions, _mapped, _smooth_args
from hrm_opt.geometry.surface import split

__all__ = [
    "softmin",
    "CornerClearance",
    "CornerRow",
    "CornerPointRow",
    "CornerValue",
    "SceneClearance",
    "surface_clearance",
    "region_reach",
    "corner_clearance",
    "slot_count",
]


def softmin(v, sharpness: float):
    """Smooth lower bound of ``min(v)``: ``-log(sum(exp(-s v))) / s`` (never above the min).

    Shifted by the hard minimum for numerical stability; the shift cancels exactly in
    value and derivative. The bias is at most ``log(len(v)) / s``.
    """
    m = ca.mmin(v)
    return m - ca.log(ca.sum1(ca.exp(-sharpness * (v - m)))) / sharpness


class CornerClearance:
    """The 3DSE clearance of one corner, for every obstacle type (see the module docstring).

    Parameters
    ----------
    link_length, link_radius : float
        ``L_D`` and ``d_w`` [m].
    envelope_samples, link_samples : int
        Samples of the envelope curve and of each straight link position.
    last : bool
        The path's last corner: its outgoing link (from ``T_i`` to the tip, a fraction
        ``f`` of the link) is sampled too, the envelope ends where the front joint stops,
        and ``f`` is an input.
    sharpness : float
        ``s`` of the soft minimum of the pieces [1/m].
    max_points : int
        Obstacle points per (corner, point obstacle) row of the smooth-form strategy.
    smooth_options : SmoothOptions, optional

    Attributes
    ----------
    points : casadi.Function
        ``(t_prev, t_corner, t_next[, f]) -> Q`` the ``(K, 3)`` boundary samples [m].
    K : int
    """

    def __init__(
        self,
        link_length: float,
        link_radius: float,
        *,
        envelope_samples: int = 31,
        link_samples: int = 25,
        last: bool = False,
        sharpness: float = 3000.0,
        max_points: int = 48,
        smooth_options: SmoothOptions | None = None,
    ):
        L = self.L = float(link_length)
        self.r = float(link_radius)
        self.last = bool(last)
        self.sharpness = float(sharpness)
        self.max_points = int(max_points)
        tp, tc, tn = (ca.SX.sym(n, 3) for n in ("tp", "tc", "tn"))
        fs = ca.SX.sym("f")
        fr_env = np.linspace(0.0, 1.0, envelope_samples)
        fr_link = np.linspace(0.0, 1.0, link_samples)
        if last:
            u_in, u_out = (tc - tp) / L, (tn - tc) / L
            a_min = corner_rear_range(ca.dot(u_in, u_out), L, fs * L)
            tip = tc + fs * (tn - tc)
            # the final link position, from its rear joint a_min behind T_i to the tip,
            # closes the swept region where the envelope stops
            rear = tc - a_min * (tc - tp) / ca.sqrt(ca.dot(tc - tp, tc - tp) + 1e-24)
            pts = (
                envelope_points(tp, tc, tn, L, fr_env, a_min)
                + segment_points(tp, tc, fr_link)
                + segment_points(tc, tip, fr_link)
                + segment_points(rear, tip, fr_link)
            )
            args = [tp, tc, tn, fs]
        else:
            pts = envelope_points(tp, tc, tn, L, fr_env) + segment_points(tp, tc, fr_link)
            args = [tp, tc, tn]
        self.K = K = len(pts)
        n_e, n_l = int(envelope_samples), int(link_samples)
        self.blocks = [(0, n_e)] + [(s, s + n_l) for s in range(n_e, K, n_l)]
        P = ca.horzcat(*pts).T
        self.points = ca.Function("points", args, [P])
        self._args, self._P = args, P
        self._Q = ca.SX.sym("q", K, 3)
        self._rho = ca.SX.sym("rho")
        self._m = ca.SX.sym("m")
        self._sampled: dict = {}
        self._smooth = _smooth_args(L, link_radius, smooth_options)
        self._point_fns: dict = {}
        self._evaluators: dict = {}

    @cached_property
    def points_jacobian(self) -> ca.Function:
        """``(t_prev, t_corner, t_next[, f]) -> (Q, d vec(Q) / d inputs)`` (expanded)."""
        args, P = self._args, self._P
        J = ca.densify(ca.jacobian(ca.vec(P), ca.vertcat(*args)))
        return ca.Function(f"points_jac_{self.K}", args, [P, J]).expand()

    @cached_property
    def softmin(self) -> ca.Function:
        """``v (K, 1) -> `` the soft minimum of the ``K`` pieces (:func:`softmin`)."""
        v = ca.SX.sym("v", self.K)
        return ca.Function(f"softmin_{self.K}", [v], [softmin(v, self.sharpness)])

    # ------------------------------------------------------------------ sampled strategy
    def cover_expression(self, Q):
        """``rho``: half the largest gap between neighbouring samples of ``Q (K, 3)`` [m]
        (``sd`` is 1-Lipschitz, so between samples it is at most ``rho`` below them)."""
        gaps = []
        for a, b in self.blocks:
            if b - a > 1:
                d = Q[a + 1 : b, :] - Q[a : b - 1, :]
                gaps.append(ca.sqrt(ca.sum2(d * d)))
        return 0.5 * ca.mmax(ca.vertcat(*gaps))

    @cached_property
    def sample(self) -> Evaluator:
        """Numbers: ``(t_prev, t_corner, t_next[, f]) -> [Q (K, 3), rho]``."""
        args = [ca.SX.sym(n, 3) for n in ("tp", "tc", "tn")]
        if self.last:
            args.append(ca.SX.sym("f"))
        Q = self.points(*args)
        return Evaluator(ca.Function("samples", args, [Q, self.cover_expression(Q)]))

    def cover(self, Q: np.ndarray) -> float:
        """:meth:`cover_expression` of numeric samples ``Q (K, 3)`` [m]."""
        return float(self._cover_eval(Q)[0][0])

    @cached_property
    def _cover_eval(self) -> Evaluator:
        return Evaluator(ca.Function("cover", [self._Q], [self.cover_expression(self._Q)]))

    def evaluator(self, key, build) -> Evaluator:
        """An :class:`Evaluator` of ``build()``, made once per ``key``."""
        ev = self._evaluators.get(key)
        if ev is None:
            ev = self._evaluators[key] = Evaluator(build())
        return ev

    def pieces(self, kind) -> ca.Function:
        """``(Q (K, 3), rho, m, theta) -> sd(x_k; theta) - m - rho (K, 1)`` [m] for an
        analytic obstacle type ``kind`` (an :class:`~hrm_opt.geometry.obstacles.Obstacle`
        subclass or instance) whose shape and pose are the parameters ``theta``
        (:meth:`~hrm_opt.geometry.obstacles.Obstacle.params`): built once per type, it
        serves every obstacle of that type."""
        cls = kind if isinstance(kind, type) else type(kind)
        key = ("pieces", cls.__name__)
        fn = self._sampled.get(key)
        if fn is None:
            Q, rho, m, K = self._Q, self._rho, self._m, self.K
            p = ca.SX.sym("p", 3)
            theta = ca.SX.sym("theta", cls.N_PARAMS)
            sd1 = ca.Function("sd", [p, theta], [cls.signed_distance_param(p, theta)])
            # the one-point expression at every sample (K, 1), the same parameters
            sd = sd1.map(K, [False, True], [False])(Q.T, theta).T
            fn = ca.Function(f"clear_{cls.kind}_{K}", [Q, rho, m, theta], [sd - m - rho])
            self._sampled[key] = fn
        return fn

    def node_pieces(self, kind) -> ca.Function:
        """``(t_prev, t_corner, t_next[, f], rho, m, theta) -> pieces (K, 1)`` [m]: the
        samples of the corner (:attr:`points`) against an analytic obstacle type
        (:meth:`pieces`), as one function of the nodes."""
        cls = kind if isinstance(kind, type) else type(kind)
        key = ("node_pieces", cls.__name__)
        fn = self._sampled.get(key)
        if fn is None:
            args = [ca.SX.sym(a, 3) for a in ("t_prev", "t_corner", "t_next")]
            if self.last:
                args.append(ca.SX.sym("f"))
            rho, m = ca.SX.sym("rho"), ca.SX.sym("m")
            theta = ca.SX.sym("theta", cls.N_PARAMS)
            val = self.pieces(cls)(self.points(*args), rho, m, theta)
            fn = ca.Function(f"node_{cls.kind}_{self.K}", [*args, rho, m, theta], [val])
            self._sampled[key] = fn
        return fn

    def row(self, kind) -> ca.Function:
        """``(t_prev, t_corner, t_next[, f], rho, m, theta) -> softmin(pieces)`` [m]: the
        corner's clearance row against an analytic obstacle type."""
        cls = kind if isinstance(kind, type) else type(kind)
        key = ("row", cls.__name__)
        fn = self._sampled.get(key)
        if fn is None:
            pieces = self.node_pieces(cls)
            args = [ca.SX.sym(f"a{i}", pieces.sparsity_in(i)) for i in range(pieces.n_in())]
            fn = ca.Function(f"row_{cls.kind}_{self.K}", args, [self.softmin(pieces(*args))])
            self._sampled[key] = fn
        return fn

    def point_row(self, n: int) -> ca.Function:
        """``(t_prev, t_corner, t_next, P (3, n), cover, active, m) -> softmin`` [m]: the
        corner's clearance row against ``n`` obstacle points (smooth form)."""
        key = ("point_row", n)
        fn = self._sampled.get(key)
        if fn is None:
            pieces = self.point_pieces(n)
            args = [ca.SX.sym(f"a{i}", pieces.sparsity_in(i)) for i in range(pieces.n_in())]
            v = ca.SX.sym("v", n)
            smin = ca.Function(f"softmin_{n}", [v], [softmin(v, self.sharpness)])
            fn = ca.Function(f"point_row_{n}", args, [smin(pieces(*args))])
            self._sampled[key] = fn
        return fn

    def row_derivatives(self, kind) -> tuple[ca.Function, ca.Function]:
        """Exact derivatives of :meth:`row` (analytic ``kind``) or :meth:`point_row`
        (``kind`` an int, the number of points) with respect to the node inputs ``z``
        (``t_prev, t_corner, t_next`` and, for :meth:`row` at the last corner, ``f``;
        ``nz`` = 9 or 10), by CasADi's AD of the one row.

        Returns ``(gradient, hessian)``: ``(row inputs) -> d row / d z (nz, 1)`` and
        ``(row inputs, lam) -> lam * d2 row / d z2`` as the ``nz (nz + 1) / 2`` entries of
        its upper triangle, row by row. Built once per corner kind and obstacle type; the
        path problem maps them over its rows, so a problem's derivatives cost one small
        Hessian per row, never a symbolic Hessian of the whole problem. (A chain-rule
        composition through the samples, ``sum_k w_k J_k' (S_k - s g_k g_k') J_k + ...``,
        was measured: 8 % fewer operations and no faster, so AD it is.)"""
        if isinstance(kind, int):
            key, row, n_z = ("row_derivatives", kind), self.point_row(kind), 3
        else:
            cls = kind if isinstance(kind, type) else type(kind)
            key, row = ("row_derivatives", cls.__name__), self.row(cls)
            n_z = 4 if self.last else 3
        fns = self._sampled.get(key)
        if fns is None:
            args = [ca.SX.sym(f"a{i}", row.sparsity_in(i)) for i in range(row.n_in())]
            z = ca.vertcat(*args[:n_z])
            nz = z.shape[0]
            v = row(*args)
            lam = ca.SX.sym("lam")
            H = ca.hessian(v, z)[0]
            tri = ca.vertcat(*[H[a, b] for a in range(nz) for b in range(a, nz)])
            name = row.name()
            fns = self._sampled[key] = (
                ca.Function(f"{name}_grad", args, [ca.densify(ca.gradient(v, z))]),
                ca.Function(f"{name}_hess", [*args, lam], [ca.densify(lam * tri)]),
            )
        return fns

    def pieces_gradient(self, kind) -> ca.Function:
        """``(Q, rho, m, theta) -> (pieces (K, 1), d piece_k / d x_k (K, 3))`` (expanded)."""
        cls = kind if isinstance(kind, type) else type(kind)
        key = ("gradient", cls.__name__)
        fn = self._sampled.get(key)
        if fn is None:
            Q, rho, m, K = self._Q, self._rho, self._m, self.K
            theta = ca.SX.sym("theta", cls.N_PARAMS)
            vals = self.pieces(cls)(Q, rho, m, theta)
            grads = ca.horzcat(*[ca.gradient(vals[i], Q[i, :].T) for i in range(K)]).T
            fn = ca.Function(
                f"clear_grad_{cls.kind}_{K}", [Q, rho, m, theta], [vals, ca.densify(grads)]
            ).expand()
            self._sampled[key] = fn
        return fn

    # ------------------------------------------------------------------ smooth strategy
    def point_pieces(self, n: int | None = None) -> ca.Function:
        """``(t_prev, t_corner, t_next, P (3, n), cover (n, 1), active (n, 1), m) ->
        (n, 1)`` pieces ``g(T, p_j) - c_j - m`` [m] (switched-off ones :data:`FAR_PIECE`).

        The smooth form covers the full corner, so the last corner's ``f`` is not an
        input (the full region contains the shorter sweep)."""
        return self._point_fns_for(n or self.max_points)[0]

    def point_pieces_jacobian(self, n: int | None = None) -> ca.Function:
        """Same inputs -> ``(pieces (n, 1), d pieces / d (t_prev, t_corner, t_next) (n, 9))``."""
        return self._point_fns_for(n or self.max_points)[1]

    def _point_fns_for(self, n: int):
        fns = self._point_fns.get(n)
        if fns is None:
            L, r, opt, w = self._smooth
            g_all = _mapped(L, r, opt, w, n, gradient=False)
            tp, tc, tn = (ca.SX.sym(s, 3) for s in ("tp", "tc", "tn"))
            P = ca.SX.sym("p", 3, n)
            cov = ca.SX.sym("cover", n)
            act = ca.SX.sym("active", n)
            m = ca.SX.sym("m")
            g = g_all(tp, tc, tn, P).T
            val = act * (g - cov - m) + (1.0 - act) * FAR_PIECE
            args = [tp, tc, tn, P, cov, act, m]
            fn = ca.Function(f"point_pieces_{n}", args, [val])
            J = ca.densify(ca.jacobian(val, ca.vertcat(tp, tc, tn)))
            jac = ca.Function(f"point_pieces_jac_{n}", args, [val, J]).expand()
            fns = self._point_fns[n] = (fn, jac)
        return fns

    def smooth_values(self, nodes3: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``g`` of world points ``(n, 3)`` for the corner ``nodes3 (3, 3)``, as numbers [m]."""
        pts = np.asarray(points, dtype=float)
        out = np.empty(len(pts))
        L, r, opt, w = self._smooth
        ev = self.evaluator(("smooth", _BLOCK), lambda: _mapped(L, r, opt, w, _BLOCK, False))
        for s in range(0, len(pts), _BLOCK):
            chunk = pts[s : s + _BLOCK]
            n = len(chunk)
            if n < _BLOCK:  # pad to the block size the function is built for
                chunk = np.vstack([chunk, np.repeat(chunk[-1:], _BLOCK - n, axis=0)])
            g = ev(nodes3[0], nodes3[1], nodes3[2], chunk.T)[0].reshape(-1)
            out[s : s + n] = g[:n]
        return out


_BLOCK = 128
_BATCH = 16  # corners per call of SceneClearance.corners' mapped functions


@dataclass(frozen=True)
class CornerValue:
    """A corner's 3DSE clearance against a scene, as numbers.

    Attributes
    ----------
    value : float
        Lower bound of the clearance between the corner's 3DSE and the nearest obstacle
        [m] (``inf`` when nothing is within reach).
    point : (3,) array or None
        Where it is attained: the boundary sample (analytic obstacles) or the obstacle
        point (meshes) [m].
    obstacle : int
        Index of that obstacle (-1 if none).
    """

    value: float
    point: np.ndarray | None
    obstacle: int


@dataclass(frozen=True)
class SurfaceBound:
    """What :func:`surface_clearance` finds.

    Attributes
    ----------
    value : float
        Lower bound of the distance from the surface to the region [m]: the smallest
        triangle bound (``>= threshold`` when every triangle was proven).
    point : (3,) array or None
        The vertex of the worst triangle with the smallest ``g`` [m].
    critical : (n, 3) array
        Vertices of the finest-level triangles not proven beyond the threshold [m].
    cover : (n,) array
        Their cover radii [m] (the largest of their unproven triangles).
    g : (n,) array
        ``g`` at the critical vertices [m].
    evaluations : int
        Number of points at which ``g`` was evaluated.
    """

    value: float
    point: np.ndarray | None
    critical: np.ndarray
    cover: np.ndarray
    g: np.ndarray
    evaluations: int


def surface_clearance(
    hierarchy, g_of, centre, reach: float, threshold: float, refine: float = 0.0, band=None
) -> SurfaceBound:
    """Lower bound of the distance from a triangle surface to a region, refined on demand.

    A triangle ``t`` has the bound ``b_t = min_v g(v) - c_t`` (``v`` its vertices,
    ``c_t`` its cover radius). It is *settled* once ``b_t >= threshold + refine c_t``;
    other triangles are split (:func:`split`) until the hierarchy's finest cover, and
    what is still open there bounds the clearance too.

    Parameters
    ----------
    hierarchy : SurfaceHierarchy
    g_of : callable
        ``g_of(points (n, 3)) -> (n,)`` lower bounds of the points' distance to the region
        (``<= 0`` inside it) [m].
    centre : (3,) array
        The region lies in the ball of radius ``reach`` around ``centre`` [m].
    reach : float
        [m].
    threshold : float
        The clearance to prove [m].
    refine : float
        Keep refining a triangle until its slack over ``threshold`` is ``refine`` times
        its cover radius (0: stop as soon as it is proven). With ``refine > 0`` the
        surface near the region ends up as fine as its distance warrants.
    band : float, optional
        Report as critical the vertices of every triangle (settled or open, at its final
        level) whose bound is below ``threshold + band`` [m].

    Returns
    -------
    SurfaceBound
        ``value >= threshold`` exactly when the whole surface is proven that far.
    """
    centre = np.asarray(centre, dtype=float)
    ball = np.linalg.norm(hierarchy.centre - centre, axis=1) - hierarchy.radius - reach
    far = ball >= threshold + max(0.0, band or 0.0)
    best = float(ball[far].min()) if np.any(far) else math.inf
    tri, cover = hierarchy.triangles[~far], hierarchy.cover[~far]
    evaluations = 0
    point, worst = None, math.inf
    crit_p, crit_c, crit_g = [], [], []
    for level in range(hierarchy.depth + 1):
        if not len(tri):
            break
        if hierarchy.points_only:  # one-point elements: evaluated once each
            g = np.repeat(np.asarray(g_of(tri[:, 0]), dtype=float)[:, None], 3, axis=1)
            evaluations += len(tri)
        else:
            g = np.asarray(g_of(tri.reshape(-1, 3)), dtype=float).reshape(-1, 3)
            evaluations += g.size
        bound = g.min(axis=1) - cover
        finest = level == hierarchy.depth
        settled = np.ones(len(tri), bool) if finest else bound >= threshold + refine * cover
        if np.any(settled):
            i = int(np.argmin(np.where(settled, bound, np.inf)))
            best = min(best, float(bound[i]))
            if bound[i] < worst:
                worst, point = float(bound[i]), tri[i, int(np.argmin(g[i]))]
            if band is not None:
                near = settled & (bound < threshold + band)
                crit_p.append(tri[near].reshape(-1, 3))
                crit_c.append(np.repeat(cover[near], 3))
                crit_g.append(g[near].reshape(-1))
        if finest or np.all(settled):
            break
        tri, cover = split(tri[~settled]), np.repeat(0.5 * cover[~settled], 4)
    if not crit_p:
        return SurfaceBound(best, point, np.zeros((0, 3)), np.zeros(0), np.zeros(0), evaluations)
    pts, cov, gg = np.concatenate(crit_p), np.concatenate(crit_c), np.concatenate(crit_g)
    # a vertex shared by several triangles: keep its largest cover
    keys, inv = np.unique(np.round(pts, 12), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    cov_max = np.zeros(len(keys))
    np.maximum.at(cov_max, inv, cov)
    g_min = np.full(len(keys), np.inf)
    np.minimum.at(g_min, inv, gg)
    return SurfaceBound(best, point, keys, cov_max, g_min, evaluations)


def region_reach(nodes3: np.ndarray, link_length: float, link_radius: float) -> float:
    """Radius of a ball around the corner node that holds the corner's 3DSE [m].

    The centreline region lies in the triangle of the corner and the two link ends
    ``a_max`` from it (``L``, or ``L / sin(alpha)`` beyond 90 deg in the ray model); the
    3DSE adds at most ``sqrt(2) d_w`` (a square prism section)."""
    u = nodes3[1] - nodes3[0]
    v = nodes3[2] - nodes3[1]
    c = float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-300)
    a_max = link_length if c >= 0.0 else link_length / max(math.sqrt(max(1.0 - c * c, 0.0)), 0.5)
    return a_max + math.sqrt(2.0) * link_radius


_CORNERS: dict = {}


def corner_clearance(link_length: float, link_radius: float, **kw) -> CornerClearance:
    """The :class:`CornerClearance` for these sizes and settings, built once per process
    (keyed by the values, so every problem with the same robot shares its functions)."""
    key = (float(link_length), float(link_radius), tuple(sorted(kw.items())))
    cc = _CORNERS.get(key)
    if cc is None:
        if len(_CORNERS) > 32:
            _CORNERS.pop(next(iter(_CORNERS)))
        cc = _CORNERS[key] = CornerClearance(link_length, link_radius, **kw)
    return cc


def slot_count(n: int) -> int:
    """Slots for ``n`` obstacles of a type: the next power of two (0 for none)."""
    return 0 if n <= 0 else 1 << (int(n) - 1).bit_length()


class SceneClearance:
    """The 3DSE corner clearance against a scene, as numbers (geometric, scan heuristic).

    The same functions the optimisers use (:class:`CornerClearance`), called on numbers:
    analytic obstacles by the sampled boundary, meshes by the smooth form over their
    refined surface.

    Parameters
    ----------
    scene : Scene
    link_length, link_radius : float
        ``L_D`` and ``d_w`` [m].
    envelope_samples, link_samples : int
    reach : float
        Broad-phase reach [m].
    """

    def __init__(
        self,
        scene,
        link_length: float,
        link_radius: float,
        envelope_samples: int = 31,
        link_samples: int = 25,
        reach: float = BROAD_PHASE_REACH,
    ):
        self.scene = scene
        self.L = float(link_length)
        self.r = float(link_radius)
        self.reach = float(reach)
        kw = {"envelope_samples": envelope_samples, "link_samples": link_samples}
        self.mid = corner_clearance(link_length, link_radius, **kw)
        self.end = corner_clearance(link_length, link_radius, last=True, **kw)
        self.calls = 0
        self._meshes = [j for j, o in enumerate(scene.obstacles) if not o.analytic]
        # analytic obstacles in slots per type (counts rounded up to a power of two, so
        # scenes of similar size share the functions); unused slots hold far obstacles
        by_type: dict = {}
        for j, o in enumerate(scene.obstacles):
            if o.analytic:
                by_type.setdefault(type(o), []).append(j)
        self._slots, self._thetas, self._analytic = [], [], []
        for cls in sorted(by_type, key=lambda c: c.kind):
            ids = by_type[cls]
            n = slot_count(len(ids))
            theta = np.tile(cls.far_params()[:, None], (1, n))
            for s, j in enumerate(ids):
                theta[:, s] = scene.obstacles[j].params()
            self._slots.append((cls, n, ids))
            self._thetas.append(theta)
            self._analytic += ids + [-1] * (n - len(ids))
        # the broad phase of :meth:`corner`'s ``cutoff``: the analytic obstacles' boxes
        ids = [j for j, o in enumerate(scene.obstacles) if o.analytic]
        self._box_ids = np.array(ids, dtype=int)
        self._box_lo = scene.aabb_lower[ids] if ids else np.zeros((0, 3))
        self._box_hi = scene.aabb_upper[ids] if ids else np.zeros((0, 3))

    @property
    def has_meshes(self) -> bool:
        """Whether the scene has obstacles given as surfaces (meshes, point clouds), whose
        corners are refined one by one (costly)."""
        return bool(self._meshes)

    def build(self) -> SceneClearance:
        """Build the numeric functions now (else on first use); returns ``self``."""
        for cc in (self.mid, self.end):
            self._fused(cc)
            cc.sample  # noqa: B018 - the broad phase's functions (``cutoff``)
            for cls, _, _ in self._slots:
                self._pieces(cc, cls)
        return self

    def corner(
        self,
        t_prev,
        t_corner,
        t_next,
        last: bool = False,
        threshold: float = 0.0,
        cutoff: float | None = None,
    ):
        """Clearance of one corner's 3DSE from the nearest obstacle (:class:`CornerValue`).

        Parameters
        ----------
        t_prev, t_corner, t_next : (3,) array_like
            The corner's nodes [m].
        last : bool
            The path's last corner, whose outgoing link is sampled too (up to the next
            node, ``f = 1``).
        threshold : float
            Meshes are refined until this clearance [m] is proven (or the finest level is
            reached).
        cutoff : float, optional
            Broad phase [m]: an analytic obstacle whose bounding box is so far from the
            samples that none of its pieces can be below ``cutoff`` is not evaluated. The
            value is then the same as without it wherever it is below ``cutoff``, and a
            lower bound of the clearance (at least ``cutoff``) otherwise. Default: every
            obstacle is evaluated.
        """
        self.calls += 1
        cc = self.end if last else self.mid
        args = [t_prev, t_corner, t_next] + ([1.0] if last else [])
        if cutoff is None:
            Q, rho, V = self._fused(cc)(*args, self.r, *self._thetas)
            V = V.reshape(cc.K, -1)
            best = CornerValue(math.inf, None, -1)
            if V.size:
                k, s = np.unravel_index(int(np.argmin(V)), V.shape)
                best = CornerValue(float(V[k, s]), Q[k], int(self._analytic[s]))
        else:
            Q, rho = cc.sample(*args)
            best = self._near(cc, Q, float(rho[0]), float(cutoff))
        if self._meshes:
            lo, hi = Q.min(axis=0), Q.max(axis=0)
            near = self.scene.nearby_aabb(lo, hi, self.r + self.reach)
            nodes3 = np.array([t_prev, t_corner, t_next], dtype=float)
            for j in near:
                obs = self.scene.obstacles[int(j)]
                if obs.analytic:
                    continue
                res = self.surface(nodes3, obs, threshold)
                value, point = res.value, res.point
                if value > 0.0 and self._inside(int(j), nodes3[1]):
                    # clear of the surface but inside the solid: the whole region is in it
                    value = float(obs.signed_distance(nodes3[1][None])[0]) - self.r
                    point = nodes3[1]
                if value < best.value:
                    best = CornerValue(value, point, int(j))
        return best

    def _near(self, cc: CornerClearance, Q: np.ndarray, rho: float, cutoff: float) -> CornerValue:
        """The analytic obstacles' part of :meth:`corner` with a broad phase.

        An obstacle's pieces are ``sd(x_k) - d_w - rho`` and ``sd(x_k)`` is at least the
        distance from the samples' box to the obstacle's box (the smooth signed
        distances never undercut the true ones), so that distance minus ``d_w + rho``
        bounds its smallest piece from below; only obstacles whose bound is below
        ``cutoff`` are evaluated, by the same piece functions as the fused call."""
        if not len(self._box_ids):
            return CornerValue(math.inf, None, -1)
        bound = self._bounds(Q[:, None], np.array([rho]))[0]
        near = bound < cutoff
        best = CornerValue(math.inf, None, -1)
        if not np.all(near):  # the skipped ones: their bound (at least ``cutoff``)
            i = int(np.argmin(np.where(near, np.inf, bound)))
            box = np.clip(Q, self._box_lo[i], self._box_hi[i])
            k = int(np.argmin(np.sum((Q - box) ** 2, axis=1)))
            best = CornerValue(float(bound[i]), Q[k], int(self._box_ids[i]))
        obstacles = self.scene.obstacles
        for i in np.flatnonzero(near):
            j = int(self._box_ids[i])
            obs = obstacles[j]
            V = self._pieces(cc, type(obs))(Q, rho, self.r, obs.params())[0]
            k = int(np.argmin(V))
            if V[k] < best.value:
                best = CornerValue(float(V[k]), Q[k], j)
        return best

    def corners(self, t_prev, t_corner, t_next, cutoff: float) -> np.ndarray:
        """Clearances of many (not last) corners at once, with :meth:`corner`'s broad
        phase: the same values wherever they are below ``cutoff``, lower bounds of at least
        ``cutoff`` elsewhere [m].

        Parameters
        ----------
        t_prev, t_corner, t_next : (N, 3) array_like
            The corners' nodes [m].
        cutoff : float
            [m].

        Returns
        -------
        (N,) array
            [m]. The analytic obstacles are evaluated in blocks of :data:`_BATCH`
            corners by the mapped sample and piece functions; meshes (if any) corner by
            corner by :meth:`corner`, refined until ``cutoff`` is proven.
        """
        T = [np.asarray(t, dtype=float).reshape(-1, 3) for t in (t_prev, t_corner, t_next)]
        n = len(T[0])
        self.calls += n
        out = np.full(n, math.inf)
        cc = self.mid
        if len(self._box_ids):
            for s in range(0, n, _BATCH):
                out[s : s + _BATCH] = self._batch(cc, [t[s : s + _BATCH] for t in T], cutoff)
        if self._meshes:
            self.calls -= n
            for i in range(n):
                v = self.corner(T[0][i], T[1][i], T[2][i], threshold=cutoff, cutoff=cutoff)
                out[i] = min(out[i], v.value)
        return out

    def _batch(self, cc: CornerClearance, T, cutoff: float) -> np.ndarray:
        """:meth:`corners` of up to :data:`_BATCH` corners against the analytic obstacles."""
        n, B, K = len(T[0]), _BATCH, cc.K
        args = [np.vstack([t, np.repeat(t[-1:], B - n, axis=0)]).T for t in T]  # (3, B)
        sample = cc.evaluator(("sample_map", B), lambda: cc.sample.function.map(B))
        Q, rho_b = sample(*args)
        bound = self._bounds(Q.reshape(K, B, 3)[:, :n], rho_b.reshape(-1)[:n])
        near = bound < cutoff
        out = np.where(near, np.inf, bound).min(axis=1)
        obstacles = self.scene.obstacles
        by_type: dict = {}
        for i in np.flatnonzero(near.any(axis=0)):
            j = int(self._box_ids[i])
            by_type.setdefault(type(obstacles[j]), []).append(j)
        for cls, ids in by_type.items():
            slots = slot_count(len(ids))
            theta = np.tile(cls.far_params()[:, None], (1, slots))
            for k, j in enumerate(ids):
                theta[:, k] = obstacles[j].params()
            V = self._pieces_map(cc, cls, slots)(Q, rho_b, self.r, theta)[0]
            V = V.reshape(K, B, slots)[:, :n]
            out = np.minimum(out, V.min(axis=(0, 2)))
        return out

    def _pieces_map(self, cc: CornerClearance, cls, slots: int) -> Evaluator:
        """:meth:`CornerClearance.pieces` of ``slots`` obstacles of a type at each of
        :data:`_BATCH` corners: ``(Q (K, 3 B), rho (1, B), m, theta (P, slots)) ->
        (K, B slots)``."""

        def build():
            per_slot = cc.pieces(cls).map(slots, [True, True, True, False], [False])
            return per_slot.map(_BATCH, [False, False, True, True], [False])

        return cc.evaluator(("pieces_map", cls.__name__, slots, _BATCH), build)

    def _bounds(self, Q: np.ndarray, rho: np.ndarray) -> np.ndarray:
        """Lower bounds ``(n, obstacles)`` [m] of the smallest piece of each analytic
        obstacle at each of ``n`` corners (samples ``Q (K, n, 3)``, covers ``rho (n,)``):
        the distance from the samples' box to the obstacle's box, minus ``d_w + rho``
        (the smooth signed distances never undercut the true ones)."""
        lo, hi = Q.min(axis=0), Q.max(axis=0)  # (n, 3)
        gap = np.maximum(
            np.maximum(self._box_lo[None] - hi[:, None], lo[:, None] - self._box_hi[None]), 0.0
        )
        return np.sqrt(np.sum(gap * gap, axis=2)) - self.r - rho[:, None]

    def _pieces(self, cc: CornerClearance, cls) -> Evaluator:
        """:meth:`CornerClearance.pieces` of an obstacle type, as numbers."""
        return cc.evaluator(("pieces", cls.__name__), lambda: cc.pieces(cls))

    def _fused(self, cc: CornerClearance) -> Evaluator:
        """``(nodes[, f], m, theta_1 .. theta_T) -> [Q, rho, pieces (K, slots)]``: the
        samples, their cover and the pieces of up to ``slots`` obstacles of each analytic
        type present, in one call (:meth:`CornerClearance.pieces`; built once per robot and
        slot counts, whatever the obstacles)."""
        key = ("scene", tuple((cls.__name__, n) for cls, n, _ in self._slots))

        def build():
            args = [ca.SX.sym(n, 3) for n in ("tp", "tc", "tn")]
            if cc.last:
                args.append(ca.SX.sym("f"))
            m = ca.SX.sym("m")
            Q = cc.points(*args)
            rho = cc.cover_expression(Q)
            thetas, cols = [], []
            for cls, n, _ in self._slots:
                th = ca.SX.sym(f"theta_{cls.kind}", cls.N_PARAMS, n)
                thetas.append(th)
                piece = cc.pieces(cls)
                cols += [piece(Q, rho, m, th[:, s]) for s in range(n)]
            V = ca.horzcat(*cols) if cols else ca.SX(cc.K, 0)
            return ca.Function("scene_pieces", [*args, m, *thetas], [Q, rho, V])

        return cc.evaluator(key, build)

    def _inside(self, j: int, point: np.ndarray) -> bool:
        """Whether a point lies inside mesh ``j``'s solid (a surface bound alone does not
        see a region buried in a closed mesh; the region is connected, so one of its
        points decides)."""
        lo, hi = self.scene.aabb_lower[j], self.scene.aabb_upper[j]
        if np.any(point < lo) or np.any(point > hi):
            return False
        return bool(self.scene.obstacles[j].signed_distance(point[None])[0] < 0.0)

    def surface(self, nodes3: np.ndarray, obstacle, threshold: float) -> SurfaceBound:
        """Smooth-form clearance of a mesh's refined surface from the corner ``nodes3``."""
        cc = self.mid
        return surface_clearance(
            obstacle.surface,
            lambda p: cc.smooth_values(nodes3, p),
            nodes3[1],
            region_reach(nodes3, self.L, self.r),
            threshold,
        )

    def path(self, nodes, heading=None, threshold: float = 0.0) -> CornerValue:
        """The smallest corner clearance along a node path (with the straight arm behind
        ``T_0`` along ``heading`` as the first corner's incoming link)."""
        P = np.asarray(nodes, dtype=float)
        if heading is not None:
            h = np.asarray(heading, dtype=float)
            P = np.vstack([P[0] - self.L * h / np.linalg.norm(h), P])
        best = CornerValue(math.inf, None, -1)
        for i in range(1, len(P) - 1):
            c = self.corner(P[i - 1], P[i], P[i + 1], last=i == len(P) - 2, threshold=threshold)
            if c.value < best.value:
                best = c
        return best


class CornerRow(Constraint):
    """The registered form of the 3DSE corner clearance row against one analytic
    obstacle: ``softmin_k (sd(x_k) - m - rho) >= 0`` [m], inputs the corner's nodes (and
    ``f`` at the last corner), ``rho`` and ``m`` (for the finite-difference registry)."""

    name = "clearance"
    units = "m"

    def __init__(self, corner: CornerClearance, obstacle):
        self.corner = corner
        self.obstacle = obstacle
        self.inputs = (
            Arg("t_prev", (3, 1)),
            Arg("t_corner", (3, 1)),
            Arg("t_next", (3, 1)),
            *((Arg("f", (1, 1), "-"),) if corner.last else ()),
            Arg("rho", (1, 1)),
            Arg("m", (1, 1)),
            Arg("theta", (type(obstacle).N_PARAMS, 1)),
        )

    def expression(self, *s):
        return self.corner.row(self.obstacle)(*s)

    def example(self, rng):
        L = self.corner.L
        a = math.radians(rng.uniform(15.0, 60.0))
        tp = np.array([-L, 0.0, 0.0])
        tn = L * np.array([math.cos(a), math.sin(a), 0.0])
        out = [tp, np.zeros(3), tn] + ([np.array([0.7])] if self.corner.last else [])
        return out + [np.array([1e-3]), np.array([self.corner.r + 0.003]), self.obstacle.params()]


class CornerPointRow(Constraint):
    """The registered form of the smooth-form strategy's pieces for ``n`` obstacle points:
    ``g(T, p_j) - c_j - m`` [m] (switched-off points :data:`FAR_PIECE`), inputs the corner's
    nodes, the points ``(3, n)``, covers, activities and ``m`` (for the registry)."""

    name = "clearance_points"
    units = "m"

    def __init__(self, corner: CornerClearance, n: int = 4):
        self.corner = corner
        self.n = int(n)
        self.inputs = (
            Arg("t_prev", (3, 1)),
            Arg("t_corner", (3, 1)),
            Arg("t_next", (3, 1)),
            Arg("p", (3, self.n)),
            Arg("cover", (self.n, 1)),
            Arg("active", (self.n, 1), "-"),
            Arg("m", (1, 1)),
        )

    def expression(self, *s):
        return self.corner.point_pieces(self.n)(*s)

    def example(self, rng):
        L, r = self.corner.L, self.corner.r
        a = math.radians(rng.uniform(15.0, 60.0))
        tp, tn = np.array([-L, 0.0, 0.0]), L * np.array([math.cos(a), math.sin(a), 0.0])
        p = np.column_stack(
            [np.array([0.2 * L, -2.0 * r - 0.02 * k, 0.1 * r]) for k in range(self.n)]
        )
        act = np.ones(self.n)
        act[-1] = 0.0
        return [tp, np.zeros(3), tn, p, np.full(self.n, 1e-3), act, np.array([0.003])]
