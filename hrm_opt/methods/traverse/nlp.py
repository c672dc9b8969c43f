"""``nlp``: the path optimisation problem solved by IPOPT through CasADi.

The problem of :mod:`hrm_opt.methods.traverse.path_problem` (3DSE clearance as smooth
inequalities, link lengths, bend limits, goal) goes to ``casadi.nlpsol("ipopt")`` with
exact first and second derivatives from CasADi. It is warm-started from the geometric
method's nodes (or from the discretised reference), and solved in outer iterations that
refresh the nearby obstacle sets (coal broad phase) and the meshes' critical points. The
functions are built once per layout and cached (IPOPT's solver object over them takes
milliseconds and is made once per problem and node count in a process); the build time is
reported apart from the solve time. IPOPT's return status is reported as it is.

``time_limit`` bounds the whole run (:mod:`hrm_opt.methods.deadline`): inside IPOPT it is
checked at every iteration by the intermediate callback (:class:`DeadlineCallback`), which
stops the solver once the time is up.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hrm_opt.geometry.tracking import NodePath
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.deadline import current_deadline
from hrm_opt.methods.options import as_options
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

__all__ = ["NlpOptions", "solve_nlp", "NlpSolver", "DeadlineCallback"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NlpOptions(PathOptOptions):
    """Options of the ``nlp`` method (those of :class:`PathOptOptions` and these).

    Attributes
    ----------
    warm_start : str
        ``"geometric"`` (the paper's Algorithm 1 result, default) or ``"reference"``;
        one of: geometric, reference.
    tol : float
        IPOPT's convergence tolerance. Default 1e-6; range (0, 1].
    feasibility_tol : float
        Largest constraint violation accepted at the end (rows in their own units,
        metres for clearances). Default 1e-6; range (0, 0.01].
    jit : bool
        Compile the NLP's functions to machine code with the system C compiler (CasADi
        JIT): slower to build, much faster to solve; compiled once per process. Falls
        back to the interpreter when no compiler works. Default False.
    hessian : str
        IPOPT's ``hessian_approximation``: ``"exact"`` (default, the Lagrangian Hessian
        of the problem's functions) or ``"limited-memory"`` (L-BFGS); one of: exact,
        limited-memory.
    """

    warm_start: str = option("geometric", choices=WARM_STARTS)
    tol: float = option(1e-6, gt=0.0, le=1.0)
    feasibility_tol: float = option(1e-6, gt=0.0, le=0.01)
    jit: bool = option(False)
    hessian: str = option("exact", choices=("exact", "limited-memory"))


class DeadlineCallback(ca.Callback):
    """IPOPT's intermediate callback: stops the iterations (IPOPT status
    ``User_Requested_Stop``) once the active time budget
    (:func:`~hrm_opt.methods.deadline.current_deadline`) is used up.

    Parameters
    ----------
    n_x, n_g, n_p : int
        Sizes of the decision vector, the rows and the parameter vector.
    """

    def __init__(self, n_x: int, n_g: int, n_p: int):
        ca.Callback.__init__(self)
        self._sizes = {"x": n_x, "f": 1, "g": n_g, "lam_x": n_x, "lam_g": n_g, "lam_p": n_p}
        self.calls = 0  # IPOPT iterations seen
        self.construct("deadline_callback", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        n = self._sizes.get(ca.nlpsol_out(i))
        return ca.Sparsity.dense(n) if n is not None else ca.Sparsity(0, 0)

    def eval(self, arg):
        self.calls += 1
        return [1 if current_deadline().expired else 0]


class NlpSolver:
    """An IPOPT solver for one :class:`PathOptProblem` (built once, solved many times)."""

    def __init__(self, po: PathOptProblem, options: NlpOptions):
        t0 = time.perf_counter()
        self.po = po
        jit = {}
        if options.jit:
            jit = {
                "jit": True,
                "compiler": "shell",
                "jit_cleanup": True,
                "jit_options": {"flags": ["-O1"], "verbose": False},
            }
        ipopt = {
            "print_level": 0,
            "sb": "yes",
            "max_iter": int(options.max_iterations),
            "tol": float(options.tol),
            "constr_viol_tol": float(options.feasibility_tol),
            "mu_strategy": "adaptive",
            # a backstop of each call; the run's budget is checked by the callback
            "max_wall_time": float(options.time_limit),
            "hessian_approximation": options.hessian,
        }
        form = po.form
        self.callback = DeadlineCallback(form.n_x, form.n_g, form.n_p)
        self.solver = form.nlp_solver(ipopt, jit, self.callback)
        self.build_time_s = po.build_time_s + (time.perf_counter() - t0)

    def solve(self, x0, reference: NodePath, options: NlpOptions) -> dict:
        po = self.po
        x = np.asarray(x0, dtype=float)
        p = po.parameters(x, reference)
        active = po.active_rows(x)
        statuses, iterations, solver_time = [], 0, 0.0
        function_time: dict = {}
        lam_g = None
        deadline = current_deadline()
        # a point cloud's rows hold only its critical points near the current path: a
        # step may leave through points they do not hold, so with clouds each outer
        # iteration stays within ``trust`` of its start (halved after such an escape)
        clouds = any(o.surface.points_only for o in po.scene.obstacles if not o.analytic)
        trust = 2.0 * po.d_w if clouds else np.inf
        rounds = max(1, options.outer_iterations) * (3 if clouds else 1)
        for outer in range(rounds):
            deadline.check(f"solving with IPOPT (outer iteration {outer + 1})")
            lbg, ubg = po.bounds(active)
            lbx, ubx = po.lbx, po.ubx
            if clouds:
                lbx, ubx = np.maximum(lbx, x - trust), np.minimum(ubx, x + trust)
            args = {"x0": x, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
            if lam_g is not None:
                args["lam_g0"] = lam_g
            t_call = time.perf_counter()
            sol = self.solver(**args)
            solver_time += time.perf_counter() - t_call
            st = self.solver.stats()
            statuses.append(st.get("return_status", "unknown"))
            iterations += int(st.get("iter_count", 0))
            deadline.check(
                f"solving with IPOPT (outer iteration {outer + 1}, {iterations} iterations)"
            )
            for key, value in st.items():  # where IPOPT's time went, per function
                if key.startswith("t_wall_nlp_"):
                    function_time[key[7:]] = function_time.get(key[7:], 0.0) + float(value)
            x_new = np.asarray(sol["x"]).reshape(-1)
            if not np.all(np.isfinite(x_new)):
                return {
                    "x": x,
                    "p": p,
                    "active": active,
                    "statuses": statuses + ["NaN in the iterate"],
                    "iterations": iterations,
                    "solver_time_s": solver_time,
                    "outer": outer + 1,
                    "function_time_s": function_time,
                    "nan": True,
                }
            lam_g = np.asarray(sol["lam_g"]).reshape(-1)
            new_active = po.active_rows(x_new) | active
            p_new = po.parameters(x_new, reference)
            changed = bool(np.any(new_active & ~active))
            if clouds and po.violations(x_new, p_new, new_active).max() > max(
                options.feasibility_tol, po.violations(x, p_new, new_active).max()
            ):  # left through cloud points its rows did not hold: a shorter step
                trust *= 0.5
                active, p, lam_g = new_active, po.parameters(x, reference), None
                continue
            x, active, p = x_new, new_active, p_new
            # done when the refreshed sets and linearisations keep the solution feasible
            if st.get("success", False) and not changed:
                if po.violations(x, p, active).max() <= options.feasibility_tol:
                    break
        return {
            "x": x,
            "p": p,
            "active": active,
            "statuses": statuses,
            "iterations": iterations,
            "solver_time_s": solver_time,
            "outer": outer + 1,
            "function_time_s": function_time,
            "nan": False,
        }


def get_solver(problem, initial: NodePath, options: NlpOptions) -> tuple[NlpSolver, bool]:
    """The cached solver for ``(problem, k, options)``; builds it on first use."""

    def build():
        return NlpSolver(PathOptProblem(problem, initial, options.path_options()), options)

    return cached_solver("nlp", problem, initial, options, build)


def solve_nlp(problem, options=None, seed: int = 0) -> PathPlan:
    """Solve the path optimisation with IPOPT; see the module docstring."""
    opts = as_options(NlpOptions, options, "methods.nlp")
    return solve_path_problem(problem, opts, seed, get_solver, "IPOPT", _stats)


def prebuild_nlp(problem, options=None, seed: int = 0) -> float:
    """Build (or load) the IPOPT solver for ``problem`` without solving; seconds taken."""
    opts = as_options(NlpOptions, options, "methods.nlp")
    return prebuild_path_problem(problem, opts, seed, get_solver)


def _stats(out: dict, t_solve: float) -> dict:
    return {
        "solver": "ipopt",
        "solver_status": out["statuses"][-1],
        "statuses": out["statuses"],
        "iterations": out["iterations"],
        "outer_iterations": out["outer"],
        "solver_time_s": out["solver_time_s"],
        **{f"ipopt_{k}_s": v for k, v in out.get("function_time_s", {}).items()},
        "python_time_s": max(0.0, t_solve - out["solver_time_s"]),
    }


register_method(
    "nlp",
    "traverse",
    NlpOptions,
    solve_nlp,
    color="#2ca02c",
    summary="the path problem with 3DSE clearance rows, IPOPT through CasADi",
    prebuild=prebuild_nlp,
)
