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
from hrm_opt.methods.qp_settings import prefers_dense, solver_settings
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
STALL_STEPS = 15
STALL_FRACTION = 0.05

#: The smallest trust radius of the tip step [m] (see :class:`IkOptions` ``tip_step``).
MIN_TIP_STEP = 1e-3


class QpIk(IkBase):
    """Differential IK through qpsolvers (pink style); see the module docstring."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        t_build = time.perf_counter()  # build_time_s: everything up to the first solve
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
        self._step_eval = Evaluator(self._step_function())
        self.build_time_s = time.perf_counter() - t_build

    def _step_function(self) -> ca.Function:
        """``q -> (tip, previous node [m], their Jacobians (3, nq) [m/rad], cone rows
        (n_joints,) [-], their Jacobian (n_joints, nq))``: what one QP step needs from
        the kinematics, in one call. The cones are the constraint layer's
        :class:`~hrm_opt.constraints.ik_rows.JointCone`, 1e-4 rad inside the limit (the
        linearised cone overshoots by O(dq^2)); :attr:`cone_lower` holds their bounds."""
        q, nodes = self._q, self._nodes
        tip, prev = nodes[-1, :].T, nodes[-2, :].T
        cones, lower = [], []
        for lim, (ia, ib) in zip(self.limits, self.pairs, strict=True):
            cone = JointCone(float(lim) - 1e-4)
            cones.append(cone.function(q[ia], q[ib]))
            lower.append(float(cone.bounds()[0][0]))
        self.cone_lower = np.array(lower)
        cone = ca.vertcat(*cones)
        outs = [tip, prev, ca.jacobian(tip, q), ca.jacobian(prev, q), cone,
                ca.densify(ca.jacobian(cone, q))]  # fmt: skip
        return ca.Function("qp_ik_step", [q], [ca.densify(o) for o in outs])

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

    def _qp(self, solver, P, c, G=None, h=None, A=None, b=None, lb=None, ub=None):
        """``qpsolvers.solve_qp`` in the backend's preferred format (None on failure)."""
        import qpsolvers
        import scipy.sparse as sp

        if not prefers_dense(solver, 1.0):
            P, G, A = (None if M is None else sp.csc_matrix(M) for M in (P, G, A))
        return qpsolvers.solve_qp(P, c, G, h, A, b, lb=lb, ub=ub, solver=solver,
                                  **solver_settings(solver))  # fmt: skip

    def _elastic_step(self, P, c, G, h, Jv, gv, lb, ub):
        """The damped least-squares step with the violated clearance rows ``gv + Jv dq >= 0``
        elastic: ``gv + Jv dq + s >= 0``, ``s >= 0`` priced ``ELASTIC_PRICE`` per metre,
        so the step pushes the links out as far as the step limit and the other rows let
        it, and the QP is always feasible."""
        nq, nv = P.shape[0], len(gv)
        Pe = np.zeros((nq + nv, nq + nv))
        Pe[:nq, :nq] = P
        Pe[nq:, nq:] = 1e-6 * np.eye(nv)
        ce = np.concatenate([c, np.full(nv, ELASTIC_PRICE)])
        Ge = np.vstack([np.hstack([G, np.zeros((len(G), nv))]), np.hstack([-Jv, -np.eye(nv)])])
        he = np.concatenate([h, gv])
        lbe = np.concatenate([lb, np.zeros(nv)])
        ube = np.concatenate([ub, np.full(nv, np.inf)])
        x = self._qp(self.elastic_solver, Pe, ce, Ge, he, lb=lbe, ub=ube)
        return None if x is None else x[:nq]

    def solve_once(self, target, axis, q_prev, q_start=None) -> IkResult:
        """One QP iteration from ``q_start`` (default ``q_prev``)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # qpsolvers' notes on unused settings
            return self._solve_once(target, axis, q_prev, q_start)

    def _solve_once(self, target, axis, q_prev, q_start) -> IkResult:
        t0 = time.perf_counter()
        o = self.options
        target = np.asarray(target, dtype=float)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = np.asarray(q_prev if q_start is None else q_start, dtype=float).copy()
        nq = self.robot.nq
        W = np.diag(self.weights + 1e-6)
        steps, msg = 0, "iteration cap reached"
        best = [math.inf]  # tip error per step: a solve that stops improving is stopped
        shrink = 1.0  # of the tip step's trust radius, halved after an overshoot
        e_last = math.inf
        while True:
            tip, prev, J_tip, J_prev, cone, J_cone = self._step_eval(q)
            e_p = target - tip
            e_pos = float(np.linalg.norm(e_p))
            d = (tip - prev) / self.L
            e_ax = math.acos(max(-1.0, min(1.0, float(d @ axis)))) if self.orientation else 0.0
            e_ok = e_pos <= o.position_tolerance and (
                not self.orientation or e_ax <= o.axis_tolerance
            )
            if e_pos > e_last:  # the linearisation overshot: a smaller step next
                shrink *= 0.5
            elif steps:
                shrink = min(2.0 * shrink, 1.0)
            e_last = e_pos
            A, b = J_tip, e_p
            if self.orientation:
                A = np.vstack([J_tip, 0.5 * (J_tip - J_prev) / self.L])
                b = np.concatenate([e_p, 0.5 * (axis - d)])
            # Levenberg-Marquardt damping weighted by W: small steps in the confined
            # region, vanishing as the task error does (the minimal-change objective is
            # carried by the warm start and this weighting)
            mu = 1e-3 * float(b @ b) + 1e-8
            P = A.T @ A + mu * np.diag(self.weights)
            c = -A.T @ b
            G, h = -J_cone, cone - self.cone_lower
            if self.n_clear:
                g, Jg = self.clearance_jacobian(q, self.mesh_planes(q))
            else:
                g, Jg = np.zeros(0), np.zeros((0, nq))
            if e_ok and (not len(g) or g.min() >= -0.5 * CLEARANCE_PAD):
                msg = f"converged in {steps} QP steps"
                break
            if steps == o.max_iterations:
                break
            if time.perf_counter() - t0 >= o.point_time_limit:
                msg = f"point time limit {o.point_time_limit:g} s reached at step {steps}"
                break
            steps += 1
            it = steps
            # rows that hold stay held, as velocity dampers; violated ones are elastic
            hard = (g < o.mesh_reach) & (g >= 0.0)
            if hard.any():
                G = np.vstack([G, -Jg[hard]])
                h = np.concatenate([h, o.damper_gain * g[hard]])
            viol = np.flatnonzero(g < 0.0)
            best.append(min(best[-1], e_pos))
            before = best[-STALL_STEPS - 1] if steps > STALL_STEPS else math.inf
            if before - best[-1] < STALL_FRACTION * before:
                msg = (f"stalled at step {steps}: the tip error ({e_pos * 1e3:.3g} mm) fell by "
                       f"less than {STALL_FRACTION:.0%} in {STALL_STEPS} steps")  # fmt: skip
                break
            lb = np.maximum(self.lb - q, -o.step_limit)
            ub = np.minimum(self.ub - q, o.step_limit)
            # the tip moves at most tip_step, or as far as the nearest clearance row
            # (unbounded without obstacles: full Gauss-Newton steps, as pink takes)
            g_min = float(g.min()) if len(g) else math.inf
            radius = max(shrink * max(o.tip_step, g_min), MIN_TIP_STEP)
            scale = min(1.0, radius / max(float(np.linalg.norm(b[:3])), 1e-12))
            try:
                dq = None
                if not len(viol):
                    # minimal weighted step that does the (step-limited) task exactly, as
                    # equality rows; if the inequalities make that infeasible, the damped
                    # least squares
                    dq = self._qp(o.qp_solver, W, np.zeros(nq), G, h, A, scale * b, lb, ub)
                    if dq is None or not np.all(np.isfinite(dq)):
                        dq = self._qp(o.qp_solver, P, c, G, h, lb=lb, ub=ub)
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


def solve_qp_scan(problem, options: ScanOptions, seed: int = 0):
    """The whole scan with :class:`QpIk`, certified (see :func:`run_scan`)."""
    return run_scan(problem, "qp", lambda p, o: QpIk(p, o.ik_options()), options, seed)


register_method(
    "qp",
    "scan",
    ScanOptions,
    solve_qp_scan,
    color="#e377c2",
    summary="differential IK with velocity dampers, QPs through qpsolvers",
)
