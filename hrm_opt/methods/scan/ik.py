"""Optimisation-based inverse kinematics for scanning with a fixed base: ``nlp`` and ``qp``.

Both solve the same task on the same robot model, one scan point at a time, warm-started
from the previous configuration ``q_prev``:

* tip position ``P_N(q) = p`` (the camera position) and, with ``orientation``, the
  camera axis (the last link's direction ``(P_N - P_{N-1}) / L``) along ``a``;
* regional bend limits of eq. (16): ``cos(q_a) cos(q_b) >= cos(lambda_j theta_hat_j)``
  for every universal joint ``j`` (the bend of a universal joint is
  ``acos(cos q_a cos q_b)``), and the axis limits as bounds;
* clearance of every link from every obstacle ``>= margin``: each link is sampled at
  ``link_samples`` points (its capsule's axis); analytic obstacles contribute their exact
  smooth signed distances minus the link radius (CasADi), meshes a half-space through
  the closest point found by coal at the current iterate, refreshed between solves
  (points farther than ``mesh_reach`` from a mesh get no row);
* objective ``(q - q_prev)^T W (q - q_prev)``: the smallest weighted joint change, with
  the confined-region joints ``w_confined`` times heavier.

``nlp`` states this as a CasADi NLP solved by IPOPT (built once per problem and reused
for every scan point). ``qp`` is differential IK in the style of pink: at each step a QP
over ``dq`` through qpsolvers (OSQP by default, any installed backend by name) with the
tip task from the node Jacobians, the bend limits linearised, and collision avoidance as
velocity-damper inequalities ``d_k + n_k^T J_k dq >= margin - (1 - xi)(d_k - margin)``
on coal's distances and normals, iterated to tolerance.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import coal
import numpy as np

from hrm_opt.geometry.scene import rotation_from_axis
from hrm_opt.methods.qp_settings import solver_settings

__all__ = ["IkOptions", "IkResult", "NlpIk", "QpIk", "link_points", "table_iii"]


@dataclass(frozen=True)
class IkOptions:
    """Options shared by the optimisation IKs.

    Attributes
    ----------
    margin : float
        Required clearance between links and obstacles [m]. Default 0.003.
    link_samples : int
        Points per link for the clearance rows (ends included). Default 5.
    mesh_reach : float
        Link points farther than this from a mesh get no row for it [m]. Default 0.15.
    w_confined : float
        Weight of confined-region joints in ``||q - q_prev||_W^2`` (work region: 1).
        Default 100.
    position_tolerance : float
        Tip position tolerance [m]. Default 1e-4.
    axis_tolerance : float
        Camera-axis tolerance [rad]. Default 0.01.
    max_iterations : int
        IPOPT iterations / QP steps per scan point. Default 200.
    outer_iterations : int
        Mesh-linearisation refreshes per scan point (``nlp``). Default 3.
    qp_solver : str
        qpsolvers backend of ``qp``. Default ``"osqp"``.
    damper_gain : float
        ``xi`` of the velocity damper (``qp``), in (0, 1]. Default 0.5.
    step_limit : float
        Largest joint step per QP iteration [rad]. Default 0.2.
    """

    margin: float = 0.003
    link_samples: int = 5
    mesh_reach: float = 0.15
    w_confined: float = 100.0
    position_tolerance: float = 1e-4
    axis_tolerance: float = 0.01
    max_iterations: int = 200
    outer_iterations: int = 3
    qp_solver: str = "osqp"
    damper_gain: float = 0.5
    step_limit: float = 0.2


@dataclass
class IkResult:
    """Outcome of one IK solve.

    Attributes
    ----------
    q : (nq,) array
        The configuration [rad] (the last iterate when not converged).
    converged : bool
    position_error : float
        Tip error [m].
    axis_error : float
        Camera-axis error [rad] (0 without orientation).
    iterations : int
    time_s : float
    message : str
    """

    q: np.ndarray
    converged: bool
    position_error: float
    axis_error: float
    iterations: int
    time_s: float
    message: str = ""


def link_points(nodes, samples: int):
    """``(N * (samples - 1) + 1, 3)`` points along a node chain, ends included (numpy or CasADi)."""
    t = np.linspace(0.0, 1.0, samples)[:-1]
    rows = []
    n = nodes.shape[0]
    for i in range(n - 1):
        for s in t:
            rows.append((1 - s) * nodes[i, :] + s * nodes[i + 1, :])
    rows.append(nodes[n - 1, :])
    if isinstance(nodes, np.ndarray):
        return np.vstack(rows)
    return ca.vertcat(*rows)


class _IkBase:
    def __init__(self, problem, options: IkOptions, *, limits=None, orientation=None,
                 confined_joints=None):  # fmt: skip
        self.problem = problem
        self.options = options
        robot = problem.robot
        self.robot = robot
        self.L = robot.link_length
        self.r = robot.link_radius
        task = problem.task
        self.limits = np.asarray(task.bend_limits(robot) if limits is None else limits, float)
        self.orientation = bool(task.orientation if orientation is None else orientation)
        n_conf = task.confined_joints if confined_joints is None else int(confined_joints)
        w = np.where(np.arange(robot.n_joints) < n_conf, options.w_confined, 1.0)
        self.weights = np.zeros(robot.nq)
        for uj in robot.joints:
            self.weights[list(uj.q_index)] = w[uj.index]
        self.pairs = [tuple(uj.q_index) for uj in robot.joints]
        self.lb = np.asarray(robot.lower_limits, dtype=float)
        self.ub = np.asarray(robot.upper_limits, dtype=float)
        self.meshes = [i for i, o in enumerate(problem.scene.obstacles) if o.kind == "mesh"]
        self.analytic = [i for i, o in enumerate(problem.scene.obstacles) if o.kind != "mesh"]
        q = ca.SX.sym("q", robot.nq)
        nodes = robot.casadi.nodes_fn(q)
        self._q, self._nodes = q, nodes
        pts = link_points(nodes, options.link_samples)
        self._pts = pts
        self.n_pts = pts.shape[0]
        self.points_fn = ca.Function("points", [q], [pts])

    def errors(self, q, target, axis) -> tuple[float, float]:
        nodes = self.robot.nodes(q)
        e_p = float(np.linalg.norm(nodes[-1] - target))
        if not self.orientation:
            return e_p, 0.0
        d = nodes[-1] - nodes[-2]
        d /= np.linalg.norm(d)
        return e_p, float(math.acos(max(-1.0, min(1.0, float(d @ axis)))))

    def mesh_planes(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points ``c``, normals ``n`` and activity of every (point, mesh) pair."""
        pts = np.asarray(self.points_fn(q))
        m = len(self.meshes)
        c = np.zeros((m, self.n_pts, 3))
        n = np.zeros((m, self.n_pts, 3))
        act = np.zeros((m, self.n_pts))
        sphere = coal.Sphere(1e-6)
        req = coal.DistanceRequest()
        for k, j in enumerate(self.meshes):
            o = self.problem.scene.obstacles[j]
            for i, p in enumerate(pts):
                res = coal.DistanceResult()
                d = coal.distance(
                    sphere, coal.Transform3s(np.eye(3), p), o.coal_geometry, o.transform, req, res
                )
                if d > self.options.mesh_reach:
                    continue
                cp = np.array(res.getNearestPoint2())
                v = p - cp
                nv = np.linalg.norm(v)
                if nv < 1e-9:
                    continue
                c[k, i], n[k, i], act[k, i] = cp, v / nv, 1.0
        return c, n, act


