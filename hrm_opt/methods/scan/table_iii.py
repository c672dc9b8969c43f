"""The paper's Table III: iterations and time per IK solve against the tolerance ``D``.

Reachable tip targets come from random configurations with every bend uniform in its
cone (:func:`~hrm_opt.methods.scan.serpentine.sample_configurations`, seeded); each is
solved from the straight arm without obstacles, position only, by the heuristic
(:func:`heuristic_table_iii`) or an optimisation IK (:func:`table_iii`).

The paper does not say how its targets were drawn. Two protocols (:data:`PROTOCOLS`):

``"same-limit"``
    each bend limit ``theta_c`` gets its own targets, from configurations bent within
    that same limit (at 40 and 20 deg nearly straight arms, tips near full reach);
``"paper"``
    one target set, from configurations bent within 60 deg (:data:`PAPER_TARGET_LIMIT_DEG`),
    solved at every limit - so at 40 and 20 deg some targets cannot be reached within
    the limit, as the paper remarks ("smaller theta_c may lead to the failure of IK
    solutions"). This one reproduces the paper's iteration counts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.scan.ik import IkOptions
from hrm_opt.methods.scan.nlp_ik import NlpIk
from hrm_opt.methods.scan.qp_ik import QpIk
from hrm_opt.methods.scan.serpentine import SerpentineOptions, sample_configurations, serpentine_ik

__all__ = [
    "table_iii",
    "heuristic_table_iii",
    "table_row",
    "table_targets",
    "PROTOCOLS",
    "PAPER_TABLE_III",
    "paper_cell_met",
]

#: the paper's Table III (iterations of its heuristic), for the comparison column
PAPER_TABLE_III = {
    (1e-2, 60): 2, (1e-3, 60): 5, (1e-4, 60): 7, (1e-5, 60): 9, (1e-6, 60): 12,
    (1e-2, 40): 3, (1e-3, 40): 5, (1e-4, 40): 8, (1e-5, 40): 10, (1e-6, 40): 13,
    (1e-2, 20): 5, (1e-3, 20): 8, (1e-4, 20): 12, (1e-5, 20): 16, (1e-6, 20): 20,
}  # fmt: skip


def paper_cell_met(iterations: float, paper: float) -> bool:
    """Issue 18's target for one Table III cell: within 25 % of the paper's iteration
    count, or within one iteration where that count is at most 5."""
    if not (math.isfinite(iterations) and math.isfinite(paper)):
        return False
    if paper <= 5:
        return abs(iterations - paper) <= 1
    return abs(iterations - paper) <= 0.25 * paper


#: How Table III's targets are drawn (see the module docstring).
PROTOCOLS = ("paper", "same-limit")
#: The bend limit of the configurations the ``"paper"`` protocol draws its targets from [deg].
PAPER_TARGET_LIMIT_DEG = 60.0


def table_targets(
    protocol: str, n_targets: int, limit_deg: float, k: int, seed: int, link_length: float,
    n_links: int,
) -> np.ndarray:  # fmt: skip
    """The ``(n_targets, 3)`` tip targets [m] of the ``k``-th bend limit ``limit_deg``
    [deg] under ``protocol`` (one of :data:`PROTOCOLS`), seeded."""
    if protocol not in PROTOCOLS:
        raise BadInputError(
            f"must be one of {', '.join(PROTOCOLS)}, got {protocol!r}", field="protocol"
        )
    if protocol == "paper":  # one set for every limit, from 60 deg configurations
        lim = np.full(n_links, math.radians(PAPER_TARGET_LIMIT_DEG))
        return sample_configurations(n_targets, lim, link_length, rng=seed)[:, -1]
    lim = np.full(n_links, math.radians(limit_deg))
    return sample_configurations(n_targets, lim, link_length, rng=seed + 1000 * k)[:, -1]


def table_iii(
    method: str,
    n_targets: int = 200,
    tolerances=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
    limits_deg=(60, 40, 20),
    seed: int = 0,
    urdf=None,
    protocol: str = "same-limit",
    limit_shape: str = "cone",
) -> list[dict]:
    """The paper's Table III grid for ``method`` in ``{"heuristic", "nlp", "qp"}``.

    The targets are those of :func:`heuristic_table_iii` (:func:`table_targets` under
    ``protocol``), solved from the straight arm without obstacles, position only; the
    tolerance ``D`` [m] is the tip tolerance of the solve. Rows as :func:`table_row`.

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
    protocol : str
        How the targets are drawn, one of :data:`PROTOCOLS` (default ``"same-limit"``).
    limit_shape : str
        The heuristic's reading of eq. (16), ``"cone"`` or ``"box"``
        (:class:`~hrm_opt.methods.scan.serpentine.SerpentineOptions`); the optimisers
        bound the bend (cone) only.
    """

    from hrm_opt.geometry.scene import Scene
    from hrm_opt.problem.problem import Problem
    from hrm_opt.robot.model import HRM

    if method == "heuristic":
        return heuristic_table_iii(n_targets, tolerances, limits_deg, seed, protocol=protocol,
                                   limit_shape=limit_shape)  # fmt: skip
    if method not in ("nlp", "qp"):
        raise BadInputError(f"must be heuristic, nlp or qp, got {method!r}", field="method")
    if limit_shape != "cone":
        raise BadInputError(f"{method} bounds the bend (cone) only", field="limit_shape")
    if urdf is None:
        from hrm_opt.problem.shipped import shipped_urdf_path

        urdf = shipped_urdf_path("hrm16")
    robot = HRM.from_urdf(urdf)
    problem = Problem(name="table_iii", robot=robot, scene=Scene([]), task=None)
    rows = []
    q0 = np.zeros(robot.nq)
    for k, lim_deg in enumerate(limits_deg):
        lim = np.full(robot.n_joints, math.radians(lim_deg))
        targets = table_targets(protocol, n_targets, lim_deg, k, seed, robot.link_length,
                                robot.n_joints)  # fmt: skip
        for tol in tolerances:
            opts = IkOptions(position_tolerance=float(tol), max_iterations=300)
            cls = NlpIk if method == "nlp" else QpIk
            ik = cls(problem, opts, limits=lim, orientation=False, confined_joints=0)
            its, ts, ok = np.empty(n_targets), np.empty(n_targets), np.empty(n_targets, bool)
            for j, t in enumerate(targets):
                r = ik.solve(t, np.array([1.0, 0.0, 0.0]), q0)
                its[j], ts[j] = r.iterations, r.time_s
                ok[j] = r.success and float(np.max(robot.bend_angles(r.q) - lim)) <= 1e-6
            rows.append({**table_row(tol, lim_deg, ok, its, ts), "protocol": protocol,
                         "limit_shape": "cone"})  # fmt: skip
    return rows


def heuristic_table_iii(
    n_targets: int = 200,
    tolerances: Sequence[float] = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
    limits_deg: Sequence[float] = (60, 40, 20),
    seed: int = 0,
    link_length: float = 0.1285,
    n_links: int = 8,
    *,
    forward_cones: bool = True,
    protocol: str = "same-limit",
    limit_shape: str = "cone",
) -> list[dict]:
    """Reproduce the paper's Table III: iterations and time per solve vs ``D`` and limit.

    For each limit, ``n_targets`` random configurations with every bend uniform in its
    cone (:func:`sample_configurations`, seeded) give reachable tip targets; each is
    solved from the straight arm along the heading ``+x`` with single
    :func:`serpentine_ik` calls, timed with ``time.perf_counter``.

    Parameters
    ----------
    n_targets : int
        Targets per limit (the same targets for every tolerance).
    tolerances : sequence of float
        Tip tolerances ``D`` [m].
    limits_deg : sequence of float
        Bend limit of every joint [deg].
    seed : int
        Seed of the target generator.
    link_length : float
        ``L`` [m].
    n_links : int
        ``N``.
    forward_cones : bool
        Cone convention (see :class:`SerpentineOptions`).
    protocol : str
        How the targets are drawn, one of :data:`PROTOCOLS` (default ``"same-limit"``).
    limit_shape : str
        Reading of eq. (16): ``"cone"`` (default) or ``"box"`` (per angle, see
        :class:`SerpentineOptions`).

    Returns
    -------
    list of dict
        One row per (limit, tolerance), limits outer: ``tolerance_m``, ``limit_deg``,
        ``success_rate`` (fraction converged), ``iterations_median``,
        ``iterations_p95``, ``time_median_ms``, ``time_p95_ms``, ``protocol``,
        ``limit_shape``.
        Iterations are over every target, converged or not (a target out of reach
        counts with the iterations it used).
    """
    straight = np.zeros((n_links + 1, 3))
    straight[:, 0] = link_length * np.arange(n_links + 1)
    rows = []
    for k, lim_deg in enumerate(limits_deg):
        lim = np.full(n_links, math.radians(lim_deg))
        targets = table_targets(protocol, n_targets, lim_deg, k, seed, link_length, n_links)
        for tol in tolerances:
            opts = SerpentineOptions(tolerance=tol, forward_cones=forward_cones,
                                     limit_shape=limit_shape)  # fmt: skip
            its = np.empty(n_targets)
            ts = np.empty(n_targets)
            ok = np.empty(n_targets, dtype=bool)
            for j in range(n_targets):
                t0 = time.perf_counter()
                r = serpentine_ik(straight, targets[j], link_length, lim, options=opts)
                ts[j] = time.perf_counter() - t0
                its[j] = r.iterations
                ok[j] = r.success
            rows.append({**table_row(tol, lim_deg, ok, its, ts), "protocol": protocol,
                         "limit_shape": limit_shape})  # fmt: skip
    return rows


def table_row(tolerance: float, limit_deg: float, ok, iterations, times_s) -> dict[str, float]:
    """One Table III row from per-target outcomes (converged flags, iterations, times [s]).

    Iterations and times are those of the converged solves (a failed solve's iterations
    measure its cap or stall check, not convergence); NaN when none converged."""
    ok, its, ts = np.asarray(ok, bool), np.asarray(iterations, float), np.asarray(times_s, float)
    good_its, good_ts = its[ok], ts[ok]
    nan = float("nan")

    def pct(v, q, scale=1.0):
        return float(np.percentile(v, q) * scale) if len(v) else nan

    return {
        "tolerance_m": float(tolerance),
        "limit_deg": float(limit_deg),
        "success_rate": float(ok.mean()),
        "iterations_median": pct(good_its, 50),
        "iterations_p95": pct(good_its, 95),
        "time_median_ms": pct(good_ts, 50, 1e3),
        "time_p95_ms": pct(good_ts, 95, 1e3),
    }
