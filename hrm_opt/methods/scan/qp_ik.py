"""``qp`` scan method: differential IK through qpsolvers (pink style), per scan point.

At each step a QP over ``dq`` with the tip task from the node Jacobians, the bend limits
linearised, and collision avoidance as velocity-damper inequalities on coal's
distances and normals (see :mod:`hrm_opt.methods.scan.ik`), iterated to tolerance.
"""

from __future__ import annotations

import math
import time
import warnings

import casadi as ca
import coal
import numpy as np

from hrm_opt.constraints.ik_rows import JointCone
from hrm_opt.constraints.numeric import Evaluator
from hrm_opt.exceptions import BadInputError, SolverError
from hrm_opt.geometry.obstacles import rotation_from_axis
from hrm_opt.methods.qp_settings import solver_settings
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.scan.ik import IkBase, IkOptions, IkResult
from hrm_opt.methods.scan.runner import ScanOptions, run_scan

__all__ = ["QpIk", "solve_qp_scan"]


class QpIk(IkBase):
    """Differential IK through qpsolvers (pink style); see the module docstring."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        options = options or IkOptions()
        super().__init__(problem, options, **task)
        import qpsolvers

        if options.qp_solver not in qpsolvers.available_solvers:
            raise BadInputError(
                f"unknown or not installed QP solver {options.qp_solver!r}; available: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}",
                field="qp_solver",
            )
        t0 = time.perf_counter()
        self._capsules = [coal.Capsule(self.r, self.L) for _ in range(self.robot.n_joints)]
        # the joint cones of the constraint layer, 1e-4 rad inside the limit (the
        # linearised cone overshoots by O(dq^2)), linearised from their own Jacobian
        self._cones = []
        for lim in self.limits:
            cone = JointCone(float(lim) - 1e-4)
            qa, qb = cone.symbols
            both = ca.Function("cone", [qa, qb], [cone.function(qa, qb),
                                                   cone.jacobian_function()(qa, qb)])  # fmt: skip
            self._cones.append((Evaluator(both), float(cone.bounds()[0][0])))
        self.build_time_s = time.perf_counter() - t0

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
            for (ev, lo), (ia, ib) in zip(self._cones, self.pairs, strict=True):
                value, jac = ev(q[ia], q[ib])
                grad = np.zeros(nq)
                grad[ia], grad[ib] = jac.reshape(-1)
                G.append(-grad)
                h.append(float(value[0]) - lo)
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
            try:
                dq = qpsolvers.solve_qp(
                    sp.csc_matrix(np.diag(self.weights + 1e-6)), np.zeros(nq), Gm, hv,
                    sp.csc_matrix(A), scale * b, lb=lb, ub=ub, solver=o.qp_solver, **settings,
                )  # fmt: skip
                if dq is None or not np.all(np.isfinite(dq)):
                    dq = qpsolvers.solve_qp(
                        sp.csc_matrix(P), c, Gm, hv, lb=lb, ub=ub, solver=o.qp_solver, **settings
                    )
            except Exception as exc:  # the backend's own exception types
                raise SolverError(f"QP backend {o.qp_solver} failed at step {it}: {exc}") from exc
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
        return self.result(q, target, axis, it, t0, f"QP IK: {msg}")


def _node_jacobian(kin, nq: int) -> ca.Function:
    """``q -> d vec_rowmajor(nodes) / dq`` (3 (N+1) x nq), built once per kinematics object
    (kept on it, so it lives and dies with the robot)."""
    fn = getattr(kin, "_node_jacobian", None)
    if fn is None:
        q = ca.SX.sym("q", nq)
        nodes = kin.nodes_fn(q)
        fn = ca.Function("node_jac", [q], [ca.jacobian(ca.vec(nodes.T), q)])
        kin._node_jacobian = fn
    return fn


def solve_qp_scan(problem, options: ScanOptions, seed: int = 0):
    """The whole scan with :class:`QpIk`, certified (see :func:`run_scan`)."""
    return run_scan(problem, "qp", lambda p, o: QpIk(p, o.ik_options()), options, seed)


register_method(
    "qp",
    "scan",
    ScanOptions,
    solve_qp_scan,
    color="#ff7f0e",
    summary="differential IK with velocity dampers, QPs through qpsolvers",
)
