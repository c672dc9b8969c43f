"""``sqp``: a trust-region sequential QP (TrajOpt style) on the same path problem.

At every iterate the constraints of :mod:`hrm_opt.methods.traverse.path_problem` - the very
same CasADi functions the ``nlp`` method hands to IPOPT - are linearised (the 3DSE clearance rows
through their per-sample pieces, see :class:`SqpSolver`), the objective gets the exact
Hessian of the Lagrangian (multipliers from the QP's duals, eigenvalues clipped to make
it positive definite), and the step is limited by a trust region ``|d|_inf <= Delta``.
The QP with the linearised rows is tried first (skipped when one row alone cannot be met
inside the trust region); if it is infeasible, the elastic QP with l1-penalised slacks on
the equalities and on the inequalities violated at the iterate (the set ``V``)::

    min_d   f + grad f' d + 1/2 d' H d + mu (sum s_eq+ + s_eq- + sum_V s_in)
    s.t.    g_eq + J_eq d = s_eq+ - s_eq-,    g_V + J_V d + s_in >= 0,
            g_in + J_in d >= 0 (the rows that hold at the iterate),    s >= 0

which ``d = 0`` satisfies, so it is feasible; a slack on a row that already holds would
only let the QP trade that row's feasibility for the others', and makes the QP several
times larger (one column per row instead of one per violated row).

A step is accepted when the true l1 merit ``f + mu |violation|_1`` improves by at least
a tenth of what the model predicted (the merit ratio), after a second-order correction
against the Maratos effect; the trust region grows after good steps (ratio above 0.4)
and shrinks after rejected ones, and the penalty grows when the model cannot improve
an infeasible point. The nearby obstacle sets and mesh linearisations are refreshed
after every accepted step.

Each QP goes through ``qpsolvers``. With the default ``qp_solver="auto"`` the ordinary QPs
go to DAQP (a dense active-set solver) and the elastic ones to PIQP (a proximal
interior-point solver): the fastest backends, without failures, on this solver's own QPs
(25-ish variables, hundreds of rows a quarter dense; the elastic ones up to a few hundred
slack columns; the figures are in :mod:`hrm_opt.methods.qp_settings`). A named
``qp_solver`` solves every QP, the elastic ones too (the user's choice is the backend, not
a part of it), unless ``elastic_qp_solver`` names another backend for those. Each backend
gets the settings, the matrix format and the warm start (the previous step, for the
backends whose ``qpsolvers`` interface takes one) of :mod:`hrm_opt.methods.qp_settings`.
The CasADi functions of the objective and the base rows are evaluated through
:class:`~hrm_opt.constraints.numeric.Evaluator` (bound buffers instead of ``DM``
conversions), the QPs are assembled from dense numpy blocks, and the pieces' Jacobian at a
trial point is evaluated only when a violated piece needs it for the correction.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np

from hrm_opt.constraints.numeric import Evaluator
from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.deadline import current_deadline
from hrm_opt.methods.options import as_options
from hrm_opt.methods.qp_settings import (
    needs_finite_bounds,
    prefers_dense,
    solver_settings,
    uses_warm_start,
)
from hrm_opt.methods.registry import register_method
from hrm_opt.methods.traverse.path_problem import (
    WARM_STARTS,
    PathOptOptions,
    PathOptProblem,
    cached_solver,
    prebuild_path_problem,
    solve_path_problem,
)
from hrm_opt.ranges import option

__all__ = [
    "SqpOptions",
    "solve_sqp",
    "SqpSolver",
    "available_qp_solvers",
    "resolve_qp_solvers",
    "AUTO_ORDINARY",
    "AUTO_ELASTIC",
]

log = logging.getLogger(__name__)

#: ``qp_solver="auto"``: the first installed of these solves the ordinary QPs ...
AUTO_ORDINARY = ("daqp", "quadprog", "piqp", "clarabel", "proxqp", "osqp")
#: ... and the first installed of these the elastic QPs (measured on the SQP's own QPs)
AUTO_ELASTIC = ("piqp", "clarabel", "daqp", "quadprog", "proxqp", "osqp")

#: Quadratic regularisation of the slacks in the elastic QP (strictly convex for every
#: backend) [1/m^2 relative to the l1 penalty per metre].
SLACK_REGULARISATION = 1e-6
#: A row counts as violated at the iterate, and gets a slack, below this value [m].
SLACK_THRESHOLD = 1e-9


def available_qp_solvers() -> list[str]:
    """QP backends installed for ``qpsolvers``."""
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


def _check_backend(name: str, field: str, installed: list[str]) -> None:
    if name not in installed:
        raise BadInputError(
            f"unknown or not installed QP solver {name!r}; available: auto, {', '.join(installed)}",
            field=field,
        )


def resolve_qp_solvers(options: SqpOptions) -> tuple[str, str]:
    """The ``(ordinary, elastic)`` QP backends of ``options``.

    ``"auto"`` for ``qp_solver`` takes the first installed of :data:`AUTO_ORDINARY`;
    ``"auto"`` for ``elastic_qp_solver`` takes the first installed of
    :data:`AUTO_ELASTIC` when ``qp_solver`` is ``"auto"`` too, and ``qp_solver``'s
    backend otherwise.

    Parameters
    ----------
    options : SqpOptions

    Returns
    -------
    tuple of str
        ``qpsolvers`` names of the backends of the ordinary and of the elastic QPs.

    Raises
    ------
    BadInputError
        A named backend is unknown or not installed (the message lists the installed
        ones), or ``"auto"`` finds none of its candidates.
    """
    installed = available_qp_solvers()
    if options.qp_solver == "auto":
        ordinary = next((s for s in AUTO_ORDINARY if s in installed), None)
        if ordinary is None:
            raise BadInputError(
                f"qp_solver 'auto' needs one of {', '.join(AUTO_ORDINARY)}; installed: "
                f"{', '.join(installed) or 'none'}",
                field="methods.sqp.qp_solver",
            )
    else:
        _check_backend(options.qp_solver, "methods.sqp.qp_solver", installed)
        ordinary = options.qp_solver
    if options.elastic_qp_solver != "auto":
        _check_backend(options.elastic_qp_solver, "methods.sqp.elastic_qp_solver", installed)
        elastic = options.elastic_qp_solver
    elif options.qp_solver == "auto":
        elastic = next((s for s in AUTO_ELASTIC if s in installed), ordinary)
    else:
        elastic = ordinary
    return ordinary, elastic


@dataclass(frozen=True)
class SqpOptions(PathOptOptions):
    """Options of the ``sqp`` method (those of :class:`PathOptOptions` and these).

    Attributes
    ----------
    qp_solver : str
        ``qpsolvers`` backend of the QPs, or ``"auto"`` (default): DAQP for the ordinary
        QPs and PIQP for the elastic ones (the fastest on the SQP's own QPs; the next
        installed of :data:`AUTO_ORDINARY` / :data:`AUTO_ELASTIC` if one is missing).
        A named backend solves the elastic QPs too, unless ``elastic_qp_solver`` names
        another.
    elastic_qp_solver : str
        ``qpsolvers`` backend of the elastic QPs, or ``"auto"`` (default): PIQP when
        ``qp_solver`` is ``"auto"``, else ``qp_solver``'s backend.
    trust_radius : float
        Initial trust region (inf-norm of the step) [m]. Default 0.02; range (0, 1] m.
    min_trust_radius : float
        Stop when the trust region shrinks below this [m]. Default 1e-6; range
        (0, 0.1] m, at most ``trust_radius``.
    penalty : float
        Initial l1 penalty ``mu`` per metre of violation (every row is scaled to metres).
        Default 1; range (0, 1e+12], at most ``max_penalty``.
    max_penalty : float
        Cap of the penalty. Default 1e6; range (0, 1e+12].
    feasibility_tol : float
        Largest violation accepted at the end (rows in their own units). Default 1e-6;
        range (0, 0.01].
    step_tol : float
        Converged when the step is below this [m]. Default 1e-7; range (0, 0.1] m.
    improve_tol : float
        Converged when feasible and four iterations improved the merit by less than this
        fraction. Default 1e-3; range (0, 1].
    warm_start : str
        ``"geometric"`` (default) or ``"reference"``; one of: geometric, reference.
    """

    qp_solver: str = option("auto")
    elastic_qp_solver: str = option("auto")
    trust_radius: float = option(0.02, gt=0.0, le=1.0, unit="m")
    min_trust_radius: float = option(1e-6, gt=0.0, le=0.1, unit="m")
    penalty: float = option(1.0, gt=0.0, le=1e12)
    max_penalty: float = option(1e6, gt=0.0, le=1e12)
    feasibility_tol: float = option(1e-6, gt=0.0, le=0.01)
    step_tol: float = option(1e-7, gt=0.0, le=0.1, unit="m")
    improve_tol: float = option(1e-3, gt=0.0, le=1.0)
    warm_start: str = option("geometric", choices=WARM_STARTS)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_trust_radius > self.trust_radius:
            raise BadInputError(
                f"must be at most trust_radius ({self.trust_radius:g} m), got "
                f"{self.min_trust_radius:g}",
                field="min_trust_radius",
            )
        if self.penalty > self.max_penalty:
            raise BadInputError(
                f"must be at most max_penalty ({self.max_penalty:g}), got {self.penalty:g}",
                field="penalty",
            )


def _numeric(fn) -> Evaluator:
    """Buffer evaluator of a problem function, expanded to SX, with dense outputs."""
    import casadi as ca

    try:
        fn = fn.expand()
    except RuntimeError:  # not expandable: evaluated as it is
        pass
    args = [ca.SX.sym(fn.name_in(i), fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
    res = fn.call(args)
    return Evaluator(ca.Function(f"{fn.name()}_dense", args, [ca.densify(r) for r in res]))


class _Rows:
    """The model rows at one point, in metres: equalities ``ge``, inequalities ``gi``
    (the base rows, then the pieces), their dense Jacobians ``Je``, ``Ji``.

    ``Ji`` is None until the pieces' Jacobian is evaluated (``Je`` and the base rows of
    ``Ji`` are always there, in ``Je`` and ``Jb``); ``n_base`` is the number of base
    inequality rows at the top of ``gi``."""

    __slots__ = ("ge", "gi", "Je", "Jb", "Ji", "n_base")

    def __init__(self, ge, gi, Je, Jb, Ji, n_base):
        self.ge, self.gi, self.Je, self.Jb, self.Ji, self.n_base = ge, gi, Je, Jb, Ji, n_base


class SqpSolver:
    """Trust-region SQP for one :class:`PathOptProblem` (functions built once).

    The QP rows are the problem's link, bend and goal rows and, for every nearby
    (corner, obstacle) pair, the *pieces* of its 3DSE clearance row - the per-sample
    clearances whose soft minimum the NLP constrains. Each piece is linearised on its own
    (a soft minimum with a sharp knee is linear only over fractions of a millimetre), and
    bounded by the soft minimum's bias so that satisfying every piece satisfies the row.

    Parameters
    ----------
    po : PathOptProblem
    """

    def __init__(self, po: PathOptProblem):
        t0 = time.perf_counter()
        self.po = po
        # buffer evaluators of the SX versions of the problem's small functions
        self.f = _numeric(po.f_fn)
        self.grad_f = _numeric(po.grad_f_fn)
        self.g = _numeric(po.base_fn)
        self.jac_g = _numeric(po.jac_base_fn)
        self.hess_lag = _numeric(po.hess_lag_base_fn)
        base_rows = np.asarray(po.base_rows, dtype=int)
        eq = np.zeros(len(base_rows), dtype=bool)
        scale = np.ones(len(base_rows))
        pos = np.full(po.n_g, -1)
        pos[base_rows] = np.arange(len(base_rows))  # row of the problem -> base row
        for grp in po.groups:
            if grp.name == "clearance":
                continue
            at = pos[grp.start : grp.stop]
            eq[at] = grp.equality
            # every row in metres: link rows (|d|^2/L^2 - 1) ~ 2 e / L, bend rows ~
            # angle, goal row ~ (tol^2 - e^2) / L^2; pieces are metres already
            scale[at] = 0.5 * po.L if grp.name == "link" else po.L
        self.eq = eq
        self.rows_eq = np.flatnonzero(eq)
        self.rows_in = np.flatnonzero(~eq)
        self._free = slice(None)  # the free columns of x (all but a window's fixed ones)
        self.scale = scale
        self.band = np.inf
        self.build_time_s = po.build_time_s + time.perf_counter() - t0

    def _rows(self, x, p, active, jacobian: bool = False) -> _Rows:
        """Model rows at ``x``; the pieces' Jacobian only when asked for (the base
        rows' comes with them: a buffer evaluation, microseconds)."""
        g = self.g(x, p)[0] * self.scale
        Jg = self.jac_g(x, p)[0] * self.scale[:, None]
        v, Jv, _, bias, _ = self.po.active_pieces(x, p, active, band=self.band, jacobian=jacobian)
        gb = g[self.rows_in]
        Jb = Jg[self.rows_in]
        Ji = np.vstack([Jb, Jv.toarray()]) if jacobian else None
        return _Rows(g[self.rows_eq], np.concatenate([gb, v - bias]), Jg[self.rows_eq], Jb, Ji,
                     len(gb))  # fmt: skip

    def _with_jacobian(self, rows: _Rows, x, p, active) -> _Rows:
        """``rows`` with the pieces' Jacobian (evaluated again at ``x`` if missing)."""
        return rows if rows.Ji is not None else self._rows(x, p, active, jacobian=True)

    def solve(self, x0, reference, options: SqpOptions, resume: dict | None = None) -> dict:
        """Run the SQP from ``x0``.

        Parameters
        ----------
        x0 : (n,) array
            Initial decision vector (free nodes [m], then the goal fraction).
        reference : NodePath
            The reference the deviation term and the parameters follow.
        options : SqpOptions
        resume : dict, optional
            :attr:`last_state` of an earlier solve to go on from (its penalty ``mu``,
            trust radius ``delta`` and multipliers ``lam_g``), e.g. after a caller's time
            cap stopped it; default: start afresh from the options.

        Returns
        -------
        dict
            ``x``, ``p``, ``active``, ``iterations``, ``qp_count``, ``elastic_qp_count``,
            ``accepted``, ``qp_time_s`` [s], ``message``, ``converged``, ``penalty``,
            ``qp_solvers`` (the ordinary and the elastic backend).
        """
        po = self.po
        ordinary, elastic_name = resolve_qp_solvers(options)
        self.band = 0.02 + 2 * options.trust_radius
        x = np.asarray(x0, dtype=float).copy()
        n = len(x)
        # a window (PathOptProblem.set_window): the QPs are over the free columns only,
        # and the rows that touch none of them are left out
        keep = np.ones(len(self.eq), dtype=bool) if po.base_keep is None else po.base_keep
        self.rows_eq = np.flatnonzero(self.eq & keep)
        self.rows_in = np.flatnonzero(~self.eq & keep)
        F = np.flatnonzero(po.lbx < po.ubx)
        self._free = F = slice(None) if len(F) == n else F
        if not isinstance(F, slice):  # a window's fixed variables hold their values
            x = np.clip(x, po.lbx, po.ubx)
        self.last_x = x
        p = po.parameters(x, reference)
        active = po.active_rows(x)
        mu = float(options.penalty)
        delta = float(options.trust_radius)
        lbx, ubx = po.lbx, po.ubx
        counts = {"qp": 0, "elastic": 0, "accepted": 0}
        qp_time = 0.0
        lam_g = np.zeros(len(self.eq))
        if resume is not None:
            mu, delta, lam_g = resume["mu"], resume["delta"], np.array(resume["lam_g"])
        history: list[float] = []
        message = "iteration limit"
        converged = False
        it = 0
        rows: _Rows | None = None  # model rows at x, with the Jacobians
        d_prev = None  # the last QP's step: the warm start of the next QP
        deadline = current_deadline()  # the run's budget (time_limit), every step
        for it in range(options.max_iterations):
            #: where the solve stands, for a caller that stops it and goes on later
            self.last_state = {"mu": mu, "delta": delta, "lam_g": lam_g, "iterations": it}
            deadline.check(f"solving with SQP (step {it + 1})")
            if rows is None:
                rows = self._rows(x, p, active, jacobian=True)
            f0 = float(self.f(x, p)[0][0])
            merit, vmax = _l1(f0, rows.ge, rows.gi, mu)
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
            gf = self.grad_f(x, p)[0]
            # exact Hessian of the Lagrangian, convexified (eigenvalues clipped)
            Hd = self.hess_lag(x, p, lam_g)[0]
            w, V = np.linalg.eigh(0.5 * (Hd + Hd.T))
            w = np.maximum(w, 1e-6 * max(1.0, float(np.abs(w).max())))
            H = (V * w) @ V.T
            H = 0.5 * (H + H.T)
            ge, gi, Je, Ji = rows.ge, rows.gi, rows.Je, rows.Ji
            ne, ni = len(ge), len(gi)
            lb_d = np.maximum(-delta, lbx - x)
            ub_d = np.minimum(delta, ubx - x)
            init = None if d_prev is None else np.clip(d_prev, lb_d, ub_d)
            # the QP over the free columns (all of them outside a window)
            Hq = H if isinstance(F, slice) else H[np.ix_(F, F)]
            gq = gf[F]
            Jeq, Jiq = Je[:, F], Ji[:, F]
            lbq, ubq = lb_d[F], ub_d[F]
            initq = None if init is None else init[F]
            rows_q = _Rows(ge, gi, Jeq, None, Jiq, rows.n_base)
            t_qp = time.perf_counter()
            # the plain QP first (linearised rows enforced) unless one row alone cannot be
            # met in the trust region; if it has no solution, the elastic QP
            sol, is_elastic, err = None, False, None
            tries = (True,) if _surely_infeasible(ge, gi, Jeq, Jiq, lbq, ubq) else (False, True)
            for is_elastic in tries:
                try:
                    if is_elastic:
                        sol = _elastic_qp(elastic_name, Hq, gq, rows_q, lbq, ubq, mu, initq)
                    else:
                        sol = _solve_qp(ordinary, Hq, gq, -Jiq, gi, Jeq, -ge, lbq, ubq, initq)
                except Exception as exc:  # backend failure: a result, not a crash
                    err = exc
                    break
                counts["qp"] += 1
                counts["elastic"] += is_elastic
                if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
                    break
            qp_time += time.perf_counter() - t_qp
            if err is not None:
                return self._out(x, p, active, it, counts, qp_time, f"QP solver error: {err}")
            # an inaccurate elastic solution is still a candidate step: the merit decides
            z = None
            if sol is not None and sol.x is not None and np.all(np.isfinite(sol.x)):
                z = np.asarray(sol.x)
            if z is None:
                delta *= 0.25
                if delta < options.min_trust_radius:
                    message = "QP failed at the smallest trust region"
                    break
                continue
            d = np.zeros(n)
            d[F] = z[: len(gq)]
            d_prev = d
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
                return self._out(x, p, active, it, counts, qp_time, "NaN in the iterate", nan=True)
            step = float(np.abs(d).max())
            if pred <= 1e-12 or step < options.step_tol:
                # the model cannot improve: converged for this penalty (the trial point
                # would not be looked at, so it is not evaluated)
                log.debug(
                    "sqp it %d merit %.6g viol %.3g pred %.3g delta %.3g step %.3g mu %g "
                    "rows %d elastic %s: no model decrease",
                    it, merit, vmax, pred, delta, step, mu, ni, is_elastic,
                )  # fmt: skip
                if vmax <= options.feasibility_tol:
                    converged = True
                    message = "converged"
                    break
                if mu >= options.max_penalty:
                    message = "stuck infeasible at the largest penalty"
                    break
                mu = min(mu * 10.0, options.max_penalty)
                continue
            x_new, merit_new, rows_new, soc = self._trial(x_new, d, p, active, rows, mu, delta)
            actual = merit - merit_new
            log.debug(
                "sqp it %d merit %.6g viol %.3g pred %.3g act %.3g delta %.3g step %.3g "
                "mu %g rows %d soc %s elastic %s",
                it, merit, vmax, pred, actual, delta, step, mu, ni, soc, is_elastic,
            )  # fmt: skip
            ratio = actual / pred
            if ratio > 0.1:
                x = self.last_x = x_new  # (the iterate so far, for a caller's time cap)
                counts["accepted"] += 1
                if ratio > 0.4:
                    delta = min(delta * 2.0, 0.2)
                # QP duals -> multipliers of the rows (f - lam' g, scaled rows unscaled)
                lam_g = np.zeros(len(self.eq))
                if ne and sol.y is not None:
                    lam_g[self.rows_eq] = -np.asarray(sol.y)[:ne] * self.scale[self.rows_eq]
                if ni and sol.z is not None:
                    zi = np.asarray(sol.z)[: rows.n_base]
                    lam_g[self.rows_in] = zi * self.scale[self.rows_in]
                # refresh nearby sets, linearisations and the rows in the model
                active_new = po.active_rows(x) | active
                p_new = po.parameters(x, reference)
                same = np.array_equal(p_new, p) and np.array_equal(active_new, active)
                rows = self._with_jacobian(rows_new, x, p, active) if same else None
                p, active = p_new, active_new
            else:
                delta *= 0.5
                if delta < options.min_trust_radius:
                    if vmax <= options.feasibility_tol:
                        converged = True
                        message = "converged (trust region)"
                    else:
                        message = "trust region collapsed while infeasible"
                    break
        out = self._out(x, p, active, it + 1, counts, qp_time, message)
        out["converged"] = converged
        out["penalty"] = mu
        out["qp_solvers"] = (ordinary, elastic_name)
        return out

    def _trial(self, x_new, d, p, active, rows: _Rows, mu, delta):
        """The merit at the trial point ``x_new = x + d`` (its rows re-selected: pieces
        entering the band count too), after the second-order correction against the
        Maratos effect: a least-squares step back onto the equalities (Jacobian at
        ``x``) and the inequalities violated at ``x_new`` (their Jacobian there), taken
        when it lowers the merit.

        Returns
        -------
        tuple
            ``(point, merit, rows, soc)``: the better of the trial and the corrected
            point, its merit and rows, and what the correction did (for the log).
        """
        po = self.po
        rows_new = self._rows(x_new, p, active)
        merit_new, _ = _l1(float(self.f(x_new, p)[0][0]), rows_new.ge, rows_new.gi, mu)
        nb = rows_new.n_base
        bad_b = rows_new.gi[:nb] < 0
        bad_p = rows_new.gi[nb:] < 0
        if not (len(rows.ge) or np.any(bad_b) or np.any(bad_p)):
            return x_new, merit_new, rows_new, "-"
        if np.any(bad_p):  # the violated pieces' Jacobian, only then evaluated
            rows_new = self._with_jacobian(rows_new, x_new, p, active)
            J_bad = rows_new.Ji[np.concatenate([bad_b, bad_p])]
        else:
            J_bad = rows_new.Jb[bad_b]
        rhs = -np.concatenate([rows_new.ge, rows_new.gi[:nb][bad_b], rows_new.gi[nb:][bad_p]])
        F = self._free
        d_c = np.zeros(len(x_new))
        d_c[F] = np.linalg.lstsq(np.vstack([rows.Je, J_bad])[:, F], rhs, rcond=None)[0]
        soc = f"rej{np.abs(d_c).max():.2g}"
        if np.all(np.isfinite(d_c)) and np.abs(d + d_c).max() <= 1.5 * delta:
            x_soc = np.clip(x_new + d_c, po.lbx, po.ubx)
            rows_soc = self._rows(x_soc, p, active)
            merit_soc, _ = _l1(float(self.f(x_soc, p)[0][0]), rows_soc.ge, rows_soc.gi, mu)
            soc = f"no{merit_soc - merit_new:.2g}"
            if merit_soc < merit_new:
                return x_soc, merit_soc, rows_soc, "yes"
        return x_new, merit_new, rows_new, soc

    def _out(self, x, p, active, it, counts, qp_time, message, nan=False):
        return {
            "x": x,
            "p": p,
            "active": active,
            "iterations": it,
            "qp_count": counts["qp"],
            "elastic_qp_count": counts["elastic"],
            "accepted": counts["accepted"],
            "qp_time_s": qp_time,
            "message": message,
            "statuses": [message],
            "nan": nan,
            "converged": False,
        }


