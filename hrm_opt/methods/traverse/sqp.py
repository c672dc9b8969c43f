"""``sqp``: a trust-region sequential QP (TrajOpt style) on the same path problem.

At every iterate the constraints of :mod:`hrm_opt.methods.traverse.path_problem` - the very
same CasADi functions the ``nlp`` method hands to IPOPT - are linearised (the 3DSE clearance rows
through their per-sample pieces, see :class:`SqpSolver`), the objective gets the exact
Hessian of the Lagrangian (multipliers from the QP's duals, eigenvalues clipped to make
it positive definite), and the step is limited by a trust region ``|d|_inf <= Delta``.
The QP with the linearised rows is tried first; if it is infeasible, the elastic QP
with l1-penalised slacks::

    min_d   f + grad f' d + 1/2 d' H d + mu (sum s_eq+ + s_eq- + sum s_in)
    s.t.    g_eq + J_eq d = s_eq+ - s_eq-,    g_in + J_in d + s_in >= 0,    s >= 0

A step is accepted when the true l1 merit ``f + mu |violation|_1`` improves by at least
a tenth of what the model predicted (the merit ratio), after a second-order correction
against the Maratos effect; the trust region grows after good steps (ratio above 0.4)
and shrinks after rejected ones, and the penalty grows when the model cannot improve
an infeasible point. Each QP is solved through ``qpsolvers`` (OSQP by default, any
installed backend by name) with sparse matrices for the sparse backends. The nearby
obstacle sets and mesh linearisations are refreshed after every accepted step.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.options import as_options
from hrm_opt.methods.qp_settings import solver_settings
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.traverse.path_problem import (
    PathOptOptions,
    PathOptProblem,
    cached_solver,
    solve_path_problem,
)

__all__ = ["SqpOptions", "solve_sqp", "SqpSolver", "available_qp_solvers"]

log = logging.getLogger(__name__)


def available_qp_solvers() -> list[str]:
    """QP backends installed for ``qpsolvers``."""
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


@dataclass(frozen=True)
class SqpOptions(PathOptOptions):
    """Options of the ``sqp`` method (those of :class:`PathOptOptions` and these).

    Attributes
    ----------
    qp_solver : str
        ``qpsolvers`` backend. Default ``"osqp"``.
    trust_radius : float
        Initial trust region (inf-norm of the step) [m]. Default 0.02.
    min_trust_radius : float
        Stop when the trust region shrinks below this [m]. Default 1e-6.
    penalty : float
        Initial l1 penalty ``mu`` per metre of violation (every row is scaled to metres).
        Default 1.
    max_penalty : float
        Cap of the penalty. Default 1e6.
    feasibility_tol : float
        Largest violation accepted at the end (rows in their own units). Default 1e-6.
    step_tol : float
        Converged when the step is below this [m]. Default 1e-7.
    improve_tol : float
        Converged when feasible and four iterations improved the merit by less than this
        fraction. Default 1e-3.
    warm_start : str
        ``"geometric"`` (default) or ``"reference"``.
    """

    qp_solver: str = "osqp"
    trust_radius: float = 0.02
    min_trust_radius: float = 1e-6
    penalty: float = 1.0
    max_penalty: float = 1e6
    feasibility_tol: float = 1e-6
    step_tol: float = 1e-7
    improve_tol: float = 1e-3
    warm_start: str = "geometric"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.warm_start not in ("geometric", "reference"):
            raise BadInputError("must be 'geometric' or 'reference'", field="warm_start")


class SqpSolver:
    """Trust-region SQP for one :class:`PathOptProblem` (functions built once).

    The QP rows are the problem's link, bend and goal rows and, for every nearby
    (corner, obstacle) pair, the *pieces* of its 3DSE clearance row - the per-sample
    clearances whose soft minimum the NLP constrains. Each piece is linearised on its own
    (a soft minimum with a sharp knee is linear only over fractions of a millimetre), and
    bounded by the soft minimum's bias so that satisfying every piece satisfies the row.
    """

    def __init__(self, po: PathOptProblem):
        t0 = time.perf_counter()
        self.po = po
        # SX versions of the problem's functions: fast to evaluate
        self.f = po.f_fn.expand()
        self.grad_f = po.grad_f_fn.expand()
        # the base rows (link, bend, goal) and the pieces, as SX for fast evaluation
        self.g = po.base_fn.expand()
        self.jac_g = po.jac_base_fn.expand()
        self.hess_lag = po.hess_lag_base_fn.expand()
        nb = len(po.base_rows)
        eq = np.zeros(nb, dtype=bool)
        scale = np.ones(nb)
        pos = {r: i for i, r in enumerate(po.base_rows)}
        for grp in po.groups:
            if grp.name == "clearance":
                continue
            for r in range(grp.start, grp.stop):
                eq[pos[r]] = grp.equality
                # every row in metres: link rows (|d|^2/L^2 - 1) ~ 2 e / L, bend rows ~
                # angle, goal row ~ (tol^2 - e^2) / L^2; pieces are metres already
                scale[pos[r]] = 0.5 * po.L if grp.name == "link" else po.L
        self.eq = eq
        self.base = np.ones(nb, dtype=bool)
        self.scale = scale
        self.build_time_s = po.build_time_s + time.perf_counter() - t0

    def _rows(self, x, p, sel_g, active, jacobian=False):
        """Model rows at ``x`` (metres): equalities, inequalities (base rows then pieces).

        Returns ``(ge, gi, Je, Ji, n_base_ineq, piece_groups)``; the Jacobians are None
        unless asked for.
        """
        g = np.asarray(self.g(x, p)).reshape(-1) * self.scale
        v, Jv, grp, bias, idx = self.po.active_pieces(
            x, p, active, band=self.band, jacobian=jacobian
        )
        ge = g[sel_g & self.eq]
        gb = g[sel_g & ~self.eq]
        gi = np.concatenate([gb, v - bias])
        Je = Ji = None
        if jacobian:
            Jg = sp.csr_matrix(self.jac_g(x, p).sparse()).multiply(self.scale[:, None]).tocsr()
            Je = Jg[np.flatnonzero(sel_g & self.eq)]
            Ji = sp.vstack([Jg[np.flatnonzero(sel_g & ~self.eq)], Jv], format="csr")
        return ge, gi, Je, Ji, len(gb), idx

    def solve(self, x0, reference, options: SqpOptions) -> dict:
        import qpsolvers

        po = self.po
        self.band = 0.02 + 2 * options.trust_radius
        x = np.asarray(x0, dtype=float).copy()
        n = len(x)
        p = po.parameters(x, reference)
        active = po.active_rows(x)
        sel_g = self.base
        mu = float(options.penalty)
        delta = float(options.trust_radius)
        lbx, ubx = po.lbx, po.ubx
        n_qp, n_acc, qp_time = 0, 0, 0.0
        lam_g = np.zeros(len(self.eq))
        history: list[float] = []
        message = "iteration limit"
        converged = False
        it = 0
        rows = None  # cached model rows at x (from the accepted trial point)
        t_start = time.perf_counter()
        for it in range(options.max_iterations):
            if time.perf_counter() - t_start > options.time_limit:
                message = f"time limit of {options.time_limit:g} s reached"
                break
            if rows is None:
                rows = self._rows(x, p, sel_g, active, jacobian=True)
            f0 = float(self.f(x, p))
            merit, vmax = _l1(f0, rows[0], rows[1], mu)
            if not history or history[-1] != merit:
                history.append(merit)  # one entry per accepted step
            # TrajOpt-style stop: feasible and the merit no longer improves meaningfully
            if (
                vmax <= options.feasibility_tol
                and len(history) > 4
                and history[-5] - merit <= options.improve_tol * max(1.0, abs(merit))
            ):
                converged = True
                message = "converged (merit stalled)"
                break
            gf = np.asarray(self.grad_f(x, p)).reshape(-1)
            # exact Hessian of the Lagrangian, convexified (eigenvalues clipped)
            Hd = np.asarray(self.hess_lag(x, p, lam_g))
            Hd = 0.5 * (Hd + Hd.T)
            w, V = np.linalg.eigh(Hd)
            w = np.maximum(w, 1e-6 * max(1.0, float(np.abs(w).max())))
            H = sp.csc_matrix((V * w) @ V.T)
            ge, gi, Je, Ji, n_base, _ = rows
            ne, ni = len(ge), len(gi)
            lb_d = np.maximum(-delta, lbx - x)
            ub_d = np.minimum(delta, ubx - x)
            t_qp = time.perf_counter()
            # the plain QP first (linearised rows enforced); if it is infeasible, the
            # elastic QP with l1-penalised slacks z = (d, s_eq+, s_eq-, s_in)
            sol, elastic = None, False
            for elastic in (False, True):
                if elastic:
                    k = 2 * ne + ni
                    P = sp.block_diag([H, 1e-6 * sp.identity(k)], format="csc")
                    q = np.concatenate([gf, np.full(k, mu)])
                    A = sp.hstack(
                        [Je, -sp.identity(ne), sp.identity(ne), sp.csc_matrix((ne, ni))],
                        format="csc",
                    )
                    G = sp.hstack(
                        [-Ji, sp.csc_matrix((ni, 2 * ne)), -sp.identity(ni)], format="csc"
                    )
                    lb = np.concatenate([lb_d, np.zeros(k)])
                    ub = np.concatenate([ub_d, np.full(k, np.inf)])
                else:
                    P, q, A, G, lb, ub = H, gf, sp.csc_matrix(Je), -Ji, lb_d, ub_d
                P, A, G = (sp.csc_matrix(M) for M in (P, A, G))
                if options.qp_solver in qpsolvers.dense_solvers:
                    P, A, G = (M.toarray() for M in (P, A, G))
                problem = qpsolvers.Problem(
                    P, q, G if ni else None, gi if ni else None, A if ne else None,
                    -ge if ne else None, lb, ub,
                )  # fmt: skip
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # statuses are checked below
                        sol = qpsolvers.solve_problem(
                            problem, solver=options.qp_solver, **solver_settings(options.qp_solver)
                        )
                except Exception as exc:  # backend failure: a result, not a crash
                    qp_time += time.perf_counter() - t_qp
                    return self._out(
                        x, p, active, it, n_qp, n_acc, qp_time, f"QP solver error: {exc}"
                    )
                n_qp += 1
                if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
                    break
            qp_time += time.perf_counter() - t_qp
            # an inaccurate elastic solution is still a candidate step: the merit decides
            z = sol.x if sol is not None and sol.x is not None else None
            if z is None or not np.all(np.isfinite(z)):
                delta *= 0.25
                if delta < options.min_trust_radius:
                    message = "QP failed at the smallest trust region"
                    break
                continue
            d = z[:n]
            lin_e = ge + Je @ d
            lin_i = gi + Ji @ d
            model = (
                f0
                + gf @ d
                + 0.5 * d @ (H @ d)
                + mu * (np.abs(lin_e).sum() + np.maximum(-lin_i, 0.0).sum())
            )
            pred = merit - model
            x_new = x + d
            if not np.all(np.isfinite(x_new)):
                return self._out(
                    x, p, active, it, n_qp, n_acc, qp_time, "NaN in the iterate", nan=True
                )
            # rows at x + d (re-selected: pieces entering the band count too)
            rows_new = self._rows(x_new, p, sel_g, active, jacobian=True)
            ge_n, gi_n, _, Ji_n, _, _ = rows_new
            merit_new, _ = _l1(float(self.f(x_new, p)), ge_n, gi_n, mu)
            # second-order correction against the Maratos effect: a least-squares step
            # back onto the equalities and the violated inequalities at x + d
            bad_i = gi_n < 0
            soc = "-"
            if ne or np.any(bad_i):
                Jb = sp.vstack([Je, Ji_n[np.flatnonzero(bad_i)]]).toarray()
                rhs = -np.concatenate([ge_n, gi_n[bad_i]])
                d_c = np.linalg.lstsq(Jb, rhs, rcond=None)[0]
                soc = f"rej{np.abs(d_c).max():.2g}"
                if np.all(np.isfinite(d_c)) and np.abs(d + d_c).max() <= 1.5 * delta:
                    x_soc = x_new + d_c
                    rows_soc = self._rows(x_soc, p, sel_g, active, jacobian=True)
                    merit_soc, _ = _l1(float(self.f(x_soc, p)), rows_soc[0], rows_soc[1], mu)
                    soc = f"no{merit_soc - merit_new:.2g}"
                    if merit_soc < merit_new:
                        x_new, merit_new, rows_new = x_soc, merit_soc, rows_soc
                        soc = "yes"
            actual = merit - merit_new
            step = float(np.abs(d).max())
            log.debug(
                "sqp it %d merit %.6g viol %.3g pred %.3g act %.3g delta %.3g step %.3g "
                "mu %g rows %d soc %s",
                it, merit, vmax, pred, actual, delta, step, mu, ni, soc,
            )  # fmt: skip
            if pred <= 1e-12 or step < options.step_tol:
                # the model cannot improve: converged for this penalty
                if vmax <= options.feasibility_tol:
                    converged = True
                    message = "converged"
                    break
                if mu >= options.max_penalty:
                    message = "stuck infeasible at the largest penalty"
                    break
                mu = min(mu * 10.0, options.max_penalty)
                continue
            ratio = actual / pred
            if ratio > 0.1:
                x = x_new
                rows = rows_new
                n_acc += 1
                if ratio > 0.4:
                    delta = min(delta * 2.0, 0.2)
                # QP duals -> multipliers of the rows (f - lam' g, scaled rows unscaled)
                lam_g = np.zeros(len(self.eq))
                if ne and sol.y is not None:
                    rows_e = np.flatnonzero(sel_g & self.eq)
                    lam_g[rows_e] = -np.asarray(sol.y) * self.scale[rows_e]
                if ni and sol.z is not None:
                    zi = np.asarray(sol.z)
                    rows_gi = np.flatnonzero(sel_g & ~self.eq)
                    lam_g[rows_gi] = zi[:n_base] * self.scale[rows_gi]
                # refresh nearby sets, linearisations and the rows in the model
                active = po.active_rows(x) | active
                p_new = po.parameters(x, reference)
                if not np.array_equal(p_new, p) or not np.array_equal(self.base & active, sel_g):
                    rows = None  # the model rows change with the parameters
                p = p_new
                sel_g = self.base
            else:
                delta *= 0.5
                if delta < options.min_trust_radius:
                    _, vmax = _l1(f0, rows[0], rows[1], mu)
                    if vmax <= options.feasibility_tol:
                        converged = True
                        message = "converged (trust region)"
                    else:
                        message = "trust region collapsed while infeasible"
                    break
        out = self._out(x, p, active, it + 1, n_qp, n_acc, qp_time, message)
        out["converged"] = converged
        out["penalty"] = mu
        return out

    def _out(self, x, p, active, it, n_qp, n_acc, qp_time, message, nan=False):
        return {
            "x": x,
            "p": p,
            "active": active,
            "iterations": it,
            "qp_count": n_qp,
            "accepted": n_acc,
            "qp_time_s": qp_time,
            "message": message,
            "statuses": [message],
            "nan": nan,
            "converged": False,
        }


def _l1(f: float, ge: np.ndarray, gi: np.ndarray, mu: float) -> tuple[float, float]:
    """l1 merit ``f + mu |violation|_1`` and the largest violation."""
    viol = np.concatenate([np.abs(ge), np.maximum(-gi, 0.0)])
    vmax = float(viol.max()) if len(viol) else 0.0
    return f + mu * float(viol.sum()), vmax


def get_solver(problem, initial, options: SqpOptions) -> tuple[SqpSolver, bool]:
    """The cached solver for ``(problem, k, path options)``."""

    def build():
        return SqpSolver(PathOptProblem(problem, initial, options.path_options()))

    return cached_solver("sqp", problem, initial, options.path_options(), build)


def solve_sqp(problem, options=None, seed: int = 0) -> PathPlan:
    """Solve the path optimisation by trust-region SQP; see the module docstring."""
    opts = as_options(SqpOptions, options, "methods.sqp")
    if opts.qp_solver not in available_qp_solvers():
        raise BadInputError(
            f"unknown or not installed QP solver {opts.qp_solver!r}; available: "
            f"{', '.join(available_qp_solvers())}",
            field="methods.sqp.qp_solver",
        )
    return solve_path_problem(
        problem, opts, seed, get_solver, "SQP", lambda out, ts: _stats(out, ts, opts)
    )


def _stats(out: dict, t_solve: float, opts: SqpOptions) -> dict:
    return {
        "solver": f"sqp/{opts.qp_solver}",
        "solver_status": out["message"],
        "iterations": out["iterations"],
        "qp_count": out["qp_count"],
        "accepted_steps": out["accepted"],
        "solver_time_s": out["qp_time_s"],
        "python_time_s": max(0.0, t_solve - out["qp_time_s"]),
        "penalty": out.get("penalty"),
    }


register_method(
    "sqp",
    "traverse",
    SqpOptions,
    solve_sqp,
    color="#ff7f0e",
    summary="the same path problem by trust-region SQP, QPs through qpsolvers",
)
