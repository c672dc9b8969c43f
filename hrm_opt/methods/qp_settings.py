"""Settings shared by every QP hrm_opt sends through qpsolvers.

One place for what each backend needs: its keyword settings (quiet, tolerances at least
as tight as OSQP's 1e-7 that the toolbox has always used), the matrix format it is
fastest with, whether its ``qpsolvers`` interface uses a primal warm start (``initvals``)
and whether it needs finite variable bounds. The formats were measured on the QPs of the
``sqp`` method (about 25 variables, hundreds of rows a quarter dense; the elastic QPs
add up to a few hundred slack columns).

Measured on the QPs the ``sqp`` method sent while solving ``paper_cylinders``, ``s_slot``,
``zigzag_plates`` and ``blade_row`` (86 ordinary QPs, 28 of them infeasible and followed
by an elastic QP with slacks on the violated rows), total time per backend, no failures
unless said:

=========  ============  ==========================================
backend    ordinary QPs  elastic QPs
=========  ============  ==========================================
daqp       43 ms         165 ms
quadprog   36 ms         163 ms
piqp       426 ms        49 ms
clarabel   593 ms        125 ms
proxqp     608 ms        618 ms
osqp       3064 ms       2337 ms (5 failed)
=========  ============  ==========================================

DAQP and quadprog are the fastest on the ordinary QPs (DAQP also reports its duals
reliably and takes a warm start), PIQP on the elastic ones; giving every row a slack
instead of the violated ones only made the elastic QPs 1.5 (PIQP) to 40 times (DAQP)
slower.
"""

from __future__ import annotations

__all__ = [
    "solver_settings",
    "prefers_dense",
    "uses_warm_start",
    "needs_finite_bounds",
    "DENSE_FROM_DENSITY",
]

#: Keyword settings of each backend (the rest run on their defaults, quiet already):
#: primal feasibility to 1e-7 or tighter in the rows' units (metres for the SQP).
_SETTINGS: dict[str, dict] = {
    "osqp": {
        "eps_abs": 1e-7,
        "eps_rel": 1e-7,
        "max_iter": 20000,
        "polishing": False,
        "verbose": False,
    },
    # an active-set solver: a constraint counts as violated above primal_tol (its
    # default 1e-6 is the SQP's whole feasibility tolerance)
    "daqp": {"primal_tol": 1e-9, "iter_limit": 5000},
    "piqp": {"eps_abs": 1e-8, "eps_rel": 1e-9, "verbose": False},
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "verbose": False},
    "proxqp": {"eps_abs": 1e-8, "eps_rel": 0.0, "verbose": False},
    "qpalm": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 20000, "verbose": False},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "verbose": False},
    "cvxopt": {"feastol": 1e-8, "abstol": 1e-8, "reltol": 1e-8},
    "ecos": {"feastol": 1e-8, "abstol": 1e-8, "reltol": 1e-8},
    "highs": {"primal_feasibility_tolerance": 1e-8, "dual_feasibility_tolerance": 1e-8},
}

#: Backends with a dense and a sparse interface that are faster dense on these QPs.
_DENSE = frozenset({"cvxopt", "proxqp", "kvxopt"})

#: Backends with both interfaces whose faster one depends on the QP: dense when the
#: constraint matrix has at least this fraction of nonzeros (PIQP: dense on the
#: ordinary SQP QPs, 25 % dense; sparse on the elastic ones with many slacks, 3 %).
DENSE_FROM_DENSITY: dict[str, float] = {"piqp": 0.2}

#: Backends whose ``qpsolvers`` interface passes ``initvals`` on as a primal warm start.
#: (checked in qpsolvers 4.13: the others ignore it, some with a warning)
_WARM_STARTED = frozenset({"osqp", "daqp", "proxqp", "qpalm", "scs", "cvxopt", "kvxopt", "hpipm"})

#: Backends that fail on infinite variable bounds (they become inequality rows).
_FINITE_BOUNDS = frozenset({"ecos", "cvxopt", "qpalm"})


def solver_settings(name: str) -> dict:
    """Keyword settings for a qpsolvers backend (tight tolerances, quiet).

    Parameters
    ----------
    name : str
        ``qpsolvers`` backend name.

    Returns
    -------
    dict
        A fresh dict (the caller may add to it); empty for backends run on their
        defaults.
    """
    return dict(_SETTINGS.get(name, {}))


def prefers_dense(name: str, density: float = 1.0) -> bool:
    """Whether to hand backend ``name`` dense numpy matrices (else ``scipy.sparse``).

    Parameters
    ----------
    name : str
        ``qpsolvers`` backend name.
    density : float
        Fraction of nonzeros of the QP's constraint matrix; decides for the backends
        of :data:`DENSE_FROM_DENSITY`. Default 1.

    Returns
    -------
    bool
        True for the dense-only backends and those measured faster dense.
    """
    import qpsolvers

    dense, sparse = name in qpsolvers.dense_solvers, name in qpsolvers.sparse_solvers
    if dense and sparse:
        if name in DENSE_FROM_DENSITY:
            return density >= DENSE_FROM_DENSITY[name]
        return name in _DENSE
    return dense


def uses_warm_start(name: str) -> bool:
    """Whether backend ``name`` takes a primal warm start through ``initvals``."""
    return name in _WARM_STARTED


def needs_finite_bounds(name: str) -> bool:
    """Whether backend ``name`` should get finite variable bounds (ECOS rejects infinite
    ones; CVXOPT and QPALM were measured faster with them)."""
    return name in _FINITE_BOUNDS