def _surely_infeasible(ge, gi, Je, Ji, lb, ub) -> bool:
    """True when one linearised row alone cannot be met by any step in ``[lb, ub]``
    (the plain QP is then infeasible: no need to ask a backend)."""
    hi_i = gi + np.maximum(Ji * lb, Ji * ub).sum(axis=1)
    if np.any(hi_i < 0):
        return True
    lo_e = ge + np.minimum(Je * lb, Je * ub).sum(axis=1)
    hi_e = ge + np.maximum(Je * lb, Je * ub).sum(axis=1)
    return bool(np.any(lo_e > 0) or np.any(hi_e < 0))


def _elastic_qp(name, H, gf, rows: _Rows, lb_d, ub_d, mu, init):
    """Solve the elastic QP in ``z = (d, s_eq+, s_eq-, s_V)``: slacks on the equalities and
    on the inequalities violated at the iterate (below :data:`SLACK_THRESHOLD`); every
    other row holds at ``d = 0``, so ``z = 0`` plus the violations is feasible."""
    import scipy.sparse as sp

    ge, gi, Je, Ji = rows.ge, rows.gi, rows.Je, rows.Ji
    n, ne, ni = len(gf), len(ge), len(gi)
    viol = np.flatnonzero(gi < SLACK_THRESHOLD)
    nv = len(viol)
    k = 2 * ne + nv
    m = n + k
    ar_e, ar_v = np.arange(ne), np.arange(nv)
    q = np.concatenate([gf, np.full(k, mu)])
    lb = np.concatenate([lb_d, np.zeros(k)])
    ub = np.concatenate([ub_d, np.full(k, np.inf)])
    if needs_finite_bounds(name):
        # a bound no slack can reach: the largest violation of its row in the box
        w = np.maximum(np.abs(lb_d), np.abs(ub_d))
        reach_e = np.abs(ge) + np.abs(Je) @ w + 1.0
        reach_v = np.maximum(-gi[viol], 0.0) + np.abs(Ji[viol]) @ w + 1.0
        ub[n:] = np.concatenate([reach_e, reach_e, reach_v])
    nnz = np.count_nonzero(Ji) + np.count_nonzero(Je) + 2 * ne + nv
    dense = prefers_dense(name, nnz / max(1, (ne + ni) * m))
    if dense:
        P = np.zeros((m, m))
        P[:n, :n] = H
        P[np.arange(n, m), np.arange(n, m)] = SLACK_REGULARISATION
        A = np.zeros((ne, m))
        A[:, :n] = Je
        A[ar_e, n + ar_e] = -1.0
        A[ar_e, n + ne + ar_e] = 1.0
        G = np.zeros((ni, m))
        G[:, :n] = -Ji
        G[viol, n + 2 * ne + ar_v] = -1.0
    else:
        P = sp.block_diag([sp.csc_matrix(H), SLACK_REGULARISATION * sp.identity(k)],
                          format="csc")  # fmt: skip
        eye = sp.identity(ne, format="csc")
        A = sp.hstack([sp.csc_matrix(Je), -eye, eye, sp.csc_matrix((ne, nv))], format="csc")
        S = sp.csc_matrix((-np.ones(nv), (viol, ar_v)), shape=(ni, nv))
        G = sp.hstack([sp.csc_matrix(-Ji), sp.csc_matrix((ni, 2 * ne)), S], format="csc")
    z0 = None
    if init is not None and uses_warm_start(name):  # slacks that make the start feasible
        e = ge + Je @ init
        s_v = np.maximum(-(gi[viol] + Ji[viol] @ init), 0.0)
        z0 = np.concatenate([init, np.maximum(e, 0.0), np.maximum(-e, 0.0), s_v])
    return _solve_qp(name, P, q, G, gi, A, -ge, lb, ub, z0, dense=dense)


