"""``nlp``: the path optimisation problem solved by IPOPT through CasADi.

The problem of :mod:`hrm_opt.methods.traverse.path_problem` (3DSE clearance as smooth inequalities, link
lengths, bend limits, goal) goes to ``casadi.nlpsol("ipopt")`` with exact first and
second derivatives from CasADi. It is warm-started from the geometric method's nodes
(or from the discretised reference), and solved in outer iterations that refresh the
nearby obstacle sets (coal broad phase) and the mesh linearisations. The solver and its
functions are built once per problem and node count and cached; the build time is
reported apart from the solve time. IPOPT's return status is reported as it is.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from hrm_opt.geometry.tracking import NodePath
from hrm_opt.methods.base import PathPlan, parse_options
from hrm_opt.methods.traverse.path_problem import PathOptOptions, PathOptProblem
from hrm_opt.result import Status

__all__ = ["NlpOptions", "solve_nlp", "NlpSolver"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NlpOptions(PathOptOptions):
    """Options of the ``nlp`` method (those of :class:`PathOptOptions` and these).

    Attributes
    ----------
    warm_start : str
        ``"geometric"`` (the paper's Algorithm 1 result, default) or ``"reference"``.
    tol : float
        IPOPT's convergence tolerance. Default 1e-6.
    feasibility_tol : float
        Largest constraint violation accepted at the end (rows in their own units,
        metres for clearances). Default 1e-6.
    jit : bool
        Compile the NLP's functions to machine code with the system C compiler (CasADi
        JIT): slower to build, much faster to solve. Falls back to the interpreter when
        no compiler works. Default False.
    """

    warm_start: str = "geometric"
    tol: float = 1e-6
    feasibility_tol: float = 1e-6
    jit: bool = False
    hessian: str = "exact"
    expand: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.warm_start not in ("geometric", "reference"):
            raise ValueError("warm_start must be 'geometric' or 'reference'")

    def path_options(self) -> PathOptOptions:
        fields = {k: v for k, v in asdict(self).items() if k in PathOptOptions.__dataclass_fields__}
        return PathOptOptions(**fields)


class NlpSolver:
    """An IPOPT solver for one :class:`PathOptProblem` (built once, solved many times)."""

    def __init__(self, po: PathOptProblem, options: NlpOptions):
        t0 = time.perf_counter()
        self.po = po
        nlp = {"x": po.X, "p": po.P, "f": po.f_expr, "g": po.g_expr}
        jit = {}
        if options.jit:
            jit = {
                "jit": True,
                "compiler": "shell",
                "jit_cleanup": True,
                "jit_options": {"flags": ["-O1"], "verbose": False},
            }
        self.solver = ca.nlpsol(
            "path_nlp",
            "ipopt",
            nlp,
            {
                **jit,
                "expand": options.expand,
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "max_iter": int(options.max_iterations),
                    "tol": float(options.tol),
                    "constr_viol_tol": float(options.feasibility_tol),
                    "mu_strategy": "adaptive",
                    "max_wall_time": float(options.time_limit),
                    "hessian_approximation": options.hessian,
                },
            },
        )
        self.build_time_s = po.build_time_s + (time.perf_counter() - t0)

    def solve(self, x0, reference: NodePath, options: NlpOptions) -> dict:
        po = self.po
        x = np.asarray(x0, dtype=float)
        p = po.parameters(x, reference)
        active = po.active_rows(x)
        statuses, iterations, solver_time = [], 0, 0.0
        lam_g = None
        t_start = time.perf_counter()
        for outer in range(max(1, options.outer_iterations)):
            if outer and time.perf_counter() - t_start > options.time_limit:
                statuses.append(f"time limit of {options.time_limit:g} s reached")
                break
            lbg, ubg = po.bounds(active)
            args = {"x0": x, "p": p, "lbx": po.lbx, "ubx": po.ubx, "lbg": lbg, "ubg": ubg}
            if lam_g is not None:
                args["lam_g0"] = lam_g
            sol = self.solver(**args)
            st = self.solver.stats()
            statuses.append(st.get("return_status", "unknown"))
            iterations += int(st.get("iter_count", 0))
            solver_time += float(st.get("t_wall_total", 0.0))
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
                    "nan": True,
                }
            lam_g = np.asarray(sol["lam_g"]).reshape(-1)
            new_active = po.active_rows(x_new) | active
            p_new = po.parameters(x_new, reference)
            changed = bool(np.any(new_active & ~active))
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
            "nan": False,
        }


_CACHE: dict = {}


def _problem_key(problem, k: int, options) -> tuple:
    return (id(problem), problem.content_hash, k, options)


def get_solver(problem, initial: NodePath, options: NlpOptions) -> tuple[NlpSolver, bool]:
    """The cached solver for ``(problem, k, options)``; builds it on first use."""
    key = _problem_key(problem, initial.k, options)
    if key in _CACHE:
        return _CACHE[key], False
    po = PathOptProblem(problem, initial, options.path_options())
    solver = NlpSolver(po, options)
    if len(_CACHE) > 16:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = solver
    return solver, True


def initial_path(problem, warm_start: str, seed: int):
    """Warm start: the geometric method's nodes or the discretised reference."""
    from hrm_opt.geometry.tracking import discretize
    from hrm_opt.methods.reference import reference_curve

    t0 = time.perf_counter()
    if warm_start == "geometric":
        from hrm_opt.methods.traverse.geometric import solve_geometric

        plan = solve_geometric(problem, None, seed)
        if plan.path is not None:
            return plan.path, plan.reference, {"warm_start": "geometric", **plan.timings}, None
    ref = reference_curve(problem)
    if not ref.ok:
        return None, None, {"reference_s": time.perf_counter() - t0}, ref.message
    path = discretize(ref.curve, problem.robot.link_length, end=problem.task.goal)
    # the reference grazes the obstacles (it is planned without inflation); clearing the
    # 3DSE needs a slightly longer path, so give the optimiser one link of slack
    path = extend_path(path, problem.heading, 1)
    return path, ref.curve, {"warm_start": "reference", "reference_s": ref.planning_time_s}, None


