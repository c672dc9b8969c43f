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
import numpy as np

from hrm_opt.constraints.ik_rows import JointCone
from hrm_opt.constraints.numeric import Evaluator
from hrm_opt.exceptions import BadInputError, SolverError
from hrm_opt.methods.qp_settings import solver_settings
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.scan.ik import CLEARANCE_PAD, IkBase, IkOptions, IkResult
from hrm_opt.methods.scan.runner import ScanOptions, run_scan
from hrm_opt.methods.traverse.sqp import AUTO_ELASTIC

__all__ = ["QpIk", "solve_qp_scan", "ELASTIC_PRICE"]

#: Price of a violated clearance row in the elastic QP [cost per m]: the task's cost is
#: at most ``(20 mm)^2`` per step, so leaving an obstacle comes first.
ELASTIC_PRICE = 1.0

#: A solve whose smallest tip error fell by less than ``STALL_FRACTION`` of itself over the
#: last ``STALL_STEPS`` QP steps is stopped (stuck against obstacles or limits).
STALL_STEPS = 25
STALL_FRACTION = 0.05


class QpIk(IkBase):
    """Differential IK through qpsolvers (pink style); see the module docstring."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        options = options or IkOptions()
        super().__init__(problem, options, **task)
        import qpsolvers

        installed = qpsolvers.available_solvers
        elastic = options.elastic_qp_solver
        if elastic == "auto":
            elastic = next((s for s in AUTO_ELASTIC if s in installed), options.qp_solver)
        for field, name in (("qp_solver", options.qp_solver), ("elastic_qp_solver", elastic)):
            if name not in installed:
                raise BadInputError(
                    f"unknown or not installed QP solver {name!r}; available: "
                    f"{', '.join(sorted(installed))}" + (", auto" if field != "qp_solver" else ""),
                    field=field,
                )
        self.elastic_solver = elastic
        t0 = time.perf_counter()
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

    def _elastic_step(self, P, c, G, h, Jv, gv, lb, ub):
        """The damped least-squares step with the violated clearance rows ``gv + Jv dq >= 0``
        elastic: ``gv + Jv dq + s >= 0``, ``s >= 0`` priced ``ELASTIC_PRICE`` per metre,
        so the step pushes the links out as far as the step limit and the other rows let
        it, and the QP is always feasible."""
        import qpsolvers
        import scipy.sparse as sp

        nq, nv = P.shape[0], len(gv)
        Pe = np.zeros((nq + nv, nq + nv))
        Pe[:nq, :nq] = P
        Pe[nq:, nq:] = 1e-6 * np.eye(nv)
        ce = np.concatenate([c, np.full(nv, ELASTIC_PRICE)])
        rows = [np.hstack([np.array(G).reshape(-1, nq), np.zeros((len(G), nv))]),
                np.hstack([-Jv, -np.eye(nv)])]  # fmt: skip
        Ge = np.vstack(rows)
        he = np.concatenate([np.asarray(h, dtype=float), gv])
        lbe = np.concatenate([lb, np.zeros(nv)])
        ube = np.concatenate([ub, np.full(nv, np.inf)])
        x = qpsolvers.solve_qp(
            sp.csc_matrix(Pe), ce, sp.csc_matrix(Ge), he, lb=lbe, ub=ube,
            solver=self.elastic_solver, **solver_settings(self.elastic_solver),
        )  # fmt: skip
        return None if x is None else x[:nq]

    def solve_once(self, target, axis, q_prev, q_start=None) -> IkResult:
        """One QP iteration from ``q_start`` (default ``q_prev``)."""
        import qpsolvers
        import scipy.sparse as sp

        t0 = time.perf_counter()
        o = self.options
        target = np.asarray(target, dtype=float)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = np.asarray(q_prev if q_start is None else q_start, dtype=float).copy()
        nq = self.robot.nq
        kin = self.robot.casadi
        n_nodes = self.robot.n_joints + 1
        node_jac = _node_jacobian(kin, nq)
        steps, msg = 0, "iteration cap reached"
        best = [math.inf]  # tip error per step: a solve that stops improving is stopped
        settings = solver_settings(o.qp_solver)
        while True:
            nodes = self.robot.nodes(q)
            warnings.filterwarnings("ignore", module="qpsolvers")
            J = np.asarray(node_jac(q)).reshape(n_nodes, 3, nq)  # rows x0, y0, z0, x1, ...
            e_p = target - nodes[-1]
            e_pos, e_ax = self.errors(q, target, axis)
            e_ok = e_pos <= o.position_tolerance and (
                not self.orientation or e_ax <= o.axis_tolerance
            )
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
            planes = self.mesh_planes(q)
            g, Jg = self.clearance_jacobian(q, planes)
            near = g < o.mesh_reach
            if e_ok and (not len(g) or g.min() >= -0.5 * CLEARANCE_PAD):
                msg = f"converged in {steps} QP steps"
                break
            if steps == o.max_iterations:
                break
            steps += 1
            it = steps
            # rows that hold stay held, as velocity dampers; violated ones are elastic
            hard = near & (g >= 0.0)
            G += list(-Jg[hard])
            h += list(o.damper_gain * g[hard])
            viol = np.flatnonzero(g < 0.0)
            best.append(min(best[-1], e_pos))
            before = best[-STALL_STEPS - 1] if steps > STALL_STEPS else math.inf
            if before - best[-1] < STALL_FRACTION * before:
                msg = (f"stalled at step {steps}: the tip error ({e_pos * 1e3:.3g} mm) fell by "
                       f"less than {STALL_FRACTION:.0%} in {STALL_STEPS} steps")  # fmt: skip
                break
            lb = np.maximum(self.lb - q, -o.step_limit)
            ub = np.minimum(self.ub - q, o.step_limit)
            scale = min(1.0, 0.02 / max(float(np.linalg.norm(b[:3])), 1e-12))
            try:
                dq = None
                if not len(viol):
                    # minimal weighted step that does the (step-limited) task exactly, as
                    # equality rows; if the inequalities make that infeasible, the damped
                    # least squares
                    Gm = sp.csc_matrix(np.array(G)) if G else None
                    hv = np.array(h) if h else None
                    dq = qpsolvers.solve_qp(
                        sp.csc_matrix(np.diag(self.weights + 1e-6)), np.zeros(nq), Gm, hv,
                        sp.csc_matrix(A), scale * b, lb=lb, ub=ub, solver=o.qp_solver,
                        **settings,
                    )  # fmt: skip
                    if dq is None or not np.all(np.isfinite(dq)):
                        dq = qpsolvers.solve_qp(
                            sp.csc_matrix(P), c, Gm, hv, lb=lb, ub=ub, solver=o.qp_solver,
                            **settings,
                        )  # fmt: skip
                if dq is None or not np.all(np.isfinite(dq)):
                    # out of a collision (or the ordinary QPs failed: the backend of
                    # the elastic ones): the task towards the (step-limited) target
                    c = -A.T @ (scale * b)
                    dq = self._elastic_step(P, c, G, h, Jg[viol], g[viol], lb, ub)
            except Exception as exc:  # the backend's own exception types
                raise SolverError(f"QP backend {o.qp_solver} failed at step {it}: {exc}") from exc
            if dq is None or not np.all(np.isfinite(dq)):
                msg = f"QP failed at step {it}"
                break
            q = self._onto_cones(q + dq)
            if float(np.abs(dq).max()) < 1e-9:
                msg = f"stalled at step {it} (a constraint blocks the task)"
                break
        return self.result(q, target, axis, steps, t0, f"QP IK: {msg}")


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