def _solve_qp(name, P, q, G, h, A, b, lb, ub, init, dense=None):
    """One QP ``min 1/2 z'Pz + q'z  s.t.  G z <= h, A z = b, lb <= z <= ub`` through
    qpsolvers, in the matrix format the backend prefers (``dense`` decides when given),
    with ``init`` as warm start for the backends that take one."""
    import qpsolvers
    import scipy.sparse as sp

    if dense is None:
        dense = prefers_dense(name, float(np.count_nonzero(G)) / max(1, G.size))
    if dense:
        P, G, A = (M.toarray() if sp.issparse(M) else M for M in (P, G, A))
    else:
        P, G, A = (M if sp.issparse(M) else sp.csc_matrix(M) for M in (P, G, A))
    has_g, has_a = len(h) > 0, len(b) > 0
    problem = qpsolvers.Problem(
        P, q, G if has_g else None, h if has_g else None, A if has_a else None,
        b if has_a else None, lb, ub,
    )  # fmt: skip
    kwargs = solver_settings(name)
    if init is not None and uses_warm_start(name):
        kwargs["initvals"] = init
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # statuses are checked by the caller
        return qpsolvers.solve_problem(problem, solver=name, **kwargs)


def _l1(f: float, ge: np.ndarray, gi: np.ndarray, mu: float) -> tuple[float, float]:
    """l1 merit ``f + mu |violation|_1`` and the largest violation."""
    ve = np.abs(ge)
    vi = np.maximum(-gi, 0.0)
    vmax = max(float(ve.max(initial=0.0)), float(vi.max(initial=0.0)))
    return f + mu * float(ve.sum() + vi.sum()), vmax


