"""``nlp`` scan method: IPOPT over the joint angles, one scan point at a time.

The IK problem of :mod:`hrm_opt.methods.scan.ik` stated as a CasADi NLP, built once per
problem and solved for every scan point warm-started from the previous configuration.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from hrm_opt.constraints.ik_rows import CameraAxis, JointCone, TipTarget
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.scan.ik import IkBase, IkOptions, IkResult
from hrm_opt.methods.scan.runner import ScanOptions, run_scan

__all__ = ["NlpIk", "solve_nlp_scan"]


class NlpIk(IkBase):
    """IPOPT on the IK problem of the module docstring (built once, solved per point)."""

    def __init__(self, problem, options: IkOptions | None = None, **task):
        t_build = time.perf_counter()  # build_time_s: everything up to the first solve
        options = options or IkOptions()
        super().__init__(problem, options, **task)
        q, nodes = self._q, self._nodes
        nq = self.robot.nq
        target = ca.SX.sym("p", 3)
        axis = ca.SX.sym("a", 3)
        q_prev = ca.SX.sym("q_prev", nq)
        C, N, A = self._clear_params
        dq = q - q_prev
        f = ca.sum1(ca.DM(self.weights) * dq**2)
        # the rows are the constraint layer's, composed with the CasADi kinematics
        n_nodes = nodes.shape[0]
        rows = [(TipTarget(n_nodes), [nodes, target])]
        if self.orientation:
            rows.append((CameraAxis(n_nodes, self.L, options.axis_tolerance), [nodes, axis]))
        for j, (ia, ib) in enumerate(self.pairs):
            rows.append((JointCone(self.limits[j]), [q[ia], q[ib]]))
        g, lbg, ubg = [], [], []
        for row, args in rows:
            g.append(row.function(*args))
            lo, hi = row.bounds()
            lbg += lo.tolist()
            ubg += hi.tolist()
        # the clearance rows of IkBase (LinkClearance, PlaneClearance), >= 0
        g.append(self._clear_rows)
        lbg += [0.0] * self.n_clear
        ubg += [np.inf] * self.n_clear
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
                    "max_wall_time": float(options.point_time_limit),
                    "tol": 1e-8,
                    "constr_viol_tol": 1e-7,
                },
            },
        )
        self.build_time_s = time.perf_counter() - t_build

    def solve_once(self, target, axis, q_prev, q_start=None) -> IkResult:
        """One IPOPT solve from ``q_start`` (default ``q_prev``), the joint change measured
        from ``q_prev``."""
        t0 = time.perf_counter()
        target = np.asarray(target, dtype=float)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = np.asarray(q_prev if q_start is None else q_start, dtype=float).copy()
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
            if not self.meshes:  # nothing to re-linearise: one solve is the answer
                break
            if st.get("success", False) and moved < 1e-6:
                break
        return self.result(q, target, axis, iterations, t0, f"IPOPT: {status}")


def solve_nlp_scan(problem, options: ScanOptions, seed: int = 0):
    """The whole scan with :class:`NlpIk`, certified (see :func:`run_scan`)."""
    return run_scan(problem, "nlp", lambda p, o: NlpIk(p, o.ik_options()), options, seed)


register_method(
    "nlp",
    "scan",
    ScanOptions,
    solve_nlp_scan,
    color="#2ca02c",
    summary="optimisation IK: least weighted joint change, IPOPT through CasADi",
)