class NlpIk(_IkBase):
    """IPOPT on the IK problem of the module docstring (built once, solved per point)."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        options = options or IkOptions()
        super().__init__(problem, options, **task)
        t0 = time.perf_counter()
        q, nodes, pts = self._q, self._nodes, self._pts
        nq = self.robot.nq
        target = ca.SX.sym("p", 3)
        axis = ca.SX.sym("a", 3)
        q_prev = ca.SX.sym("q_prev", nq)
        m = len(self.meshes)
        C = ca.SX.sym("c", 3 * m * self.n_pts)
        N = ca.SX.sym("n", 3 * m * self.n_pts)
        A = ca.SX.sym("act", m * self.n_pts)
        dq = q - q_prev
        f = ca.sum1(ca.DM(self.weights) * dq**2)
        g, lbg, ubg = [], [], []
        tip = nodes[-1, :].T
        g.append(tip - target)
        lbg += [0.0] * 3
        ubg += [0.0] * 3
        if self.orientation:
            d = (nodes[-1, :] - nodes[-2, :]).T / self.L
            g.append(ca.dot(d, axis))
            lbg.append(math.cos(0.5 * options.axis_tolerance))
            ubg.append(1.5)
        for j, (ia, ib) in enumerate(self.pairs):
            g.append(ca.cos(q[ia]) * ca.cos(q[ib]))
            lbg.append(math.cos(self.limits[j]))
            ubg.append(1.5)
        clear = self.r + options.margin
        for j in self.analytic:
            o = self.problem.scene.obstacles[j]
            for i in range(self.n_pts):
                g.append(o.signed_distance_casadi(pts[i, :].T))
                lbg.append(clear)
                ubg.append(ca.inf)
        for k in range(m):
            for i in range(self.n_pts):
                b = 3 * (k * self.n_pts + i)
                row = ca.dot(N[b : b + 3], pts[i, :].T - C[b : b + 3]) - clear
                a = A[k * self.n_pts + i]
                g.append(a * row + (1 - a))
                lbg.append(0.0)
                ubg.append(ca.inf)
        self.lbg, self.ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        P = ca.vertcat(target, axis, q_prev, C, N, A)
        self.solver = ca.nlpsol(
            "ik_nlp",
            "ipopt",
            {"x": q, "p": P, "f": f, "g": ca.vertcat(*g)},
            {
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "max_iter": int(options.max_iterations),
                    "tol": 1e-8,
                    "constr_viol_tol": 1e-7,
                },
            },
        )
        self.build_time_s = time.perf_counter() - t0

    def solve(self, target, axis, q_prev) -> IkResult:
        t0 = time.perf_counter()
        target = np.asarray(target, dtype=float)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = np.asarray(q_prev, dtype=float).copy()
        iterations, status = 0, "not run"
        for _ in range(max(1, self.options.outer_iterations)):
            c, n, act = self.mesh_planes(q)
            p = np.concatenate([target, axis, q_prev, c.ravel(), n.ravel(), act.ravel()])
            sol = self.solver(x0=q, p=p, lbx=self.lb, ubx=self.ub, lbg=self.lbg, ubg=self.ubg)
            st = self.solver.stats()
            iterations += int(st.get("iter_count", 0))
            status = st.get("return_status", "unknown")
            q_new = np.asarray(sol["x"]).ravel()
            if not np.all(np.isfinite(q_new)):
                status = "NaN in the iterate"
                break
            moved = float(np.abs(q_new - q).max())
            q = q_new
            if st.get("success", False) and moved < 1e-6:
                break
        e_p, e_a = self.errors(q, target, axis)
        ok = e_p <= self.options.position_tolerance and (
            not self.orientation or e_a <= self.options.axis_tolerance
        )
        return IkResult(q, ok, e_p, e_a, iterations, time.perf_counter() - t0, f"IPOPT: {status}")


class QpIk(_IkBase):
    """Differential IK through qpsolvers (pink style); see the module docstring."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        options = options or IkOptions()
        super().__init__(problem, options, **task)
        import qpsolvers

        if options.qp_solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"QP solver {options.qp_solver!r} is not installed "
                f"(available: {', '.join(qpsolvers.available_solvers)})"
            )
        self.build_time_s = 0.0
        self._capsules = [coal.Capsule(self.r, self.L) for _ in range(self.robot.n_joints)]

    def _distances(self, nodes):
        """Per (link, obstacle) near pair: distance, unit normal, witness point, link, t."""
        scene = self.problem.scene
        out = []
        reach = self.options.mesh_reach
        req = coal.DistanceRequest()
        for i in range(len(nodes) - 1):
            a, b = nodes[i], nodes[i + 1]
            lo, hi = np.minimum(a, b) - self.r, np.maximum(a, b) + self.r
            tf = coal.Transform3s(rotation_from_axis(b - a), 0.5 * (a + b))
            for j in scene.nearby(lo, hi, reach):
                o = scene.obstacles[j]
                res = coal.DistanceResult()
                d = coal.distance(self._capsules[i], tf, o.coal_geometry, o.transform, req, res)
                p1, p2 = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
                v = p1 - p2
                nv = np.linalg.norm(v)
                if nv < 1e-9:
                    continue
                n = v / nv if d >= 0 else -v / nv
                # parameter of the witness point's projection on the link axis
                t = float(np.clip((p1 - a) @ (b - a) / (self.L**2), 0.0, 1.0))
                out.append((float(d), n, i, t))
        return out

    def _onto_cones(self, q):
        """Pull joints whose bend exceeds its limit (linearisation overshoot) back onto the
        cone by scaling their two angles (bisection on ``cos(s a) cos(s b)``)."""
        for j, (ia, ib) in enumerate(self.pairs):
            c_lim = math.cos(self.limits[j])
            a, b = q[ia], q[ib]
            if math.cos(a) * math.cos(b) >= c_lim:
                continue
            lo, hi = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if math.cos(mid * a) * math.cos(mid * b) >= c_lim:
                    lo = mid
                else:
                    hi = mid
            q[ia], q[ib] = lo * a, lo * b
        return q

    def solve(self, target, axis, q_prev) -> IkResult:
        import qpsolvers
        import scipy.sparse as sp

        t0 = time.perf_counter()
        o = self.options
        target = np.asarray(target, dtype=float)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = np.asarray(q_prev, dtype=float).copy()
        nq = self.robot.nq
        kin = self.robot.casadi
        n_nodes = self.robot.n_joints + 1
        node_jac = _node_jacobian(kin, nq)
        it, msg = 0, "iteration cap reached"
        settings = solver_settings(o.qp_solver)
        for it in range(1, o.max_iterations + 1):
            nodes = self.robot.nodes(q)
            warnings.filterwarnings("ignore", module="qpsolvers")
            J = np.asarray(node_jac(q)).reshape(n_nodes, 3, nq)  # rows x0, y0, z0, x1, ...
            e_p = target - nodes[-1]
            rows_A = [J[-1]]
            rows_b = [e_p]
            if self.orientation:
                d = (nodes[-1] - nodes[-2]) / self.L
                rows_A.append(0.5 * (J[-1] - J[-2]) / self.L)
                rows_b.append(0.5 * (axis - d))
            A = np.vstack(rows_A)
            b = np.concatenate(rows_b)
            # Levenberg-Marquardt damping weighted by W: small steps in the confined
            # region, vanishing as the task error does (the minimal-change objective is
            # carried by the warm start and this weighting)
            mu = 1e-3 * float(b @ b) + 1e-8
            P = A.T @ A + mu * np.diag(self.weights)
            c = -A.T @ b
            G, h = [], []
            for j, (ia, ib) in enumerate(self.pairs):
                # 1e-4 rad inside the limit: the linearised cone overshoots by O(dq^2)
                val = math.cos(q[ia]) * math.cos(q[ib]) - math.cos(self.limits[j] - 1e-4)
                grad = np.zeros(nq)
                grad[ia] = -math.sin(q[ia]) * math.cos(q[ib])
                grad[ib] = -math.cos(q[ia]) * math.sin(q[ib])
                G.append(-grad)
                h.append(val)
            for d, n, i, t in self._distances(nodes):
                Jw = (1 - t) * J[i] + t * J[i + 1]
                G.append(-(n @ Jw))
                h.append(d - o.margin - (1 - o.damper_gain) * max(d - o.margin, 0.0))
            lb = np.maximum(self.lb - q, -o.step_limit)
            ub = np.minimum(self.ub - q, o.step_limit)
            # minimal weighted step that does the (step-limited) task exactly, as equality
            # rows; if the inequalities make that infeasible, the damped least squares
            Gm = sp.csc_matrix(np.array(G)) if G else None
            hv = np.array(h) if h else None
            scale = min(1.0, 0.02 / max(float(np.linalg.norm(b[:3])), 1e-12))
            dq = qpsolvers.solve_qp(
                sp.csc_matrix(np.diag(self.weights + 1e-6)), np.zeros(nq), Gm, hv,
                sp.csc_matrix(A), scale * b, lb=lb, ub=ub, solver=o.qp_solver, **settings,
            )  # fmt: skip
            if dq is None or not np.all(np.isfinite(dq)):
                dq = qpsolvers.solve_qp(
                    sp.csc_matrix(P), c, Gm, hv, lb=lb, ub=ub, solver=o.qp_solver, **settings
                )
            if dq is None or not np.all(np.isfinite(dq)):
                msg = f"QP failed at step {it}"
                break
            q = self._onto_cones(q + dq)
            e_pos, e_ax = self.errors(q, target, axis)
            if e_pos <= o.position_tolerance and (not self.orientation or e_ax <= o.axis_tolerance):
                msg = f"converged in {it} QP steps"
                break
            if float(np.abs(dq).max()) < 1e-9:
                msg = f"stalled at step {it} (a constraint blocks the task)"
                break
        e_p, e_a = self.errors(q, target, axis)
        ok = e_p <= o.position_tolerance and (not self.orientation or e_a <= o.axis_tolerance)
        return IkResult(q, ok, e_p, e_a, it, time.perf_counter() - t0, f"QP IK: {msg}")