def get_solver(problem, initial, options: SqpOptions) -> tuple[SqpSolver, bool]:
    """The cached solver for ``(problem, k, path options)``."""

    def build():
        return SqpSolver(PathOptProblem(problem, initial, options.path_options()))

    return cached_solver("sqp", problem, initial, options.path_options(), build)


def solve_sqp(problem, options=None, seed: int = 0) -> PathPlan:
    """Solve the path optimisation by trust-region SQP; see the module docstring.

    Raises
    ------
    BadInputError
        Bad options, among them a QP backend that is not installed.
    """
    opts = as_options(SqpOptions, options, "methods.sqp")
    backends = resolve_qp_solvers(opts)  # unknown backends fail here, before any work
    return solve_path_problem(
        problem, opts, seed, get_solver, "SQP", lambda out, ts: _stats(out, ts, backends)
    )


def _stats(out: dict, t_solve: float, backends: tuple[str, str]) -> dict:
    ordinary, elastic = backends
    return {
        "solver": f"sqp/{ordinary}" if ordinary == elastic else f"sqp/{ordinary}+{elastic}",
        "solver_status": out["message"],
        "iterations": out["iterations"],
        "qp_count": out["qp_count"],
        "elastic_qp_count": out.get("elastic_qp_count", 0),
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
    color="#e377c2",
    summary="the same path problem by trust-region SQP, QPs through qpsolvers",
    prebuild=lambda problem, options=None, seed=0: prebuild_path_problem(
        problem, as_options(SqpOptions, options, "methods.sqp"), seed, get_solver
    ),
)