def extend_path(path: NodePath, heading, extra: int) -> NodePath:
    """An initial guess with ``extra`` more links: a longer straight entry, the rest blended.

    The first ``extra`` new links run along the heading from ``T_0``; the old nodes are
    shifted forward by ``extra L h`` at the start, fading to no shift at the end, so the
    tip still stops at the goal. Link lengths are only approximately ``L`` - it is a
    starting point for the optimiser, which restores them.
    """
    if extra <= 0:
        return path
    L = path.link_length
    h = np.asarray(heading, dtype=float)
    old = path.nodes
    k = len(old) - 1
    w = 1.0 - np.arange(k + 1) / max(k, 1)
    shifted = old + extra * L * w[:, None] * h
    entry = old[0] + L * np.arange(extra + 1)[:, None] * h
    return NodePath(np.vstack([entry, shifted[1:]]), L, path.goal_fraction)


def finish_optimised(problem, po, out, initial, reference_curve_, timings, stats, name, t_solve):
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


def solve_nlp(problem, options=None, seed: int = 0) -> PathPlan:
    """Solve the path optimisation with IPOPT; see the module docstring."""
    opts = (
        options
        if isinstance(options, NlpOptions)
        else parse_options(NlpOptions, options, "methods.nlp")
    )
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
    stats = {
        "solver": "ipopt",
        "solver_status": out["statuses"][-1],
        "statuses": out["statuses"],
        "iterations": out["iterations"],
        "outer_iterations": out["outer"],
        "solver_time_s": out["solver_time_s"],
        "python_time_s": max(0.0, t_solve - out["solver_time_s"]),
        "k": initial.k,
        "warm_start": warm,
    }
    return finish_optimised(
        problem, solver.po, out, initial, ref_curve, timings, stats, "IPOPT", t_solve
    )
