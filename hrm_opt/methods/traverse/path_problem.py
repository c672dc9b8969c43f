"""The path optimisation problem, stated once for the NLP and the SQP.

Decision variables are the free path nodes ``T_{p+1} .. T_k`` (the first ``p`` nodes lie
on the base's line of travel, ``T_i = T_0 + i L_D h``, because only the last ``N`` links
may leave it) and the fraction ``f`` of the last link at which the tip stops. The
constraints, each written once as a CasADi expression and used by both formulations
(the NLP hands them to IPOPT, the SQP linearises the very same functions):

* **link length** ``|T_i - T_{i-1}|^2 - L^2 = 0`` for every link;
* **bend** ``(T_i - T_{i-1}) . (T_{i+1} - T_i) - L^2 cos(theta_max) >= 0`` at every node,
  including the first free one (against the heading);
* **3DSE clearance** - one row for every corner and every *nearby* obstacle,
  ``softmin_x sd_j(x) - d_w - rho - m >= 0`` over the boundary samples ``x`` of the
  corner's swept region (:mod:`hrm_opt.geometry.envelope`: the envelope ``E`` and the straight link
  positions; the soft minimum is a smooth lower bound of the minimum),
  where ``sd_j`` is the obstacle's exact smooth signed distance (CasADi) for analytic
  shapes and, for meshes, the distance to the tangent plane at coal's closest point,
  refreshed between outer iterations; ``rho`` bounds the gap between neighbouring samples
  (so the constraint is conservative), ``m`` is the margin;
* **goal** ``|T_{k-1} + f (T_k - T_{k-1}) - g|^2 <= tol^2``.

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

from hrm_opt.exceptions import BadInputError

from hrm_opt.geometry.envelope import corner_rear_range, envelope_points, segment_points
from hrm_opt.geometry.tracking import NodePath
from hrm_opt.methods.base import PathPlan
from hrm_opt.result import Status

__all__ = ["PathOptOptions", "PathOptProblem", "RowGroup", "plan_from_solution"]


def _softmin(v, sharpness: float):
    """Smooth lower bound of ``min(v)``: ``-log(sum(exp(-s v))) / s`` (never above the min).

    Shifted by the hard minimum for numerical stability; the shift cancels exactly in
    value and derivative. The bias is at most ``log(len(v)) / s``.
    """
    m = ca.mmin(v)
    return m - ca.log(ca.sum1(ca.exp(-sharpness * (v - m)))) / sharpness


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
    """

    margin: float = 0.003
    w_length: float = 1.0
    w_smooth: float = 0.05
    w_bend: float = 0.01
    w_deviation: float = 0.0
    goal_tolerance: float | None = None
    envelope_samples: int = 31
    link_samples: int = 25
    near_distance: float = 0.12
    outer_iterations: int = 4
    max_iterations: int = 200
    softmin_sharpness: float = 3000.0
    time_limit: float = 30.0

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

        # --- per-corner templates (SX), built once and called for every corner ----------
        tp, tc, tn = (ca.SX.sym(n, 3) for n in ("tp", "tc", "tn"))
        fs, rho_s = ca.SX.sym("f"), ca.SX.sym("rho")
        fr_env = np.linspace(0.0, 1.0, opts.envelope_samples)
        fr_link = np.linspace(0.0, 1.0, opts.link_samples)
        pts_mid = envelope_points(tp, tc, tn, L, fr_env) + segment_points(tp, tc, fr_link)
        u_in, u_out = (tc - tp) / L, (tn - tc) / L
        a_min = corner_rear_range(ca.dot(u_in, u_out), L, fs * L)
        pts_last = (
            envelope_points(tp, tc, tn, L, fr_env, a_min)
            + segment_points(tp, tc, fr_link)
            + segment_points(tc, tc + fs * (tn - tc), fr_link)
        )
        self.samples_per_corner = [
            len(pts_last) if c == n_corners - 1 else len(pts_mid) for c in range(n_corners)
        ]
        sharp = opts.softmin_sharpness

        def templates(points, extra):
            """(points fn, {obstacle j: per-sample clearance fn}, mesh fn, soft minimum fn).

            The per-sample clearances ``sd_j(x_k) - d_w - m - rho`` are the constraint's
            pieces; the row is their soft minimum (NLP), the SQP linearises the pieces.
            """
            args = [tp, tc, tn, *extra]
            pts_fn = ca.Function("points", args, [ca.horzcat(*points).T])
            K = len(points)
            Q = ca.SX.sym("q", K, 3)
            clear = {}
            for j, obs in enumerate(self.scene.obstacles):
                if obs.analytic:
                    sd = ca.vertcat(*[obs.signed_distance_casadi(Q[i, :].T) for i in range(K)])
                    clear[j] = ca.Function(f"clear_{j}_{K}", [Q, rho_s], [sd - margin - rho_s])
            planes = ca.SX.sym("planes", K, 4)
            sd = ca.sum2(Q * planes[:, :3]) - planes[:, 3]
            mesh = ca.Function(f"clear_mesh_{K}", [Q, planes, rho_s], [sd - margin - rho_s])
            v = ca.SX.sym("v", K)
            soft = ca.Function(f"softmin_{K}", [v], [_softmin(v, sharp)])
            # numeric twins for the SQP: points with their Jacobian w.r.t. the corner's
            # inputs, and per-point clearance values with their gradients w.r.t. the point
            P = ca.horzcat(*points).T
            inputs = ca.vertcat(*args)
            pts_jac = ca.Function(
                f"points_jac_{K}", args, [P, ca.jacobian(ca.vec(P), inputs)]
            ).expand()
            clear_grad = {}
            for j, fn in clear.items():
                vals = fn(Q, rho_s)
                grads = ca.horzcat(*[ca.gradient(vals[i], Q[i, :].T) for i in range(K)]).T
                clear_grad[j] = ca.Function(
                    f"clear_grad_{j}_{K}", [Q, rho_s], [vals, grads]
                ).expand()
            return pts_fn, clear, mesh, soft, pts_jac, clear_grad

        mid_t = templates(pts_mid, [])
        last_t = templates(pts_last, [fs])
        self._templates = {"mid": mid_t, "last": last_t}
        self._margin_total = margin

        # parameters: reference nodes (deviation), rho per corner, mesh planes
        self._plane_offsets = {}
        n_plane = 0
        for slot in range(len(self.mesh_ids)):
            for c in range(self.prefix, n_corners):
                self._plane_offsets[(slot, c)] = n_plane
                n_plane += 4 * self.samples_per_corner[c]
        n_ref = 3 * self.n_free
        self.n_p = n_ref + n_corners + max(1, n_plane)
        P = ca.MX.sym("p", self.n_p)
        self.P = P
        self._ref_slice = slice(0, n_ref)
        self._rho_slice = slice(n_ref, n_ref + n_corners)
        self._plane_slice = slice(n_ref + n_corners, self.n_p)
        ref = P[self._ref_slice]
        rho = P[self._rho_slice]
        plane = P[self._plane_slice]

        corner_pts = []
        for c in range(n_corners):
            args = [nodes[c], nodes[c + 1], nodes[c + 2]]
            if c == n_corners - 1:
                corner_pts.append(last_t[0](*args, f))
            else:
                corner_pts.append(mid_t[0](*args))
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
            d = nodes[i + 1] - nodes[i]
            link_exprs.append(ca.dot(d, d) / L**2 - 1.0)
            link_labels.append(f"link {i} length")
        add("link", link_exprs, True, link_labels)
        # bends at T_prefix .. T_{k-1} (node index +1 for the virtual node)
        bend_exprs, bend_labels = [], []
        for c in range(self.prefix, k):
            d1 = nodes[c + 1] - nodes[c]
            d2 = nodes[c + 2] - nodes[c + 1]
            bend_exprs.append(ca.dot(d1, d2) / L**2 - self.cos_max)
            bend_labels.append(f"bend at T_{c}")
        add("bend", bend_exprs, False, bend_labels)
        # goal
        tip = nodes[k] + f * (nodes[k + 1] - nodes[k])
        e = tip - ca.DM(self.goal)
        add("goal", [(self.goal_tol**2 - ca.dot(e, e)) / L**2], False, ["goal reach"])
        # clearance: one row per (corner, obstacle) = soft minimum of its sample pieces
        pieces, self.piece_group = [], []
        for c in range(self.prefix, n_corners):  # corners before have no free node
            t = last_t if c == n_corners - 1 else mid_t
            Qc = corner_pts[c]
            for j, obs in enumerate(self.scene.obstacles):
                if obs.analytic:
                    vec = t[1][j](Qc, rho[c])
                else:
                    off = self._plane_offsets[(self.mesh_ids.index(j), c)]
                    K = self.samples_per_corner[c]
                    planes = ca.reshape(plane[off : off + 4 * K], K, 4)
                    vec = t[2](Qc, planes, rho[c])
                add("clearance", [t[3](vec)], False, [f"3DSE at T_{c} vs {obs.name}"], c, j)
                pieces.append(vec)
                self.piece_group += [len(groups) - 1] * int(vec.shape[0])
        self.piece_group = np.array(self.piece_group, dtype=int)
        pieces_expr = ca.vertcat(*pieces) if pieces else ca.MX.zeros(0, 1)
        self.n_pieces = int(pieces_expr.shape[0])
        # a piece bound that implies the soft-minimum row: min >= c + log(K)/s
        self.piece_bias = np.array(
            [
                math.log(self.samples_per_corner[groups[gi].corner]) / sharp
                for gi in self.piece_group
            ]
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
    def parameters(self, x, reference: NodePath | None = None) -> np.ndarray:
        """Parameter vector at iterate ``x``: reference, sample cover ``rho``, mesh planes."""
        p = np.zeros(self.n_p)
        ref = reference.nodes[self.prefix + 1 :] if reference is not None else x[:-1].reshape(-1, 3)
        p[self._ref_slice] = np.asarray(ref).reshape(-1)
        pts = np.asarray(self.points_fn(x))
        rho = np.zeros(self.n_corners)
        for c in range(self.n_corners):
            q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
            n_env = self.options.envelope_samples
            env, rest = q[:n_env], q[n_env:]
            gaps = [np.linalg.norm(np.diff(env, axis=0), axis=1)]
            n_link = self.options.link_samples
            for s in range(0, len(rest), n_link):
                seg = rest[s : s + n_link]
                gaps.append(np.linalg.norm(np.diff(seg, axis=0), axis=1))
            # sd is 1-Lipschitz: between samples it is at most half a gap below them
            rho[c] = 0.5 * max(float(g.max()) for g in gaps if len(g))
        p[self._rho_slice] = rho
        if self.mesh_ids:
            import coal

            probe = coal.Sphere(1e-9)
            req = coal.DistanceRequest()
            base = self._plane_slice.start
            for slot, j in enumerate(self.mesh_ids):
                obs = self.scene.obstacles[j]
                for c in range(self.prefix, self.n_corners):
                    q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
                    block = np.zeros((len(q), 4))
                    for s_i, x_s in enumerate(q):
                        res = coal.DistanceResult()
                        d = coal.distance(
                            obs.coal_geometry,
                            obs.transform,
                            probe,
                            coal.Transform3s(np.eye(3), x_s),
                            req,
                            res,
                        )
                        p_obs = np.array(res.getNearestPoint1())
                        n = x_s - p_obs
                        if np.linalg.norm(n) < 1e-9 or d <= 0:
                            n = x_s - obs.position
                        n = n / max(np.linalg.norm(n), 1e-12)
                        block[s_i, :3] = n
                        block[s_i, 3] = n @ p_obs
                    off = base + self._plane_offsets[(slot, c)]
                    # CasADi reshapes column-major
                    p[off : off + block.size] = block.reshape(-1, order="F")
        return p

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
        planes_all = p[self._plane_slice]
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
            last = c == self.n_corners - 1
            t = self._templates["last" if last else "mid"]
            if c not in cache:
                vals, xcols = self._corner_inputs(x, c)
                Q, dQ = t[4](*vals)
                cache[c] = (np.asarray(Q), np.asarray(dQ), xcols)
            Q, dQ, xcols = cache[c]
            K = len(Q)
            obs = self.scene.obstacles[j]
            if obs.analytic:
                v, G = t[5][j](Q, rho[c])
                v, G = np.asarray(v).ravel(), np.asarray(G)
            else:
                off = self._plane_offsets[(self.mesh_ids.index(j), c)]
                pl = planes_all[off : off + 4 * K].reshape(K, 4, order="F")
                v = np.sum(Q * pl[:, :3], axis=1) - pl[:, 3] - self._margin_total - rho[c]
                G = pl[:, :3]
            keep = np.flatnonzero(v < band)
            if not len(keep):
                continue
            values.append(v[keep])
            index.append(self._piece_start[gi] + keep)
            groups.append(np.full(len(keep), gi))
            bias.append(np.full(len(keep), math.log(K) / self.options.softmin_sharpness))
            if jacobian:
                # d v_k / d inputs = G_k . d Q_k / d inputs; vec(Q) is column-major
                dQk = np.stack([dQ[keep + K * a] for a in range(3)], axis=1)  # (M, 3, ni)
                J = np.einsum("ma,mai->mi", G[keep], dQk)
                free = xcols >= 0
                r, cc = np.nonzero(J[:, free])
                rows.append(r + m)
                cols.append(xcols[free][cc])
                data.append(J[:, free][r, cc])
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
            if grp.name == "clearance" and grp.obstacle not in near[grp.corner]:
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
        for grp in self.groups:
            if grp.start <= row < grp.stop:
                unit = " m" if grp.name == "clearance" else ""
                return f"{grp.labels[row - grp.start]} (value {g[row]:.4g}{unit})"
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
