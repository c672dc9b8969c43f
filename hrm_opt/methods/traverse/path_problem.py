"""The path optimisation problem, stated once for the NLP and the SQP.

Decision variables are the free path nodes ``T_{p+1} .. T_k`` (the first ``p`` nodes lie
on the base's line of travel, ``T_i = T_0 + i L_D h``, because only the last ``N`` links
may leave it) and the fraction ``f`` of the last link at which the tip stops. The rows
are the constraint layer's objects (:mod:`hrm_opt.constraints`), each defined once in
CasADi and called here on the decision variables; the NLP hands them to IPOPT, the SQP
linearises the very same functions:

* **link length** (:class:`~hrm_opt.constraints.path_rows.LinkLength`) for every link;
* **bend** (:class:`~hrm_opt.constraints.path_rows.Bend`) at every node, including the
  first free one (against the heading);
* **3DSE clearance** (:mod:`hrm_opt.constraints.corner_clearance`) - one row for every
  corner and every *nearby* obstacle: for analytic shapes the soft minimum of the
  sampled-boundary pieces ``sd_j(x_k) - d_w - m - rho``; for meshes the soft minimum of
  the smooth-form pieces ``g(T, p_j) - c_j - m`` at the surface's critical points
  ``p_j`` (cover radius ``c_j``), which are parameters refreshed between outer
  iterations; ``m`` is the margin;
* **goal** (:class:`~hrm_opt.constraints.path_rows.GoalReach`).

Objective: ``w_length L f`` (the path length is ``(k - 1 + f) L``) plus
``w_smooth sum |delta_{i+1} - delta_i|^2`` (change of deflection,
``delta_i = (T_{i+1} - 2 T_i + T_{i-1}) / L``) plus ``w_bend sum |delta_i|^2`` plus
``w_deviation sum |T_i - R_i|^2 / L^2`` (deviation from the reference nodes ``R_i``).

"Nearby" obstacles are chosen per corner with coal's broad phase (the AABB of the
corner's samples grown by ``near_distance``); rows of far pairs stay in the functions
but are switched off through their bounds, so nothing is rebuilt between outer
iterations. All CasADi functions are built once per problem and node count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hrm_opt.constants import BROAD_PHASE_REACH, CLEARANCE_MARGIN
from hrm_opt.constraints.corner_clearance import corner_clearance, softmin, surface_clearance
from hrm_opt.constraints.path_rows import Bend, GoalReach, LinkLength
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.tracking import NodePath
from hrm_opt.methods.base import PathPlan
from hrm_opt.result import Status

__all__ = [
    "PathOptOptions",
    "PathOptProblem",
    "RowGroup",
    "plan_from_solution",
    "solve_path_problem",
    "cached_solver",
]


@dataclass(frozen=True)
class PathOptOptions:
    """Weights and settings of the path optimisation problem.

    Attributes
    ----------
    margin : float
        Clearance ``m`` required between every 3DSE and every obstacle [m]. Default 0.003.
    w_length : float
        Weight of the path length [1/m]. Default 1.
    w_smooth : float
        Weight of the change of deflection (dimensionless). Default 0.05.
    w_bend : float
        Weight of the deflection itself. Default 0.01.
    w_deviation : float
        Weight of the deviation from the initial nodes. Default 0 (off).
    goal_tolerance : float or None
        Tip tolerance at the goal [m]; default half the task's tolerance.
    envelope_samples : int
        Samples of each corner's envelope curve. Default 31.
    link_samples : int
        Samples along each straight link. Default 25.
    near_distance : float
        Broad-phase reach: obstacles within this of a corner's samples get rows [m].
        Default 0.12.
    outer_iterations : int
        Refreshes of the nearby sets and mesh linearisations. Default 4.
    max_iterations : int
        Iteration cap of the inner solver (IPOPT iterations / SQP steps). Default 200.
    softmin_sharpness : float
        ``s`` of the soft minimum over a corner's samples [1/m]; the soft minimum is below
        the true minimum by at most ``log(samples) / s`` (1.2 mm at the defaults), so the
        row stays conservative. Default 3000.
    time_limit : float
        Wall-clock limit of the inner solver per solve [s]; reaching it ends the solve
        with status ``failed``, never a hang. Default 30.
    mesh_points : int
        Surface points per corner in its clearance row against the meshes (the most
        critical ones of any mesh, chosen at every refresh). Default 16.
    mesh_band : float
        Surface points whose smooth-form clearance exceeds the margin by more than this
        at a refresh get no row until the next refresh [m]. Default 0.02.
    """

    margin: float = CLEARANCE_MARGIN
    w_length: float = 1.0
    w_smooth: float = 0.05
    w_bend: float = 0.01
    w_deviation: float = 0.0
    goal_tolerance: float | None = None
    envelope_samples: int = 31
    link_samples: int = 25
    near_distance: float = BROAD_PHASE_REACH
    outer_iterations: int = 4
    max_iterations: int = 200
    softmin_sharpness: float = 3000.0
    time_limit: float = 30.0
    mesh_points: int = 16
    mesh_band: float = 0.02

    def path_options(self) -> PathOptOptions:
        """Only the fields of :class:`PathOptOptions` (what shapes the problem's functions;
        a method's options subclass adds its solver's)."""
        return PathOptOptions(**{f: getattr(self, f) for f in PathOptOptions.__dataclass_fields__})

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise BadInputError(f"must be >= 0, got {self.margin}", field="margin")
        if self.envelope_samples < 3 or self.link_samples < 2:
            raise BadInputError(
                "envelope_samples >= 3 and link_samples >= 2 are needed", field="envelope_samples"
            )


@dataclass
class RowGroup:
    """A block of constraint rows with one meaning.

    Attributes
    ----------
    name : str
        ``link``, ``bend``, ``goal`` or ``clearance``.
    start, stop : int
        Row range in the stacked constraint vector.
    equality : bool
        ``g = 0`` (else ``g >= 0``).
    labels : list of str
        One human-readable label per row (``"corner 3 vs post_a0"``).
    corner : int
        Corner (clearance rows) or -1.
    obstacle : int
        Obstacle index (clearance rows) or -1.
    """

    name: str
    start: int
    stop: int
    equality: bool
    labels: list
    corner: int = -1
    obstacle: int = -1


class PathOptProblem:
    """The CasADi statement of the path optimisation for one problem and node count.

    Parameters
    ----------
    problem : Problem
    initial : NodePath
        Warm start; fixes ``k`` and the straight prefix.
    options : PathOptOptions, optional
    """

    def __init__(self, problem, initial: NodePath, options: PathOptOptions | None = None):
        t_build = time.perf_counter()
        self.problem = problem
        self.options = opts = options or PathOptOptions()
        robot = problem.robot
        self.L = L = float(robot.link_length)
        self.d_w = float(robot.link_radius)
        self.k = k = initial.k
        self.n_arm = robot.n_joints
        self.prefix = max(0, k - self.n_arm)
        self.heading = np.asarray(problem.heading, dtype=float)
        self.start = np.asarray(initial.nodes[0], dtype=float)
        self.goal = np.asarray(problem.task.goal, dtype=float)
        self.cos_max = float(np.cos(robot.max_bend.min()))
        self.goal_tol = (
            opts.goal_tolerance
            if opts.goal_tolerance is not None
            else 0.5 * float(problem.task.goal_tolerance)
        )
        self.scene = problem.scene
        self.n_free = k - self.prefix
        n_x = 3 * self.n_free + 1
        X = ca.MX.sym("x", n_x)
        self.X = X

        # fixed nodes: the virtual one behind T_0, T_0 .. T_prefix on the base line
        fixed = [self.start - L * self.heading] + [
            self.start + i * L * self.heading for i in range(self.prefix + 1)
        ]
        self.fixed_nodes = np.array(fixed)
        free = [X[3 * i : 3 * i + 3] for i in range(self.n_free)]
        nodes = [ca.MX(ca.DM(p)) for p in fixed] + free  # index 0 is the virtual node
        f = X[-1]
        n_corners = k  # corners at T_0 .. T_{k-1}
        self.n_corners = n_corners
        self.mesh_ids = [j for j, o in enumerate(self.scene.obstacles) if not o.analytic]
        margin = opts.margin + self.d_w
        self._margin_total = margin

        # --- the constraint layer's objects, built once per robot and settings ----------
        kw = {
            "envelope_samples": opts.envelope_samples,
            "link_samples": opts.link_samples,
            "sharpness": opts.softmin_sharpness,
            "max_points": opts.mesh_points,
        }
        self.corner_mid = corner_clearance(L, self.d_w, **kw)
        self.corner_last = corner_clearance(L, self.d_w, last=True, **kw)
        self.samples_per_corner = [
            (self.corner_last if c == n_corners - 1 else self.corner_mid).K
            for c in range(n_corners)
        ]
        Kp = opts.mesh_points
        sharp = opts.softmin_sharpness
        v = ca.SX.sym("v", Kp)
        self._mesh_softmin = ca.Function(f"softmin_{Kp}", [v], [softmin(v, sharp)])
        link_row = LinkLength(L).function
        bend_row = Bend(L, self.cos_max).function
        goal_row = GoalReach(L, self.goal_tol).function

        # parameters: reference nodes (deviation), rho per corner, mesh surface points
        # each corner has Kp surface-point slots shared by all meshes (the most critical
        # points of any of them; _point_source says which mesh a slot's point is on)
        self._point_offsets = {}
        self._point_source = {}
        n_point = 0
        if self.mesh_ids:
            for c in range(self.prefix, n_corners):
                self._point_offsets[c] = n_point
                self._point_source[c] = np.full(Kp, -1)
                n_point += 5 * Kp  # points (3 Kp, column-major), covers, activity
        n_ref = 3 * self.n_free
        self.n_p = n_ref + n_corners + max(1, n_point)
        P = ca.MX.sym("p", self.n_p)
        self.P = P
        self._ref_slice = slice(0, n_ref)
        self._rho_slice = slice(n_ref, n_ref + n_corners)
        self._point_slice = slice(n_ref + n_corners, self.n_p)
        ref = P[self._ref_slice]
        rho = P[self._rho_slice]
        point_par = P[self._point_slice]

        corner_pts = []
        for c in range(n_corners):
            args = [nodes[c], nodes[c + 1], nodes[c + 2]]
            if c == n_corners - 1:
                corner_pts.append(self.corner_last.points(*args, f))
            else:
                corner_pts.append(self.corner_mid.points(*args))
        all_pts = ca.vertcat(*corner_pts)
        self.points_fn = ca.Function("points", [X], [all_pts])
        self._corner_offsets = np.cumsum([0] + self.samples_per_corner)

        rows, groups = [], []

        def add(name, exprs, equality, labels, corner=-1, obstacle=-1):
            start = sum(int(r.shape[0]) for r in rows)
            v = ca.vertcat(*exprs)
            rows.append(v)
            groups.append(
                RowGroup(name, start, start + int(v.shape[0]), equality, labels, corner, obstacle)
            )

        # link lengths (free links: from node prefix to k)
        link_exprs, link_labels = [], []
        for i in range(self.prefix + 1, k + 1):
            link_exprs.append(link_row(nodes[i], nodes[i + 1]))
            link_labels.append(f"link {i} length")
        add("link", link_exprs, True, link_labels)
        # bends at T_prefix .. T_{k-1} (node index +1 for the virtual node)
        bend_exprs, bend_labels = [], []
        for c in range(self.prefix, k):
            bend_exprs.append(bend_row(nodes[c], nodes[c + 1], nodes[c + 2]))
            bend_labels.append(f"bend at T_{c}")
        add("bend", bend_exprs, False, bend_labels)
        # goal
        add("goal", [goal_row(nodes[k], nodes[k + 1], f, ca.DM(self.goal))], False, ["goal reach"])
        # clearance: one row per (corner, obstacle) = soft minimum of its sample pieces
        pieces, self.piece_group = [], []
        for c in range(self.prefix, n_corners):  # corners before have no free node
            cc = self.corner_last if c == n_corners - 1 else self.corner_mid
            Qc = corner_pts[c]
            for j, obs in enumerate(self.scene.obstacles):
                if not obs.analytic:
                    continue
                vec = cc.pieces(obs)(Qc, rho[c], ca.DM(margin))
                add("clearance", [cc.softmin(vec)], False, [f"3DSE at T_{c} vs {obs.name}"], c, j)
                pieces.append(vec)
                self.piece_group += [len(groups) - 1] * int(vec.shape[0])
            if self.mesh_ids:  # the smooth form at the surfaces' critical points
                off = self._point_offsets[c]
                blk = point_par[off : off + 5 * Kp]
                pts = ca.reshape(blk[: 3 * Kp], 3, Kp)
                cov, act = blk[3 * Kp : 4 * Kp], blk[4 * Kp :]
                tri = [nodes[c], nodes[c + 1], nodes[c + 2]]
                vec = cc.point_pieces(Kp)(*tri, pts, cov, act, ca.DM(opts.margin))
                names = ", ".join(self.scene.obstacles[j].name for j in self.mesh_ids)
                add("clearance", [self._mesh_softmin(vec)], False,
                    [f"3DSE at T_{c} vs the surface of {names}"], c, -1)  # fmt: skip
                pieces.append(vec)
                self.piece_group += [len(groups) - 1] * int(vec.shape[0])
        self.piece_group = np.array(self.piece_group, dtype=int)
        pieces_expr = ca.vertcat(*pieces) if pieces else ca.MX.zeros(0, 1)
        self.n_pieces = int(pieces_expr.shape[0])
        # a piece bound that implies the soft-minimum row: min >= c + log(K)/s
        self.piece_bias = np.array(
            [math.log(self._row_size(groups[gi])) / sharp for gi in self.piece_group]
        )
        self.groups = groups
        g = ca.vertcat(*rows)
        self.n_g = int(g.shape[0])

        # objective
        free_nodes = nodes[self.prefix + 1 :]  # T_prefix .. T_k, fixed first
        obj = opts.w_length * L * f
        deltas = []
        for c in range(self.prefix, k):
            deltas.append((nodes[c + 2] - 2 * nodes[c + 1] + nodes[c]) / L)
        obj += opts.w_bend * sum(ca.dot(dd, dd) for dd in deltas)
        obj += opts.w_smooth * sum(
            ca.dot(d2 - d1, d2 - d1) for d1, d2 in zip(deltas[:-1], deltas[1:], strict=True)
        )
        if opts.w_deviation > 0:
            for i in range(self.n_free):
                dv = free_nodes[i + 1] - ref[3 * i : 3 * i + 3]
                obj += opts.w_deviation * ca.dot(dv, dv) / L**2
        self.f_expr, self.g_expr = obj, g
        self.f_fn = ca.Function("f", [X, P], [obj])
        self.grad_f_fn = ca.Function("grad_f", [X, P], [ca.gradient(obj, X)])
        self.hess_f_fn = ca.Function("hess_f", [X, P], [ca.hessian(obj, X)[0]])
        self.g_fn = ca.Function("g", [X, P], [g])
        self.jac_g_fn = ca.Function("jac_g", [X, P], [ca.jacobian(g, X)])
        base_idx = [
            i for grp in groups if grp.name != "clearance" for i in range(grp.start, grp.stop)
        ]
        self.base_rows = np.array(base_idx, dtype=int)
        base_expr = g[base_idx]
        lam_b = ca.MX.sym("lam_b", len(base_idx))
        self.base_fn = ca.Function("base", [X, P], [base_expr])
        self.jac_base_fn = ca.Function("jac_base", [X, P], [ca.jacobian(base_expr, X)])
        # Hessian of f - lam_b' base (the link-length rows carry the curvature that matters)
        self.hess_lag_base_fn = ca.Function(
            "hess_lag_base", [X, P, lam_b], [ca.hessian(obj - ca.dot(lam_b, base_expr), X)[0]]
        )
        self.pieces_fn = ca.Function("pieces", [X, P], [pieces_expr])
        self.jac_pieces_fn = ca.Function("jac_pieces", [X, P], [ca.jacobian(pieces_expr, X)])
        self.lbx = np.full(n_x, -np.inf)
        self.ubx = np.full(n_x, np.inf)
        self.lbx[-1], self.ubx[-1] = 0.02, 1.0
        self.build_time_s = time.perf_counter() - t_build

    # ------------------------------------------------------------------ variables
    def x_from_path(self, path: NodePath) -> np.ndarray:
        """Decision vector from a node path with the same ``k``."""
        x = np.concatenate([path.nodes[self.prefix + 1 :].reshape(-1), [path.goal_fraction]])
        return x

    def path_from_x(self, x) -> NodePath:
        """Node path ``T_0 .. T_k`` from a decision vector."""
        x = np.asarray(x, dtype=float).reshape(-1)
        free = x[:-1].reshape(-1, 3)
        nodes = np.vstack([self.fixed_nodes[1:], free])
        return NodePath(nodes, self.L, float(np.clip(x[-1], 1e-6, 1.0)))

    # ------------------------------------------------------------------ parameters
    def _row_size(self, grp) -> int:
        """Number of pieces of a clearance row (its soft minimum's bias is log of it)."""
        if grp.obstacle >= 0:
            return self.samples_per_corner[grp.corner]
        return self.options.mesh_points  # the surface-point row

    def _corner(self, c: int):
        return self.corner_last if c == self.n_corners - 1 else self.corner_mid

    def parameters(self, x, reference: NodePath | None = None) -> np.ndarray:
        """Parameter vector at iterate ``x``: reference, sample cover ``rho``, and the
        critical surface points of every (mesh, corner) pair with their cover radii."""
        p = np.zeros(self.n_p)
        ref = reference.nodes[self.prefix + 1 :] if reference is not None else x[:-1].reshape(-1, 3)
        p[self._ref_slice] = np.asarray(ref).reshape(-1)
        pts = np.asarray(self.points_fn(x))
        rho = np.zeros(self.n_corners)
        for c in range(self.n_corners):
            q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
            rho[c] = self._corner(c).cover(q)
        p[self._rho_slice] = rho
        if self.mesh_ids:
            self._mesh_points(x, p)
        return p

    def _mesh_points(self, x, p) -> None:
        """Fill the surface-point parameters: for each corner, the meshes' surfaces are
        refined until every triangle's slack over the margin is at least its cover
        radius (:func:`~hrm_opt.constraints.corner_clearance.surface_clearance`); the
        vertices of triangles within ``mesh_band`` of the margin are the candidates,
        and the ``mesh_points`` most critical of them fill the slots, switched on."""
        from hrm_opt.constraints.corner_clearance import region_reach

        opts = self.options
        Kp = opts.mesh_points
        base = self._point_slice.start
        for c in range(self.prefix, self.n_corners):
            vals, _ = self._corner_inputs(x, c)
            nodes3 = np.array(vals[:3], dtype=float)
            cc = self.corner_mid
            reach = region_reach(nodes3, self.L, self.d_w)
            found = []
            for j in self.mesh_ids:
                res = surface_clearance(
                    self.scene.obstacles[j].surface,
                    lambda q, n=nodes3, cc=cc: cc.smooth_values(n, q),
                    nodes3[1], reach, opts.margin, refine=1.0, band=opts.mesh_band,
                )  # fmt: skip
                found += [
                    (g - cv, pt, cv, j)
                    for g, pt, cv in zip(res.g, res.critical, res.cover, strict=True)
                ]
            found.sort(key=lambda e: e[0])
            found = found[:Kp]
            block = np.zeros(5 * Kp)
            pts = np.repeat(nodes3[1][None], Kp, axis=0)  # placeholders, switched off
            source = np.full(Kp, -1)
            for s, (_, pt, cv, j) in enumerate(found):
                pts[s], block[3 * Kp + s], block[4 * Kp + s], source[s] = pt, cv, 1.0, j
            block[: 3 * Kp] = pts.T.reshape(-1, order="F")
            off = base + self._point_offsets[c]
            p[off : off + 5 * Kp] = block
            self._point_source[c] = source

    def _corner_inputs(self, x, c):
        """Numeric inputs of corner ``c`` and the X columns they occupy (-1 = fixed)."""
        n_fixed = len(self.fixed_nodes)  # virtual node, T_0 .. T_prefix
        vals, cols = [], []
        for idx in (c, c + 1, c + 2):
            if idx < n_fixed:
                vals.append(self.fixed_nodes[idx])
                cols += [-1, -1, -1]
            else:
                i = idx - n_fixed
                vals.append(x[3 * i : 3 * i + 3])
                cols += [3 * i, 3 * i + 1, 3 * i + 2]
        if c == self.n_corners - 1:
            vals.append(np.array([x[-1]]))
            cols.append(len(x) - 1)
        return vals, np.array(cols)

    def active_pieces(self, x, p, active, band: float = np.inf, jacobian: bool = True):
        """Clearance pieces of the active (corner, obstacle) pairs, evaluated pair by pair.

        The same pieces as :attr:`pieces_fn` (tested equal), but only for the pairs in
        force, so the cost follows the nearby obstacles and not the whole scene.

        Returns
        -------
        values : (M,) array
            ``sd_j(x_k) - d_w - m - rho`` [m] of the pieces below ``band``.
        jac : (M, n) scipy.sparse.csr_matrix or None
        group : (M,) int array
            Row group of each piece.
        bias : (M,) array
            The soft-minimum bias of each piece's row.
        index : (M,) int array
            Position of each piece in the full :attr:`pieces_fn` vector.
        """
        import scipy.sparse as sp

        x = np.asarray(x, dtype=float)
        rho = p[self._rho_slice]
        point_par = p[self._point_slice]
        Kp = self.options.mesh_points
        m_total, m_mesh = self._margin_total, self.options.margin
        values, rows, cols, data, groups, bias, index = [], [], [], [], [], [], []
        cache = {}
        if not hasattr(self, "_piece_start"):
            self._piece_start = {
                gi: int(np.flatnonzero(self.piece_group == gi)[0])
                for gi in np.unique(self.piece_group)
            }
        m = 0
        for gi, grp in enumerate(self.groups):
            if grp.name != "clearance" or not active[grp.start]:
                continue
            c, j = grp.corner, grp.obstacle
            cc = self._corner(c)
            if c not in cache:
                vals, xcols = self._corner_inputs(x, c)
                ev = cc.evaluator("points_jacobian", lambda cc=cc: cc.points_jacobian)
                Q, dQ = ev(*vals)
                cache[c] = (vals, Q, dQ, xcols)
            vals, Q, dQ, xcols = cache[c]
            if j >= 0:
                obs = self.scene.obstacles[j]
                K = len(Q)
                ev = cc.evaluator(
                    ("gradient", obs.content_key), lambda o=obs, cc=cc: cc.pieces_gradient(o)
                )
                v, G = ev(Q, rho[c], m_total)
                # d v_k / d inputs = G_k . d Q_k / d inputs; vec(Q) is column-major
                keep = np.flatnonzero(v < band)
                J = None
                if jacobian and len(keep):
                    dQk = np.stack([dQ[keep + K * a] for a in range(3)], axis=1)  # (M, 3, ni)
                    J = np.einsum("ma,mai->mi", G[keep], dQk)
            else:
                K = Kp
                off = self._point_offsets[c]
                blk = point_par[off : off + 5 * Kp]
                P_pts = blk[: 3 * Kp].reshape(3, Kp, order="F")
                ev = cc.evaluator(("point_jac", Kp), lambda cc=cc: cc.point_pieces_jacobian(Kp))
                v, Jn = ev(*vals[:3], P_pts, blk[3 * Kp : 4 * Kp], blk[4 * Kp :], m_mesh)
                keep = np.flatnonzero(v < band)
                J = None
                if jacobian and len(keep):  # the smooth form covers the full corner: no f
                    J = np.zeros((len(keep), len(xcols)))
                    J[:, :9] = Jn.reshape(Kp, 9)[keep]
            if not len(keep):
                continue
            values.append(v[keep])
            index.append(self._piece_start[gi] + keep)
            groups.append(np.full(len(keep), gi))
            bias.append(np.full(len(keep), math.log(K) / self.options.softmin_sharpness))
            if jacobian:
                free = xcols >= 0
                r, ci = np.nonzero(J[:, free])
                rows.append(r + m)
                cols.append(xcols[free][ci])
                data.append(J[:, free][r, ci])
            m += len(keep)
        if not values:
            empty = np.zeros(0)
            jac = sp.csr_matrix((0, len(x))) if jacobian else None
            none = np.zeros(0, dtype=int)
            return empty, jac, none, empty, none
        values = np.concatenate(values)
        jac = None
        if jacobian:
            jac = sp.csr_matrix(
                (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                shape=(m, len(x)),
            )
        return values, jac, np.concatenate(groups), np.concatenate(bias), np.concatenate(index)

    def active_rows(self, x) -> np.ndarray:
        """Boolean mask of the constraint rows in force at iterate ``x`` (broad phase)."""
        mask = np.ones(self.n_g, dtype=bool)
        pts = np.asarray(self.points_fn(x))
        near = {}
        reach = self.options.near_distance + self.d_w
        for c in range(self.n_corners):
            q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
            near[c] = set(self.scene.nearby(q.min(axis=0), q.max(axis=0), reach).tolist())
        for grp in self.groups:
            if grp.name != "clearance":
                continue
            if grp.obstacle < 0:  # the surface-point row: on when a mesh is near
                if not any(j in near[grp.corner] for j in self.mesh_ids):
                    mask[grp.start : grp.stop] = False
            elif grp.obstacle not in near[grp.corner]:
                mask[grp.start : grp.stop] = False
        return mask

    def bounds(self, active) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` with inactive rows free."""
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        for grp in self.groups:
            if not grp.equality:
                ubg[grp.start : grp.stop] = np.inf
        lbg[~active] = -np.inf
        ubg[~active] = np.inf
        return lbg, ubg

    # ------------------------------------------------------------------ diagnostics
    def violations(self, x, p, active=None) -> np.ndarray:
        """Constraint violation per row (0 when satisfied), in the rows' own units."""
        g = np.asarray(self.g_fn(x, p)).reshape(-1)
        lbg, ubg = self.bounds(np.ones(self.n_g, bool) if active is None else active)
        return np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0)

    def binding(self, x, p, active=None) -> str:
        """Label of the binding constraint.

        The most violated 3DSE clearance row if any is violated (which corner, which
        obstacle), else the most violated other row, else the tightest inequality.
        """
        v = self.violations(x, p, active)
        g = np.asarray(self.g_fn(x, p)).reshape(-1)
        clear = np.zeros(self.n_g, bool)
        ineq = np.zeros(self.n_g, bool)
        for grp in self.groups:
            if grp.name == "clearance":
                clear[grp.start : grp.stop] = True
            if not grp.equality:
                ineq[grp.start : grp.stop] = True
        if np.any(v[clear] > 0):
            row = int(np.argmax(np.where(clear, v, -1.0)))
        elif v.max() > 0:
            row = int(np.argmax(v))
        else:
            if active is not None:
                ineq &= active
            row = int(np.argmin(np.where(ineq, g, np.inf)))
        for gi, grp in enumerate(self.groups):
            if grp.start <= row < grp.stop:
                unit = " m" if grp.name == "clearance" else ""
                label = grp.labels[row - grp.start]
                if grp.name == "clearance" and grp.obstacle < 0:  # name the mesh
                    v = np.asarray(self.pieces_fn(x, p)).reshape(-1)[self.piece_group == gi]
                    j = int(self._point_source[grp.corner][int(np.argmin(v))])
                    if j >= 0:
                        label = f"3DSE at T_{grp.corner} vs {self.scene.obstacles[j].name}"
                return f"{label} (value {g[row]:.4g}{unit})"
        return f"row {row}"


def plan_from_solution(problem, po, out, initial, reference_curve_, timings, stats, name, t_solve):
    """Turn a solver outcome into a :class:`PathPlan` with an honest status."""
    x, p, active = out["x"], out["p"], out["active"]
    if not out.get("nan"):
        viol = po.violations(x, p)  # every row, far pairs included
        max_viol = float(viol.max()) if len(viol) else 0.0
        stats = {
            **stats,
            "constraint_violation": max_viol,
            "rows": po.n_g,
            "active_rows": int(active.sum()),
            "variables": int(len(x)),
        }
    if out.get("nan"):
        last_ok = out["statuses"][-2] if len(out["statuses"]) > 1 else "n/a"
        return PathPlan(
            None,
            Status.FAILED,
            f"{name}: NaN in the iterate (last status {last_ok})",
            solve_time_s=t_solve,
            reference=reference_curve_,
            timings=timings,
            stats=stats,
        )
    path = po.path_from_x(x)
    last = str(stats.get("solver_status", ""))
    if max_viol > 1e-4:  # rows in their own units: 1e-4 ~ 6 um of link length
        binding = po.binding(x, p)
        status = Status.INFEASIBLE if "nfeasible" in last else Status.FAILED
        return PathPlan(
            None,
            status,
            f"{name}: {last}; binding constraint: {binding}",
            solve_time_s=t_solve,
            reference=reference_curve_,
            timings=timings,
            stats=stats,
        )
    return PathPlan(
        path,
        Status.SUCCESS,
        f"{name}: {last}; tightest: {po.binding(x, p, active)}",
        solve_time_s=t_solve,
        reference=reference_curve_,
        timings=timings,
        stats=stats,
    )


_SOLVERS: dict = {}


def cached_solver(kind: str, problem, initial: NodePath, key_options, build):
    """The solver ``build()`` of one problem, node count and options, built once per
    process (``kind`` keeps the NLP's and the SQP's apart); returns ``(solver, built)``.

    Keyed by the problem object and its content hash, the node count ``k`` and the
    options that shape the functions."""
    key = (kind, id(problem), problem.content_hash, initial.k, key_options)
    if key in _SOLVERS:
        return _SOLVERS[key], False
    solver = build()
    if len(_SOLVERS) > 16:
        _SOLVERS.pop(next(iter(_SOLVERS)))
    _SOLVERS[key] = solver
    return solver, True


def solve_path_problem(problem, opts, seed: int, get_solver, label: str, solver_stats) -> PathPlan:
    """What the optimisers share: warm start, the cached solver, the timed solve, the plan.

    Parameters
    ----------
    problem : Problem
    opts : PathOptOptions subclass
        With ``warm_start``.
    seed : int
    get_solver : callable
        ``get_solver(problem, initial, opts) -> (solver, built)``; the solver has
        ``po`` (:class:`PathOptProblem`), ``build_time_s`` and
        ``solve(x0, reference, opts) -> dict``.
    label : str
        Name in messages (``"IPOPT"``, ``"SQP"``).
    solver_stats : callable
        ``solver_stats(out, t_solve) -> dict`` of the solver's own statistics.
    """
    from hrm_opt.methods.warm_start import initial_path

    initial, ref_curve, timings, error = initial_path(problem, opts.warm_start, seed)
    if initial is None:
        return PathPlan(None, Status.INFEASIBLE, f"no reference: {error}", timings=timings)
    warm = timings.pop("warm_start", opts.warm_start)
    timings = {k: v for k, v in timings.items() if isinstance(v, int | float)}
    solver, built = get_solver(problem, initial, opts)
    timings["build_s"] = solver.build_time_s if built else 0.0
    t0 = time.perf_counter()
    out = solver.solve(solver.po.x_from_path(initial), initial, opts)
    t_solve = time.perf_counter() - t0
    timings["solve_s"] = t_solve
    stats = {**solver_stats(out, t_solve), "k": initial.k, "warm_start": warm}
    return plan_from_solution(
        problem, solver.po, out, initial, ref_curve, timings, stats, label, t_solve
    )