_NODE_JAC: dict = {}


def _node_jacobian(kin, nq: int) -> ca.Function:
    """``q -> d vec_rowmajor(nodes) / dq`` (3 (N+1) x nq), built once per kinematics."""
    key = id(kin)
    if key not in _NODE_JAC:
        q = ca.SX.sym("q", nq)
        nodes = kin.nodes_fn(q)
        _NODE_JAC[key] = ca.Function("node_jac", [q], [ca.jacobian(ca.vec(nodes.T), q)])
    return _NODE_JAC[key]


def table_iii(
    method: str,
    n_targets: int = 200,
    tolerances=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
    limits_deg=(60, 40, 20),
    seed: int = 0,
    urdf=None,
) -> list[dict]:
    """The paper's Table III grid for ``method`` in ``{"heuristic", "nlp", "qp"}``.

    The targets are those of :func:`hrm_opt.methods.scan.serpentine.table_iii` (reachable tips of
    random configurations whose every bend is within the limit, seeded), solved from the
    straight arm without obstacles, position only; the tolerance ``D`` [m] is the tip
    tolerance of the solve. Rows as :func:`hrm_opt.methods.scan.serpentine.table_row`.

    Parameters
    ----------
    method : str
    n_targets : int
        Targets per limit.
    tolerances : sequence of float
        ``D`` [m].
    limits_deg : sequence of float
        Bend limit of every joint [deg].
    seed : int
    urdf : path, optional
        Fixed-base model (default ``models/urdf/hrm16.urdf``).
    """

    from hrm_opt.geometry.scene import Scene
    from hrm_opt.methods.scan import serpentine
    from hrm_opt.problem.problem import Problem
    from hrm_opt.robot.model import HRM

    if method == "heuristic":
        return serpentine.table_iii(n_targets, tolerances, limits_deg, seed)
    if method not in ("nlp", "qp"):
        raise ValueError(f"method must be heuristic, nlp or qp, got {method!r}")
    if urdf is None:
        from hrm_opt.problem.shipped import shipped_urdf_path

        urdf = shipped_urdf_path("hrm16")
    robot = HRM.from_urdf(urdf)
    problem = Problem(name="table_iii", robot=robot, scene=Scene([]), task=None)
    rows = []
    q0 = np.zeros(robot.nq)
    for k, lim_deg in enumerate(limits_deg):
        lim = np.full(robot.n_joints, math.radians(lim_deg))
        cfg = serpentine.sample_configurations(
            n_targets, lim, robot.link_length, rng=seed + 1000 * k
        )
        targets = cfg[:, -1]
        for tol in tolerances:
            opts = IkOptions(position_tolerance=float(tol), max_iterations=300)
            cls = NlpIk if method == "nlp" else QpIk
            ik = cls(problem, opts, limits=lim, orientation=False, confined_joints=0)
            its, ts, ok = np.empty(n_targets), np.empty(n_targets), np.empty(n_targets, bool)
            for j, t in enumerate(targets):
                r = ik.solve(t, np.array([1.0, 0.0, 0.0]), q0)
                its[j], ts[j] = r.iterations, r.time_s
                ok[j] = r.converged and float(np.max(robot.bend_angles(r.q) - lim)) <= 1e-6
            rows.append(serpentine.table_row(tol, lim_deg, ok, its, ts))
    return rows
