"""The path optimisation problem, stated once for the NLP and the SQP.

Decision variables are the free path nodes ``T_{p+1} .. T_k`` (the first ``p`` nodes lie
on the base's line of travel, ``T_i = T_0 + i L_D h``, because only the last ``N`` links
may leave it) and the fraction ``f`` of the last link at which the tip stops. The rows
are the constraint layer's objects (:mod:`hrm_opt.constraints`), each defined once in
CasADi and called here on the decision variables; the NLP hands them to IPOPT, the SQP
linearises the very same functions:

* **link length** (:class:`~hrm_opt.constraints.path_rows.LinkLength`) for every link;
* **bend** (:class:`~hrm_opt.constraints.path_rows.Bend`) at every node, including the
  first free one (against the heading);
* **3DSE clearance** (:mod:`hrm_opt.constraints.corner_clearance`) - one row for every
  corner and every obstacle *slot*: for analytic shapes the soft minimum of the
  sampled-boundary pieces ``sd_j(x_k) - d_w - m - rho``; for meshes the soft minimum of
  the smooth-form pieces ``g(T, p_j) - c_j - m`` at the surface's critical points
  ``p_j`` (cover radius ``c_j``), which are parameters refreshed between outer
  iterations; ``m`` is the margin;
* **goal** (:class:`~hrm_opt.constraints.path_rows.GoalReach`).

Objective: ``w_length L f`` (the path length is ``(k - 1 + f) L``) plus
``w_smooth sum |delta_{i+1} - delta_i|^2`` (change of deflection,
``delta_i = (T_{i+1} - 2 T_i + T_{i-1}) / L``) plus ``w_bend sum |delta_i|^2`` plus
``w_deviation sum |T_i - R_i|^2 / L^2`` (deviation from the reference nodes ``R_i``).

**Built once per robot.** Everything that belongs to one problem - the obstacles' shapes
and poses (:meth:`~hrm_opt.geometry.obstacles.Obstacle.params`), start, heading, goal,
tolerance, margin, weights, reference nodes, the meshes' critical points - is a CasADi
*parameter*. The functions depend only on a :class:`PathLayout` (robot sizes, node count,
slots per obstacle type, samples), so every problem that fits the layout shares them
(:class:`PathFormulation`, kept in memory and in the disk cache of :mod:`hrm_opt.cache`).
Each corner has a fixed number of slots per analytic obstacle type, filled with its
nearest obstacles of that type at every refresh (:attr:`PathOptOptions.slots`).

"Nearby" obstacles are chosen per corner with coal's broad phase (the AABB of the
corner's samples grown by ``near_distance``); rows of far pairs and empty slots stay in
the functions but are switched off through their bounds, so nothing is rebuilt between
outer iterations.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import casadi as ca
import numpy as np

from hrm_opt.cache import cached_functions
from hrm_opt.constants import BROAD_PHASE_REACH, CLEARANCE_MARGIN
from hrm_opt.constraints.corner_clearance import (
    corner_clearance,
    slot_count,
    surface_clearance,
)
from hrm_opt.constraints.path_rows import Bend, GoalReach, LinkLength
from hrm_opt.exceptions import TimeLimitReached
from hrm_opt.geometry.tracking import NodePath
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.deadline import current_deadline, time_budget
from hrm_opt.ranges import MAX_MARGIN, MAX_TIME_LIMIT, check_ranges, option
from hrm_opt.result import Status

__all__ = [
    "PathOptOptions",
    "WARM_STARTS",
    "PathOptProblem",
    "RowGroup",
    "plan_from_solution",
    "solve_path_problem",
    "prebuild_path_problem",
    "cached_solver",
]


#: Where the optimisers (``nlp``, ``sqp``) start: ``"geometric"`` (Algorithm 1's result) or
#: ``"reference"`` (the discretised reference path).
WARM_STARTS = ("geometric", "reference")


@dataclass(frozen=True)
class PathOptOptions:
    """Weights and settings of the path optimisation problem.

    Attributes
    ----------
    margin : float
        Clearance ``m`` required between every 3DSE and every obstacle [m]. Default 0.003;
        range [0, 1] m.
    w_length : float
        Weight of the path length [1/m]. Default 1; range [0, 1e+06].
    w_smooth : float
        Weight of the change of deflection (dimensionless). Default 0.05; range [0, 1e+06].
    w_bend : float
        Weight of the deflection itself. Default 0.01; range [0, 1e+06].
    w_deviation : float
        Weight of the deviation from the initial nodes. Default 0 (off); range [0, 1e+06].
    goal_tolerance : float or None
        Tip tolerance at the goal [m]; default half the task's tolerance; range (0, 1] m.
    envelope_samples : int
        Samples of each corner's envelope curve. Default 31; range [3, 201].
    link_samples : int
        Samples along each straight link. Default 25; range [2, 201].
    near_distance : float
        Broad-phase reach: obstacles within this of a corner's samples get rows [m].
        Default 0.12; range (0, 10] m.
    outer_iterations : int
        Refreshes of the nearby sets and mesh linearisations. Default 4; range [1, 100].
    max_iterations : int
        Iteration cap of the inner solver (IPOPT iterations / SQP steps). Default 200;
        range [1, 100000].
    softmin_sharpness : float
        ``s`` of the soft minimum over a corner's samples [1/m]; the soft minimum is below
        the true minimum by at most ``log(samples) / s`` (1.2 mm at the defaults), so the
        row stays conservative. Default 3000; range [10, 1e+07] 1/m.
    time_limit : float
        Wall-clock limit of the whole solve [s]: the warm start (reference planning,
        Algorithm 1), loading or building the functions, the solver's iterations and the
        certification (:mod:`hrm_opt.methods.deadline`). Reaching it ends the run with
        status ``failed`` and a message naming the phase, never a hang. Default 30; range
        (0, 86400] s.
    mesh_points : int
        Surface points per corner in its clearance row against the meshes (the most
        critical ones of any mesh, chosen at every refresh). Default 16; range [1, 1000].
    mesh_band : float
        Surface points whose smooth-form clearance exceeds the margin by more than this
        at a refresh get no row until the next refresh [m]. Default 0.02; range [0, 1] m.
    slots : int
        Clearance rows per corner and analytic obstacle type, each holding one of the
        corner's nearest obstacles of that type (refreshed between outer iterations).
        0 (default): as many as the most crowded corner of the warm start needs (the
        obstacles within ``near_distance`` of the box of its nodes), rounded up to a power
        of two, so problems of one robot share their functions whatever their scenes' size;
        if a corner later has more nearby obstacles than slots, the solve is repeated with
        a slot for every obstacle. ``n > 0``: ``n`` (rounded up likewise, at most one
        per obstacle). Range [0, 4096].
    """

    margin: float = option(CLEARANCE_MARGIN, ge=0.0, le=MAX_MARGIN, unit="m")
    w_length: float = option(1.0, ge=0.0, le=1e6)
    w_smooth: float = option(0.05, ge=0.0, le=1e6)
    w_bend: float = option(0.01, ge=0.0, le=1e6)
    w_deviation: float = option(0.0, ge=0.0, le=1e6)
    goal_tolerance: float | None = option(None, gt=0.0, le=1.0, unit="m", kind=float)
    envelope_samples: int = option(31, ge=3, le=201)
    link_samples: int = option(25, ge=2, le=201)
    near_distance: float = option(BROAD_PHASE_REACH, gt=0.0, le=10.0, unit="m")
    outer_iterations: int = option(4, ge=1, le=100)
    max_iterations: int = option(200, ge=1, le=100000)
    softmin_sharpness: float = option(3000.0, ge=10.0, le=1e7, unit="1/m")
    time_limit: float = option(30.0, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    mesh_points: int = option(16, ge=1, le=1000)
    mesh_band: float = option(0.02, ge=0.0, le=1.0, unit="m")
    slots: int = option(0, ge=0, le=4096)

    #: ``time_limit`` bounds the whole :func:`~hrm_opt.methods.solve.solve` call
    #: (:func:`~hrm_opt.methods.deadline.call_time_limit`).
    time_limit_covers_call: ClassVar[bool] = True

    def path_options(self) -> PathOptOptions:
        """Only the fields of :class:`PathOptOptions` (what shapes the problem's functions;
        a method's options subclass adds its solver's)."""
        fields = dataclasses.fields(PathOptOptions)  # not the class attributes
        return PathOptOptions(**{f.name: getattr(self, f.name) for f in fields})

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class RowGroup:
    """A block of constraint rows with one meaning.

    Attributes
    ----------
    name : str
        ``link``, ``bend``, ``goal`` or ``clearance``.
    start, stop : int
        Row range in the stacked constraint vector.
    equality : bool
        ``g = 0`` (else ``g >= 0``).
    labels : list of str
        One human-readable label per row (``"link 3 length"``); clearance rows are named
        by :meth:`PathOptProblem.row_label` (their obstacle depends on the slot's filling).
    corner : int
        Corner (clearance rows) or -1.
    kind : str
        Clearance rows: the obstacle type of the slot (``"cylinder"``, ...), or ``"mesh"``
        for the surface-point row.
    slot : int
        Clearance rows: the slot index within its type (-1 for the surface-point row).
    """

    name: str
    start: int
    stop: int
    equality: bool
    labels: list
    corner: int = -1
    kind: str = ""
    slot: int = -1


#: Bumped whenever the path problem's functions change meaning (part of the cache key).
FORMULATION_VERSION = "path-1"


@dataclass(frozen=True)
class PathLayout:
    """What the path problem's functions depend on - the robot's sizes, the node count
    and the slot counts, never one problem's obstacles, goal or weights (parameters).

    Attributes
    ----------
    link_length, link_radius : float
        ``L_D``, ``d_w`` [m].
    n_arm : int
        Links of the arm ``N``.
    cos_max : float
        Cosine of the bend limit [-].
    k : int
        Links of the path.
    slots : tuple of (str, int)
        Analytic obstacle types present (class names, sorted by kind) and their slot
        counts per corner (:func:`~hrm_opt.constraints.corner_clearance.slot_count`).
    mesh_points : int
        Surface-point slots per corner (0 without meshes).
    envelope_samples, link_samples : int
    sharpness : float
        Soft-minimum sharpness [1/m].
    deviation : bool
        The objective has the deviation term.
    robot : str
        The robot's name, for messages only (not compared, not in the cache key).
    """

    link_length: float
    link_radius: float
    n_arm: int
    cos_max: float
    k: int
    slots: tuple
    mesh_points: int
    envelope_samples: int
    link_samples: int
    sharpness: float
    deviation: bool
    robot: str = field(default="", compare=False)

    @property
    def prefix(self) -> int:
        return max(0, self.k - self.n_arm)

    @property
    def n_free(self) -> int:
        return self.k - self.prefix

    def cache_parts(self) -> dict:
        """What the functions depend on (the robot's name is not part of it)."""
        parts = {k: v for k, v in self.__dict__.items() if k != "robot"}
        return {"formulation": FORMULATION_VERSION, "source": _source_hash(), **parts}


def _source_hash() -> str:
    """SHA-256 of the source files the path problem's functions come from, so an edited
    formulation never loads functions cached from an older one."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        import hashlib
        from pathlib import Path

        import hrm_opt

        root = Path(hrm_opt.__file__).parent
        h = hashlib.sha256()
        for rel in _SOURCES:
            h.update((root / rel).read_bytes())
        _SOURCE_HASH = h.hexdigest()[:16]
    return _SOURCE_HASH


_SOURCE_HASH: str | None = None
_SOURCES = (
    "methods/traverse/path_problem.py",
    "constraints/corner_clearance.py",
    "constraints/corner_samples.py",
    "constraints/smooth_envelope.py",
    "constraints/path_rows.py",
    "geometry/obstacles.py",
)


def _obstacle_types() -> dict:
    from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Sphere

    return {c.__name__: c for c in (Box, Capsule, Cylinder, Sphere)}


def _param_slices(layout: PathLayout) -> tuple[dict, int]:
    """Offsets of the parameter vector's blocks (see :class:`PathOptProblem`).

    The obstacle parameters of a type are contiguous over the corners (corner-major,
    slot-minor), so one mapped row function takes them as one ``(N_PARAMS, calls)``
    matrix; the surface points likewise (``5 * mesh_points`` per corner)."""
    types = _obstacle_types()
    at = 0
    out = {}

    def take(name, n):
        nonlocal at
        out[name] = slice(at, at + n)
        at += n

    take("ref", 3 * layout.n_free)
    take("rho", layout.k)
    take("start", 3)
    take("heading", 3)
    take("goal", 3)
    take("tol", 1)
    take("margin", 1)
    take("weights", 4)  # length, smooth, bend, deviation
    for name, n in layout.slots:
        for c in range(layout.prefix, layout.k):
            take(("theta", c, name), types[name].N_PARAMS * n)
    if layout.mesh_points:
        for c in range(layout.prefix, layout.k):
            take(("points", c), 5 * layout.mesh_points)
    return out, max(at, 1)


def _row_plan(layout: PathLayout):
    """The rows in order: ``(name, size, equality, labels, corner, kind, slot)``: link,
    bend and goal rows, then the clearance rows by obstacle type (corner-major,
    slot-minor), then the surface-point rows by corner."""
    k, prefix = layout.k, layout.prefix
    plan = [
        ("link", k - prefix, True, [f"link {i} length" for i in range(prefix + 1, k + 1)],
         -1, "", -1),
        ("bend", k - prefix, False, [f"bend at T_{c}" for c in range(prefix, k)], -1, "", -1),
        ("goal", 1, False, ["goal reach"], -1, "", -1),
    ]  # fmt: skip
    for name, n in layout.slots:
        for c in range(prefix, k):
            plan += [("clearance", 1, False, [""], c, name, s) for s in range(n)]
    if layout.mesh_points:
        plan += [("clearance", 1, False, [""], c, "mesh", -1) for c in range(prefix, k)]
    return plan


#: The functions a :class:`PathFormulation` can give, and what each one is.
FUNCTIONS = {
    "f": "objective (x, p) -> f",
    "grad_f": "its gradient",
    "hess_f": "its Hessian",
    "base": "link, bend and goal rows (x, p) -> (n_base, 1)",
    "jac_base": "their Jacobian",
    "hess_lag_base": "Hessian of f - lam' base (x, p, lam)",
    "points": "every corner's boundary samples (x, p) -> (sum K, 3) [m]",
    "g": "every row (x, p) -> (n_g, 1)",
    "jac_g": "its Jacobian (assembled from the rows' own gradients)",
    "hess_lag": "upper triangle of the Hessian of lam_f f + lam_g' g (x, p, lam_f, lam_g)",
    "pieces": "every clearance row's pieces (x, p) -> (n_pieces, 1) [m]",
    "jac_pieces": "their Jacobian",
}

#: Functions built and cached together (one cache entry each bundle).
BUNDLES = {
    "small": ("f", "grad_f", "hess_f", "base", "jac_base", "hess_lag_base", "points"),
    "rows": ("g",),
    "jac_g": ("jac_g",),
    "hess_lag": ("hess_lag",),
    "pieces": ("pieces", "jac_pieces"),
}


def _assemble(sources, shape, sp) -> ca.MX:
    """A sparse MX matrix from ``[(values (n, 1), rows (n,), cols (n,)), ...]``: each entry
    the sum of the values given for it; entries with a row or column of -1 are dropped."""
    vals = ca.vertcat(*[v for v, _, _ in sources])
    r = np.concatenate([np.asarray(rr, dtype=int).reshape(-1) for _, rr, _ in sources])
    c = np.concatenate([np.asarray(cc, dtype=int).reshape(-1) for _, _, cc in sources])
    keep = np.flatnonzero((r >= 0) & (c >= 0))
    lin = c[keep] * shape[0] + r[keep]  # column-major, the order of CasADi's nonzeros
    uniq, slot = np.unique(lin, return_inverse=True)
    A = sp.csc_matrix((np.ones(len(keep)), (slot, keep)), shape=(len(uniq), vals.shape[0]))
    A_dm = ca.DM(ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist()),
                 A.data)  # fmt: skip
    pattern = ca.Sparsity.triplet(shape[0], shape[1], (uniq % shape[0]).tolist(),
                                  (uniq // shape[0]).tolist())  # fmt: skip
    return ca.sparsity_cast(ca.mtimes(A_dm, vals), pattern)


class PathFormulation:
    """The path problem's CasADi functions for one :class:`PathLayout`, each built on
    first use (or loaded from the disk cache, :mod:`hrm_opt.cache`) and shared by every
    problem of that layout. Decision vector ``x`` (free nodes, then ``f``), parameter
    vector ``p`` (:func:`_param_slices`).

    The small rows (objective, link lengths, bends, goal) are one ``SX`` graph. The
    clearance rows are the constraint layer's row functions
    (:meth:`~hrm_opt.constraints.corner_clearance.CornerClearance.row`), one per corner
    kind and obstacle type, *mapped* over every (corner, slot) call in an ``MX`` graph,
    so their derivatives are built once per row function, not once per row.
    """

    def __init__(self, layout: PathLayout):
        self.layout = L = layout
        self.slices, self.n_p = _param_slices(layout)
        self.n_x = 3 * layout.n_free + 1
        kw = {
            "envelope_samples": L.envelope_samples,
            "link_samples": L.link_samples,
            "sharpness": L.sharpness,
            "max_points": max(1, L.mesh_points),
        }
        self.corner_mid = corner_clearance(L.link_length, L.link_radius, **kw)
        self.corner_last = corner_clearance(L.link_length, L.link_radius, last=True, **kw)
        self.samples_per_corner = [
            (self.corner_last if c == L.k - 1 else self.corner_mid).K for c in range(L.k)
        ]
        self.corner_offsets = np.cumsum([0] + self.samples_per_corner)
        groups, start, piece_group, bias = [], 0, [], []
        for gi, (name, size, eq, labels, c, kind, slot) in enumerate(_row_plan(layout)):
            groups.append(RowGroup(name, start, start + size, eq, labels, c, kind, slot))
            start += size
            if name == "clearance":
                n = L.mesh_points if kind == "mesh" else self.samples_per_corner[c]
                piece_group += [gi] * n
                bias += [math.log(n) / L.sharpness] * n
        self.groups = groups
        self.n_g = start
        self.piece_group = np.array(piece_group, dtype=int)
        self.piece_bias = np.array(bias)
        self.n_pieces = len(piece_group)
        self.base_rows = np.array(
            [i for g in groups if g.name != "clearance" for i in range(g.start, g.stop)],
            dtype=int,
        )
        self._functions: dict = {}
        self.hits: dict = {}

    # ------------------------------------------------------------------ functions
    def function(self, name: str) -> ca.Function:
        """One of :data:`FUNCTIONS`, from memory, the disk cache or built now (with the
        others of its :data:`BUNDLES` entry)."""
        fn = self._functions.get(name)
        if fn is None:
            bundle = next((b for b, names in BUNDLES.items() if name in names), None)
            if bundle is None:
                raise KeyError(f"no function {name!r}; there are {', '.join(FUNCTIONS)}")
            names = BUNDLES[bundle]
            parts = {**self.layout.cache_parts(), "bundle": bundle}
            deadline = current_deadline()
            deadline.check(f"loading the path problem's {bundle} functions")
            fns, hit = cached_functions(
                f"path-k{self.layout.k}-{bundle}",
                parts,
                lambda: {n: self._build(n) for n in names},
                what=f"path-problem {bundle} functions for {self.describe()}",
            )
            self.hits[bundle] = hit
            self._functions.update(fns)
            how = "building" if hit.source == "built" else "loading"
            deadline.check(f"{how} the path problem's {bundle} functions ({hit.seconds:.3g} s)")
            fn = fns[name]
        return fn

    def describe(self) -> str:
        """``"hrm18 (k = 9, 4 cylinder slots)"``: the robot and the layout, for messages."""
        lay = self.layout
        slots = ", ".join(f"{n} {name.lower()} slots" for name, n in lay.slots)
        extra = [slots] if slots else []
        if lay.mesh_points:
            extra.append(f"{lay.mesh_points} surface points")
        return f"{lay.robot or 'the robot'} (k = {lay.k}{', ' if extra else ''}{', '.join(extra)})"

    def _build(self, name: str) -> ca.Function:
        if name in ("f", "grad_f", "hess_f", "base", "jac_base", "hess_lag_base", "points"):
            s = self.small
            X, P, obj, base = s["X"], s["P"], s["obj"], s["base"]
            if name == "f":
                return ca.Function("f", [X, P], [obj])
            if name == "grad_f":
                return ca.Function("grad_f", [X, P], [ca.gradient(obj, X)])
            if name == "hess_f":
                return ca.Function("hess_f", [X, P], [ca.hessian(obj, X)[0]])
            if name == "base":
                return ca.Function("base", [X, P], [base])
            if name == "jac_base":
                return ca.Function("jac_base", [X, P], [ca.jacobian(base, X)])
            if name == "hess_lag_base":  # the link-length rows carry the curvature
                lam = ca.SX.sym("lam_b", base.shape[0])
                H = ca.hessian(obj - ca.dot(lam, base), X)[0]
                return ca.Function("hess_lag_base", [X, P, lam], [H])
            return ca.Function("points", [X, P], [s["points"]])
        m = self.mx
        X, P = m["X"], m["P"]
        if name == "g":
            return ca.Function("g", [X, P], [m["g"]])
        if name == "jac_g":
            return ca.Function("jac_g", [X, P], [m["jac_g"]])
        if name == "hess_lag":
            return ca.Function(
                "hess_lag", [X, P, m["lam_f"], m["lam_g"]], [m["hess_lag"]],
                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"],
            )  # fmt: skip
        if name == "pieces":
            return ca.Function("pieces", [X, P], [m["pieces"]])
        return ca.Function("jac_pieces", [X, P], [ca.jacobian(m["pieces"], X)])

    def _nodes(self, X, P):
        """The nodes ``[virtual, T_0, ..., T_k, ...]`` as expressions of ``x`` and ``p``."""
        lay, sl = self.layout, self.slices
        L = lay.link_length
        start, heading = P[sl["start"]], P[sl["heading"]]
        fixed = [start - L * heading] + [start + i * L * heading for i in range(lay.prefix + 1)]
        return fixed + [X[3 * i : 3 * i + 3] for i in range(lay.n_free)]

    @cached_property
    def small(self) -> dict:
        """The ``SX`` graph of the objective, the link, bend and goal rows and the corner
        samples (small: hundreds of operations)."""
        lay = self.layout
        L, k, prefix = lay.link_length, lay.k, lay.prefix
        sl = self.slices
        X = ca.SX.sym("x", self.n_x)
        P = ca.SX.sym("p", self.n_p)
        nodes = self._nodes(X, P)  # index 0 is the virtual node
        f = X[-1]
        link_row = LinkLength(L).function
        bend_row = Bend(L, lay.cos_max).function
        rows = [link_row(nodes[i], nodes[i + 1]) for i in range(prefix + 1, k + 1)]
        rows += [bend_row(nodes[c], nodes[c + 1], nodes[c + 2]) for c in range(prefix, k)]
        goal = GoalReach(L).function
        rows.append(goal(nodes[k], nodes[k + 1], f, P[sl["goal"]], P[sl["tol"]]))
        corner_pts = []
        for c in range(k):
            args = [nodes[c], nodes[c + 1], nodes[c + 2]]
            if c == k - 1:
                corner_pts.append(self.corner_last.points(*args, f))
            else:
                corner_pts.append(self.corner_mid.points(*args))
        w = P[sl["weights"]]
        obj = w[0] * L * f
        deltas = [(nodes[c + 2] - 2 * nodes[c + 1] + nodes[c]) / L for c in range(prefix, k)]
        obj += w[2] * sum(ca.dot(dd, dd) for dd in deltas)
        obj += w[1] * sum(
            ca.dot(d2 - d1, d2 - d1) for d1, d2 in zip(deltas[:-1], deltas[1:], strict=True)
        )
        if lay.deviation:
            ref = P[sl["ref"]]
            for i in range(lay.n_free):
                dv = nodes[prefix + 2 + i] - ref[3 * i : 3 * i + 3]
                obj += w[3] * ca.dot(dv, dv) / L**2
        return {
            "X": X,
            "P": P,
            "obj": obj,
            "base": ca.vertcat(*rows),
            "points": ca.vertcat(*corner_pts),
        }

    @cached_property
    def blocks(self) -> list:
        """The clearance rows as blocks of mapped calls of one row function.

        Each block is a dict: ``fn`` (the row function), ``pieces`` (its pieces), ``nz``
        (how many of its leading inputs are the node coordinates ``z``: 9, or 10 with
        ``f``), ``reduce`` (inputs shared by every call), ``rows`` (the stacked row of each
        call), ``xcols`` (``(calls, nz)`` column of ``x`` of every ``z`` entry, -1 for
        the fixed nodes) and ``args(X, P)`` (the MX inputs of the mapped call)."""
        lay, sl = self.layout, self.slices
        k, prefix = lay.k, lay.prefix
        types = _obstacle_types()
        n_fixed = prefix + 2  # the virtual node and T_0 .. T_prefix
        by_key, group_of = {}, {}
        for gi, g in enumerate(self.groups):
            group_of[g.start] = gi
            if g.name == "clearance":
                by_key[(g.corner, g.kind, g.slot)] = g.start
        piece_start = {}
        for j, gi in enumerate(self.piece_group):
            piece_start.setdefault(int(gi), j)

        def xcols(c, with_f):
            cols = []
            for idx in (c, c + 1, c + 2):
                i = idx - n_fixed
                cols += [3 * i + a if i >= 0 else -1 for a in range(3)]
            return cols + ([self.n_x - 1] if with_f else [])

        out = []
        mids = list(range(prefix, k - 1))
        for name, n in lay.slots:
            cls = types[name]
            for cc, corners, last in ((self.corner_mid, mids, False),
                                      (self.corner_last, [k - 1], True)):  # fmt: skip
                if not corners:
                    continue
                calls = [(c, s) for c in corners for s in range(n)]
                th0 = sl[("theta", corners[0], name)].start
                th1 = sl[("theta", corners[-1], name)].stop

                def args(X, P, calls=calls, th=(th0, th1), last=last, cls=cls):
                    nodes = self._nodes(X, P)
                    tri = [ca.horzcat(*[nodes[c + d] for c, _ in calls]) for d in range(3)]
                    extra = [ca.repmat(X[-1], 1, len(calls))] if last else []
                    rho = P[sl["rho"]]
                    rh = ca.horzcat(*[rho[c] for c, _ in calls])
                    m_total = P[sl["margin"]] + lay.link_radius
                    theta = ca.reshape(P[th[0] : th[1]], cls.N_PARAMS, len(calls))
                    return [*tri, *extra, rh, m_total, theta]

                nz = 10 if last else 9
                reduce = [False] * (nz // 3 + (1 if last else 0)) + [False, True, False]
                n_par = cls.N_PARAMS
                rows = np.array([by_key[(c, name, s)] for c, s in calls])
                out.append({
                    "kind": cls, "corner": cc,
                    "corners": np.array([c for c, _ in calls]),
                    "slots": np.array([s for _, s in calls]),
                    "theta_at": np.array([sl[("theta", c, name)].start + s * n_par
                                          for c, s in calls]),
                    "groups": np.array([group_of[r] for r in rows]),
                    "piece_start": np.array([piece_start[group_of[r]] for r in rows]),
                    "fn": cc.row(cls), "pieces": cc.node_pieces(cls), "nz": nz,
                    "derivatives": cc.row_derivatives(cls),
                    "reduce": reduce,
                    "rows": np.array([by_key[(c, name, s)] for c, s in calls]),
                    "xcols": np.array([xcols(c, last) for c, _ in calls], dtype=int),
                    "args": args,
                })  # fmt: skip
        if lay.mesh_points:
            Kp = lay.mesh_points
            corners = list(range(prefix, k))
            first, final = sl[("points", prefix)], sl[("points", k - 1)]

            def margs(X, P):
                nodes = self._nodes(X, P)
                B = ca.reshape(P[first.start : final.stop], 5 * Kp, len(corners))
                pts = ca.reshape(B[: 3 * Kp, :], 3, Kp * len(corners))
                cov, act = B[3 * Kp : 4 * Kp, :], B[4 * Kp :, :]
                tri = [ca.horzcat(*[nodes[c + d] for c in corners]) for d in range(3)]
                return [*tri, pts, cov, act, P[sl["margin"]]]

            out.append({
                "corners": np.array(corners),
                "fn": self.corner_mid.point_row(Kp), "pieces": self.corner_mid.point_pieces(Kp),
                "derivatives": self.corner_mid.row_derivatives(Kp),
                "nz": 9, "reduce": [False] * 6 + [True],
                "rows": np.array([by_key[(c, "mesh", -1)] for c in corners]),
                "xcols": np.array([xcols(c, False) for c in corners], dtype=int),
                "args": margs,
            })  # fmt: skip
        return out

    @cached_property
    def mx(self) -> dict:
        """The ``MX`` graph of every row and of its exact derivatives.

        The small rows are one ``SX`` call; each clearance block is a mapped call of its
        row function, of its gradient and of its Hessian (``CornerClearance.row_derivatives``,
        built once per row function); the Jacobian and the Lagrangian's Hessian are assembled
        from them by constant sparse matrices (each entry the sum of its contributions),
        so IPOPT gets the same exact derivatives CasADi's AD would give (tested), at the
        cost of one small Hessian per row."""
        import scipy.sparse as sp

        X = ca.MX.sym("x", self.n_x)
        P = ca.MX.sym("p", self.n_p)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_g)
        s = self.small
        Xs, Ps = s["X"], s["P"]
        nb = len(self.base_rows)
        # the small part: values, Jacobian and Hessian nonzeros with their positions
        Jb = ca.jacobian(s["base"], Xs)
        lb, lfs = ca.SX.sym("lam_b", nb), ca.SX.sym("lam_f")
        Hb = ca.triu(ca.hessian(lfs * s["obj"] + ca.dot(lb, s["base"]), Xs)[0])
        small = ca.Function("small", [Xs, Ps], [s["obj"], s["base"], ca.vertcat(*Jb.nonzeros())])
        small_hess = ca.Function("small_hess", [Xs, Ps, lfs, lb], [ca.vertcat(*Hb.nonzeros())])
        jb_r, jb_c = Jb.sparsity().get_triplet()
        hb_r, hb_c = Hb.sparsity().get_triplet()
        obj, base, jb = small(X, P)
        hb = small_hess(X, P, lam_f, lam_g[:nb])
        rows, pieces = [base], []
        jac_src = [(jb, np.array(jb_r), np.array(jb_c))]
        hess_src = [(hb, np.array(hb_r), np.array(hb_c))]
        for blk in self.blocks:
            n = len(blk["rows"])
            args = blk["args"](X, P)
            red = blk["reduce"]
            rows.append(ca.vec(blk["fn"].map(n, red, [False])(*args)))
            pieces.append(ca.vec(blk["pieces"].map(n, red, [False])(*args)))
            grad, hess = blk["derivatives"]
            G = grad.map(n, red, [False])(*args)  # (nz, n)
            lam = ca.reshape(lam_g[blk["rows"].tolist()], 1, n)
            H = hess.map(n, [*red, False], [False])(*args, lam)  # (ntri, n)
            nz, xc = blk["nz"], blk["xcols"]
            jac_src.append(
                (ca.vec(G), np.repeat(blk["rows"], nz), xc.reshape(-1))
            )  # column-major: entry a of call j at a + nz j
            ia, ib = np.triu_indices(nz)
            ca_, cb_ = xc[:, ia], xc[:, ib]
            ok = (ca_ >= 0) & (cb_ >= 0)
            r = np.where(ok, np.minimum(ca_, cb_), -1)
            c = np.where(ok, np.maximum(ca_, cb_), -1)
            hess_src.append((ca.vec(H), r.reshape(-1), c.reshape(-1)))
        g = ca.vertcat(*rows)
        J = _assemble(jac_src, (self.n_g, self.n_x), sp)
        Hl = _assemble(hess_src, (self.n_x, self.n_x), sp)
        return {
            "X": X,
            "P": P,
            "lam_f": lam_f,
            "lam_g": lam_g,
            "obj": obj,
            "g": g,
            "jac_g": J,
            "hess_lag": Hl,
            "pieces": ca.vertcat(*pieces) if pieces else ca.MX(0, 1),
        }

    def nlp_solver(self, ipopt: dict, jit: dict, callback=None) -> ca.Function:
        """IPOPT on this formulation: ``nlpsol`` over the functions of :meth:`function`
        (objective and rows, their gradient and Jacobian, the Lagrangian's Hessian, each
        cached), so creating it takes milliseconds and the solver object itself is not
        cached; ``callback`` becomes IPOPT's intermediate callback (CasADi's
        ``iteration_callback``, e.g. :class:`~hrm_opt.methods.traverse.nlp.DeadlineCallback`).
        """
        X = ca.MX.sym("x", self.n_x)
        P = ca.MX.sym("p", self.n_p)
        f, grad = self.function("f"), self.function("grad_f")
        g, jac = self.function("g"), self.function("jac_g")
        hess_lag = self.function("hess_lag")
        nlp = ca.Function("path_nlp_fg", [X, P], [f(X, P), g(X, P)], ["x", "p"], ["f", "g"])
        grad_f = ca.Function("nlp_grad_f", [X, P], [f(X, P), grad(X, P)],
                             ["x", "p"], ["f", "grad_f_x"])  # fmt: skip
        jac_g = ca.Function("nlp_jac_g", [X, P], [g(X, P), jac(X, P)],
                            ["x", "p"], ["g", "jac_g_x"])  # fmt: skip
        opts = {
            **jit,
            "print_time": False,
            "error_on_fail": False,
            "grad_f": grad_f,
            "jac_g": jac_g,
            "hess_lag": hess_lag,
            "ipopt": ipopt,
        }
        if callback is not None:
            opts["iteration_callback"] = callback
        return ca.nlpsol("path_nlp", "ipopt", nlp, opts)


_FORMULATIONS: dict = {}


def formulation(layout: PathLayout) -> PathFormulation:
    """The :class:`PathFormulation` of a layout, one per process."""
    f = _FORMULATIONS.get(layout)
    if f is None:
        if len(_FORMULATIONS) > 32:
            _FORMULATIONS.pop(next(iter(_FORMULATIONS)))
        f = _FORMULATIONS[layout] = PathFormulation(layout)
    return f


class PathOptProblem:
    """The path optimisation of one problem: a shared :class:`PathFormulation` and the
    problem's parameters (start, heading, goal, tolerance, margin, weights, the obstacles
    in their slots, the meshes' critical points).

    Parameters
    ----------
    problem : Problem
    initial : NodePath
        Warm start; fixes ``k`` and the straight prefix.
    options : PathOptOptions, optional
    scene : Scene, optional
        The obstacles (default ``problem.scene``); :meth:`set_scene` changes them later.
    layout_scenes : sequence of Scene, optional
        Scenes the layout must also fit (their obstacle types and, with ``options.slots
        > 0``, their counts of each type), so that :meth:`set_scene` can switch to any
        of them without new functions (the scenes after a problem's events).
    """

    def __init__(
        self,
        problem,
        initial: NodePath,
        options: PathOptOptions | None = None,
        scene=None,
        layout_scenes=(),
    ):
        t_build = time.perf_counter()
        self.problem = problem
        self.options = opts = options or PathOptOptions()
        robot = problem.robot
        self.L = L = float(robot.link_length)
        self.d_w = float(robot.link_radius)
        self.k = k = initial.k
        self.n_arm = robot.n_joints
        self.prefix = max(0, k - self.n_arm)
        self.heading = np.asarray(problem.heading, dtype=float)
        self.start = np.asarray(initial.nodes[0], dtype=float)
        self.goal = np.asarray(problem.task.goal, dtype=float)
        self.cos_max = float(np.cos(robot.max_bend.min()))
        self.goal_tol = (
            opts.goal_tolerance
            if opts.goal_tolerance is not None
            else 0.5 * float(problem.task.goal_tolerance)
        )
        self.scene = problem.scene if scene is None else scene
        self.n_free = k - self.prefix
        self.n_corners = k
        self._margin_total = opts.margin + self.d_w
        self._index_scene(self.scene)
        # the obstacles of every type any scene the layout must fit has, and how many
        self._type_counts: dict = {}
        meshes = bool(self.mesh_ids)
        for sc in (self.scene, *layout_scenes):
            counts: dict = {}
            for o in sc.obstacles:
                meshes |= not o.analytic
                if o.analytic:
                    counts[type(o).__name__] = counts.get(type(o).__name__, 0) + 1
            for name, n in counts.items():
                self._type_counts[name] = max(n, self._type_counts.get(name, 0))
        self.slot_overflow = False  # set when a corner has more nearby obstacles than slots
        slots = self._slot_counts(initial, (self.scene, *layout_scenes))
        self.layout = PathLayout(
            link_length=L,
            link_radius=self.d_w,
            n_arm=self.n_arm,
            cos_max=self.cos_max,
            k=k,
            slots=slots,
            mesh_points=opts.mesh_points if meshes else 0,
            envelope_samples=opts.envelope_samples,
            link_samples=opts.link_samples,
            sharpness=opts.softmin_sharpness,
            deviation=opts.w_deviation > 0,
            robot=str(robot.model.name),
        )
        self.form = form = formulation(self.layout)
        self.corner_mid, self.corner_last = form.corner_mid, form.corner_last
        self.groups, self.n_g, self.n_p = form.groups, form.n_g, form.n_p
        self.piece_group, self.piece_bias = form.piece_group, form.piece_bias
        self.n_pieces, self.base_rows = form.n_pieces, form.base_rows
        self.samples_per_corner = form.samples_per_corner
        self._corner_offsets = form.corner_offsets
        fixed = [self.start - L * self.heading] + [
            self.start + i * L * self.heading for i in range(self.prefix + 1)
        ]
        self.fixed_nodes = np.array(fixed)
        self._fill_slots()
        # the corner samples depend on x and on the start and heading only
        self._p_pose = np.zeros(self.n_p)
        self._p_pose[form.slices["start"]] = self.start
        self._p_pose[form.slices["heading"]] = self.heading
        points = form.function("points")
        self.points_fn = lambda x: points(x, self._p_pose)
        n_x = form.n_x
        self.lbx = np.full(n_x, -np.inf)
        self.ubx = np.full(n_x, np.inf)
        self.lbx[-1], self.ubx[-1] = 0.02, 1.0
        self._lbx0, self._ubx0 = self.lbx.copy(), self.ubx.copy()
        #: rows in force whatever the broad phase says (None: all); see :meth:`set_window`
        self.row_mask: np.ndarray | None = None
        #: the same for the link, bend and goal rows, in the order of :attr:`base_rows`
        self.base_keep: np.ndarray | None = None
        self.build_time_s = time.perf_counter() - t_build
        current_deadline().check("setting up the path problem")

    # ------------------------------------------------------------------ scene, window
    def _index_scene(self, scene) -> None:
        self.mesh_ids = [j for j, o in enumerate(scene.obstacles) if not o.analytic]
        by_type: dict = {}
        for j, o in enumerate(scene.obstacles):
            if o.analytic:
                by_type.setdefault(type(o).__name__, []).append(j)
        self._by_type = by_type

    def _fill_slots(self) -> None:
        """Slot -> obstacle: every obstacle of a type while they fit in its slots."""
        k = self.k
        self._point_source = {
            c: np.full(self.options.mesh_points, -1) for c in range(self.prefix, k)
        }
        self._slot_obstacle = {
            (c, name, s): (ids[s] if s < len(ids) else -1)
            for c in range(self.prefix, k)
            for name, n in self.layout.slots
            for ids in (self._by_type.get(name, []),)
            for s in range(n)
        }

    def fits(self, scene) -> bool:
        """Whether :meth:`set_scene` can take ``scene`` with this problem's functions:
        every analytic type it has has slots, and a mesh or cloud has surface points."""
        slotted = {name for name, _ in self.layout.slots}
        for o in scene.obstacles:
            if (o.analytic and type(o).__name__ not in slotted) or (
                not o.analytic and not self.layout.mesh_points
            ):
                return False
        return True

    def set_scene(self, scene) -> None:
        """Solve against ``scene`` from now on (same functions: the obstacles are
        parameters). ``scene`` must :meth:`fit <fits>` the layout.

        Raises
        ------
        ValueError
            It does not fit (an obstacle type without slots, a mesh without surface
            points).
        """
        if not self.fits(scene):
            raise ValueError("the scene has obstacle types the path problem has no rows for")
        self.scene = scene
        self._index_scene(scene)
        self._fill_slots()

    def node_column(self, j: int) -> int:
        """First column of node ``T_j`` in ``x`` (-1: a fixed node of the straight prefix)."""
        i = j - self.prefix - 1
        return 3 * i if 0 <= i < self.n_free else -1

    def set_window(self, x, free_nodes, free_fraction: bool) -> None:
        """Re-optimise only nodes ``free_nodes`` (indices ``j`` of ``T_j``) and, with
        ``free_fraction``, the goal fraction: every other variable is fixed at its value
        in ``x`` (``lbx = ubx``), and the rows that touch no free variable are switched
        off (:attr:`row_mask`, :attr:`base_keep`); ``free_nodes=None`` frees everything
        again. The functions stay the same (receding-horizon windows,
        :mod:`hrm_opt.methods.traverse.receding`)."""
        if free_nodes is None:
            self.lbx, self.ubx = self._lbx0.copy(), self._ubx0.copy()
            self.row_mask = self.base_keep = None
            return
        x = np.asarray(x, dtype=float)
        free = np.zeros(len(x), dtype=bool)
        free_node = np.zeros(self.k + 1, dtype=bool)
        for j in free_nodes:
            col = self.node_column(int(j))
            if col >= 0:
                free[col : col + 3] = True
                free_node[int(j)] = True
        free[-1] = bool(free_fraction)
        self.lbx = np.where(free, self._lbx0, x)
        self.ubx = np.where(free, self._ubx0, x)
        mask = np.zeros(self.n_g, dtype=bool)
        for grp in self.groups:
            for r in range(grp.stop - grp.start):
                nodes, uses_f = self._row_nodes(grp, r)
                mask[grp.start + r] = bool(free_node[nodes].any()) or (uses_f and free[-1])
        self.row_mask = mask
        self.base_keep = mask[self.base_rows]

    def _row_nodes(self, grp: RowGroup, r: int) -> tuple[list, bool]:
        """The nodes ``T_j`` row ``r`` of a group depends on, and whether it uses ``f``."""
        k, prefix = self.k, self.prefix
        if grp.name == "link":  # link i joins T_{i-1} and T_i
            i = prefix + 1 + r
            return [i - 1, i], False
        if grp.name == "goal":
            return [k - 1, k], True
        c = prefix + r if grp.name == "bend" else grp.corner  # at T_c
        nodes = [j for j in (c - 1, c, c + 1) if j >= 0]
        return nodes, grp.name == "clearance" and c == k - 1

    # ------------------------------------------------------------------ functions
    # each built (or loaded from the disk cache) on first use; see PathFormulation
    f_fn = property(lambda self: self.form.function("f"), doc="objective ``(x, p)``")
    grad_f_fn = property(lambda self: self.form.function("grad_f"))
    hess_f_fn = property(lambda self: self.form.function("hess_f"))
    g_fn = property(lambda self: self.form.function("g"), doc="every row ``(x, p)``")
    jac_g_fn = property(lambda self: self.form.function("jac_g"))
    base_fn = property(lambda self: self.form.function("base"), doc="link, bend, goal rows")
    jac_base_fn = property(lambda self: self.form.function("jac_base"))
    hess_lag_base_fn = property(lambda self: self.form.function("hess_lag_base"))
    pieces_fn = property(lambda self: self.form.function("pieces"), doc="clearance pieces")
    jac_pieces_fn = property(lambda self: self.form.function("jac_pieces"))

    # ------------------------------------------------------------------ variables
    def x_from_path(self, path: NodePath) -> np.ndarray:
        """Decision vector from a node path with the same ``k``."""
        return np.concatenate([path.nodes[self.prefix + 1 :].reshape(-1), [path.goal_fraction]])

    def path_from_x(self, x) -> NodePath:
        """Node path ``T_0 .. T_k`` from a decision vector."""
        x = np.asarray(x, dtype=float).reshape(-1)
        free = x[:-1].reshape(-1, 3)
        nodes = np.vstack([self.fixed_nodes[1:], free])
        return NodePath(nodes, self.L, float(np.clip(x[-1], 1e-6, 1.0)))

    def row_label(self, grp: RowGroup, row: int = 0) -> str:
        """What a row means, with the obstacle its slot holds now."""
        if grp.name != "clearance":
            return grp.labels[row]
        if grp.kind == "mesh":
            names = ", ".join(self.scene.obstacles[j].name for j in self.mesh_ids)
            return f"3DSE at T_{grp.corner} vs the surface of {names}"
        j = self.slot_obstacle(grp)
        name = self.scene.obstacles[j].name if j >= 0 else "an empty slot"
        return f"3DSE at T_{grp.corner} vs {name}"

    def slot_obstacle(self, grp: RowGroup) -> int:
        """Index of the obstacle a clearance row's slot holds now (-1: empty, or the
        surface-point row)."""
        if grp.name != "clearance" or grp.kind == "mesh":
            return -1
        return self._slot_obstacle.get((grp.corner, grp.kind, grp.slot), -1)

    def _corner(self, c: int):
        return self.corner_last if c == self.n_corners - 1 else self.corner_mid

    # ------------------------------------------------------------------ parameters
    def parameters(self, x, reference: NodePath | None = None) -> np.ndarray:
        """Parameter vector at iterate ``x``: reference nodes, sample cover ``rho``, the
        problem's start, heading, goal, tolerance, margin and weights, the obstacles in
        their slots, and the meshes' critical surface points with their cover radii."""
        sl = self.form.slices
        opts = self.options
        p = np.zeros(self.n_p)
        ref = reference.nodes[self.prefix + 1 :] if reference is not None else x[:-1].reshape(-1, 3)
        p[sl["ref"]] = np.asarray(ref).reshape(-1)
        pts = np.asarray(self.points_fn(x))
        rho = np.zeros(self.n_corners)
        for c in range(self.n_corners):
            q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
            rho[c] = self._corner(c).cover(q)
        p[sl["rho"]] = rho
        p[sl["start"]], p[sl["heading"]], p[sl["goal"]] = self.start, self.heading, self.goal
        p[sl["tol"]] = self.goal_tol
        p[sl["margin"]] = opts.margin
        p[sl["weights"]] = [opts.w_length, opts.w_smooth, opts.w_bend, opts.w_deviation]
        self._assign_slots(pts)
        types = _obstacle_types()
        for (c, name, s), j in self._slot_obstacle.items():
            cls = types[name]
            block = sl[("theta", c, name)]
            theta = self.scene.obstacles[j].params() if j >= 0 else cls.far_params()
            off = block.start + s * cls.N_PARAMS
            p[off : off + cls.N_PARAMS] = theta
        if self.mesh_ids:
            self._mesh_points(x, p)
        return p

    def _slot_counts(self, initial: NodePath, scenes) -> tuple:
        """``((type name, slots), ...)``: see :attr:`PathOptOptions.slots`; with
        ``slots = 0`` the most crowded corner of the warm start in any of ``scenes``."""
        opts = self.options
        nodes = np.vstack([self.start - self.L * self.heading, initial.nodes])
        grow = self.d_w + opts.near_distance
        out = []
        for name in sorted(self._type_counts):
            need = int(opts.slots) if opts.slots > 0 else 1
            for sc in scenes if opts.slots <= 0 else ():
                ids = [j for j, o in enumerate(sc.obstacles) if type(o).__name__ == name]
                if not ids:
                    continue
                lo_o, hi_o = sc.aabb_lower[ids], sc.aabb_upper[ids]
                for c in range(self.prefix, self.k):
                    tri = nodes[c : c + 3]
                    lo, hi = tri.min(axis=0) - grow, tri.max(axis=0) + grow
                    near = np.all((lo_o <= hi) & (hi_o >= lo), axis=1)
                    need = max(need, int(near.sum()))
            out.append((name, slot_count(min(need, self._type_counts[name]))))
        return tuple(out)

    def _assign_slots(self, pts) -> None:
        """Types with more obstacles than slots: each corner's slots hold its nearest
        obstacles of that type (AABB distance from the corner's samples)."""
        lay = self.layout
        for name, n in lay.slots:
            ids = self._by_type.get(name, [])
            if len(ids) <= n:
                continue
            lo_o, hi_o = self.scene.aabb_lower[ids], self.scene.aabb_upper[ids]
            for c in range(self.prefix, self.n_corners):
                q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
                lo, hi = q.min(axis=0), q.max(axis=0)
                gap = np.maximum(np.maximum(lo_o - hi, lo - hi_o), 0.0)
                order = np.argsort(np.linalg.norm(gap, axis=1), kind="stable")[:n]
                for s, i in enumerate(order):
                    self._slot_obstacle[(c, name, s)] = ids[int(i)]

    def _mesh_points(self, x, p) -> None:
        """Fill the surface-point parameters: for each corner, the meshes' surfaces are
        refined until every triangle's slack over the margin is at least its cover
        radius (:func:`~hrm_opt.constraints.corner_clearance.surface_clearance`); the
        vertices of triangles within ``mesh_band`` of the margin are the candidates,
        and the ``mesh_points`` most critical of them fill the slots, switched on."""
        from hrm_opt.constraints.corner_clearance import region_reach

        opts = self.options
        Kp = opts.mesh_points
        for c in range(self.prefix, self.n_corners):
            vals, _ = self._corner_inputs(x, c)
            nodes3 = np.array(vals[:3], dtype=float)
            cc = self.corner_mid
            reach = region_reach(nodes3, self.L, self.d_w)
            found = []
            for j in self.mesh_ids:
                res = surface_clearance(
                    self.scene.obstacles[j].surface,
                    lambda q, n=nodes3, cc=cc: cc.smooth_values(n, q),
                    nodes3[1], reach, opts.margin, refine=1.0, band=opts.mesh_band,
                )  # fmt: skip
                crit, g_c, cov = res.critical, res.g, res.cover
                if self.scene.obstacles[j].surface.points_only and len(crit):
                    # a cloud: its most critical point per cell a link radius wide, so the
                    # slots spread over the surface near the corner instead of one spot
                    keys = np.floor(crit / self.d_w).astype(np.int64)
                    order = np.lexsort((g_c - cov, *keys.T[::-1]))
                    _, first = np.unique(keys[order], axis=0, return_index=True)
                    pick = order[first]
                    crit, g_c, cov = crit[pick], g_c[pick], cov[pick]
                found += [(g - cv, pt, cv, j) for g, pt, cv in zip(g_c, crit, cov, strict=True)]
            found.sort(key=lambda e: e[0])
            found = found[:Kp]
            block = np.zeros(5 * Kp)
            pts = np.repeat(nodes3[1][None], Kp, axis=0)  # placeholders, switched off
            source = np.full(Kp, -1)
            for s, (_, pt, cv, j) in enumerate(found):
                pts[s], block[3 * Kp + s], block[4 * Kp + s], source[s] = pt, cv, 1.0, j
            block[: 3 * Kp] = pts.T.reshape(-1, order="F")
            p[self.form.slices[("points", c)]] = block
            self._point_source[c] = source

    def _corner_inputs(self, x, c):
        """Numeric inputs of corner ``c`` and the X columns they occupy (-1 = fixed)."""
        n_fixed = len(self.fixed_nodes)  # virtual node, T_0 .. T_prefix
        vals, cols = [], []
        for idx in (c, c + 1, c + 2):
            if idx < n_fixed:
                vals.append(self.fixed_nodes[idx])
                cols += [-1, -1, -1]
            else:
                i = idx - n_fixed
                vals.append(x[3 * i : 3 * i + 3])
                cols += [3 * i, 3 * i + 1, 3 * i + 2]
        if c == self.n_corners - 1:
            vals.append(np.array([x[-1]]))
            cols.append(len(x) - 1)
        return vals, np.array(cols)

    def active_pieces(self, x, p, active, band: float = np.inf, jacobian: bool = True):
        """Clearance pieces of the active (corner, obstacle) pairs.

        The same pieces as :attr:`pieces_fn` (tested equal), but only for the pairs in
        force, so the cost follows the nearby obstacles and not the whole scene. The
        analytic pairs are evaluated together, one mapped call per corner kind and
        obstacle type (the corners' samples and their Jacobians, then the pieces and
        their gradients), and chained in numpy.

        Returns
        -------
        values : (M,) array
            ``sd_j(x_k) - d_w - m - rho`` [m] of the pieces below ``band``.
        jac : (M, n) scipy.sparse.csr_matrix or None
        group : (M,) int array
            Row group of each piece.
        bias : (M,) array
            The soft-minimum bias of each piece's row.
        index : (M,) int array
            Position of each piece in the full :attr:`pieces_fn` vector.
        """
        import scipy.sparse as sp

        x = np.asarray(x, dtype=float)
        if not hasattr(self, "_piece_start"):
            self._piece_start = {
                gi: int(np.flatnonzero(self.piece_group == gi)[0])
                for gi in np.unique(self.piece_group)
            }
            self._row_group = {g.start: gi for gi, g in enumerate(self.groups)}
        parts = []  # (values (R,), jac (R, nz) or None, xcols (R, nz), group, bias, index)
        for blk in self.form.blocks:
            calls = np.flatnonzero(active[blk["rows"]])
            if not len(calls):
                continue
            if "kind" in blk:
                parts.append(self._block_pieces(blk, calls, x, p, band, jacobian))
            else:
                parts.append(self._mesh_pieces(blk, calls, x, p, band, jacobian))
        parts = [q for q in parts if len(q[0])]
        none = np.zeros(0, dtype=int)
        if not parts:
            jac = sp.csr_matrix((0, len(x))) if jacobian else None
            return np.zeros(0), jac, none, np.zeros(0), none
        values = np.concatenate([q[0] for q in parts])
        jac = None
        if jacobian:  # blocks differ in the width of z (9, or 10 with f): pad
            width = max(q[2].shape[1] for q in parts)
            J = np.concatenate([np.pad(q[1], ((0, 0), (0, width - q[1].shape[1]))) for q in parts])
            cols = np.concatenate(
                [np.pad(q[2], ((0, 0), (0, width - q[2].shape[1])), constant_values=-1)
                 for q in parts]
            )  # fmt: skip
            r, c = np.nonzero(cols >= 0)
            jac = sp.csr_matrix((J[r, c], (r, cols[r, c])), shape=(len(values), len(x)))
        group = np.concatenate([q[3] for q in parts])
        return (values, jac, group, np.concatenate([q[4] for q in parts]),
                np.concatenate([q[5] for q in parts]))  # fmt: skip

    def _mapped(self, key, fn, n):
        """An :class:`Evaluator` of ``fn`` mapped over ``n`` calls (made once per key and
        per power of two ``>= n``); returns ``(evaluator, padded n)``."""
        from hrm_opt.constraints.numeric import Evaluator

        size = 1 << max(0, int(n) - 1).bit_length()
        cache = self.form.__dict__.setdefault("_mapped_evaluators", {})
        ev = cache.get((key, size))
        if ev is None:
            reduce = [False] * fn.n_in()
            if key[0] == "pieces":  # the margin is shared
                reduce[2] = True
            ev = cache[(key, size)] = Evaluator(fn.map(size, reduce, [False] * fn.n_out()))
        return ev, size

    def _corner_samples(self, cc, corners, x, jacobian: bool):
        """Samples ``Q (n, K, 3)`` and (with ``jacobian``) ``d vec(Q) / d z (n, 3, K, nz)``
        of corners of one kind, and the ``x`` column of every ``z`` entry ``(n, nz)``."""
        n = len(corners)
        fn = cc.points_jacobian if jacobian else cc.points
        ev, size = self._mapped(("points", cc.last, jacobian), fn, n)
        nodes = np.vstack([self.fixed_nodes, x[:-1].reshape(-1, 3)])  # virtual, T_0, ...
        c = np.asarray(corners + [corners[-1]] * (size - n))  # padded with the last
        args = [nodes[c].T, nodes[c + 1].T, nodes[c + 2].T]
        if cc.last:
            args.append(np.full((1, size), x[-1]))
        out = ev(*args)
        xcols = self._corner_xcols(len(x))[np.asarray(corners)]
        if not cc.last:
            xcols = xcols[:, :9]
        K, nz = cc.K, xcols.shape[1]
        Q = out[0].reshape(K, size, 3)[:, :n].transpose(1, 0, 2)
        dQ = None
        if jacobian:
            dQ = out[1].reshape(3 * K, size, nz)[:, :n].transpose(1, 0, 2).reshape(n, 3, K, nz)
        return Q, dQ, xcols

    def _corner_xcols(self, n_x: int) -> np.ndarray:
        """``(k, 10)``: the ``x`` column of every entry of corner ``c``'s inputs
        ``(t_prev, t_corner, t_next, f)``, -1 for the fixed nodes (see
        :meth:`_corner_inputs`)."""
        if getattr(self, "_xcols", None) is None:
            rows = []
            for c in range(self.n_corners):
                cols = self._corner_inputs(np.zeros(n_x), c)[1]
                rows.append(np.append(cols, n_x - 1) if len(cols) == 9 else cols)
            self._xcols = np.array(rows)
        return self._xcols

    def _block_pieces(self, blk, calls, x, p, band, jacobian):
        """The pieces (and gradients) of the active calls of one analytic block."""
        cc, cls = blk["corner"], blk["kind"]
        sl = self.form.slices
        corner_of = blk["corners"][calls]
        corners, inv = np.unique(corner_of, return_inverse=True)
        Q, dQ, xcols = self._corner_samples(cc, corners.tolist(), x, jacobian)
        M, K = len(calls), cc.K
        fn = cc.pieces_gradient(cls) if jacobian else cc.pieces(cls)
        ev, size = self._mapped(("pieces", cc.last, cls.__name__, jacobian), fn, M)
        Qm = Q[inv]  # (M, K, 3)
        q_in = np.zeros((K, 3 * size))
        q_in[:, : 3 * M] = Qm.transpose(1, 0, 2).reshape(K, 3 * M)
        rho = np.zeros(size)
        rho[:M] = p[sl["rho"]][corner_of]
        theta = np.empty((cls.N_PARAMS, size))
        theta[:, M:] = cls.far_params()[:, None]
        theta[:, :M] = p[blk["theta_at"][calls][:, None] + np.arange(cls.N_PARAMS)].T
        out = ev(q_in, rho, self._margin_total, theta)
        v = out[0].reshape(K, size)[:, :M].T  # (M, K)
        keep = v < band
        m_idx, k_idx = np.nonzero(keep)
        J = None
        if jacobian:
            G = out[1].reshape(K, 3 * size)[:, : 3 * M].reshape(K, M, 3).transpose(1, 0, 2)
            dQm = dQ[inv]  # (M, 3, K, nz)
            J = np.einsum("ma,man->mn", G[m_idx, k_idx], dQm[m_idx, :, k_idx])
        group = blk["groups"][calls][m_idx]
        index = blk["piece_start"][calls][m_idx] + k_idx
        bias = np.full(len(m_idx), math.log(K) / self.options.softmin_sharpness)
        cols = xcols[inv][m_idx] if len(m_idx) else np.zeros((0, xcols.shape[1]), dtype=int)
        return v[keep], J, cols, group, bias, index

    def _mesh_pieces(self, blk, calls, x, p, band, jacobian):
        """The surface-point pieces (and gradients) of the active corners."""
        sl = self.form.slices
        Kp = self.options.mesh_points
        cc = self.corner_mid
        ev = cc.evaluator(("point_jac", Kp), lambda: cc.point_pieces_jacobian(Kp))
        out = ([], [], [], [], [], [])
        for j in calls:
            c = int(blk["corners"][j])
            vals, xcols = self._corner_inputs(x, c)
            blkp = p[sl[("points", c)]]
            P_pts = blkp[: 3 * Kp].reshape(3, Kp, order="F")
            v, Jn = ev(*vals[:3], P_pts, blkp[3 * Kp : 4 * Kp], blkp[4 * Kp :], self.options.margin)
            keep = np.flatnonzero(v < band)
            if not len(keep):
                continue
            gi = self._row_group[int(blk["rows"][j])]
            out[0].append(v[keep])
            if jacobian:  # the smooth form covers the full corner: no f
                J = np.zeros((len(keep), len(xcols)))
                J[:, :9] = Jn.reshape(Kp, 9)[keep]
                out[1].append(J)
            out[2].append(np.repeat(xcols[None], len(keep), axis=0))
            out[3].append(np.full(len(keep), gi))
            out[4].append(np.full(len(keep), math.log(Kp) / self.options.softmin_sharpness))
            out[5].append(self._piece_start[gi] + keep)
        if not out[0]:
            e = np.zeros(0)
            return e, None, np.zeros((0, 9), dtype=int), e.astype(int), e, e.astype(int)
        width = max(c.shape[1] for c in out[2])
        cols = [np.pad(c, ((0, 0), (0, width - c.shape[1])), constant_values=-1) for c in out[2]]
        J = None
        if jacobian:
            J = np.concatenate([np.pad(a, ((0, 0), (0, width - a.shape[1]))) for a in out[1]])
        return (np.concatenate(out[0]), J, np.concatenate(cols), np.concatenate(out[3]),
                np.concatenate(out[4]), np.concatenate(out[5]))  # fmt: skip

    def active_rows(self, x) -> np.ndarray:
        """Boolean mask of the constraint rows in force at iterate ``x`` (broad phase)."""
        mask = np.ones(self.n_g, dtype=bool)
        pts = np.asarray(self.points_fn(x))
        near = {}
        reach = self.options.near_distance + self.d_w
        for c in range(self.n_corners):
            q = pts[self._corner_offsets[c] : self._corner_offsets[c + 1]]
            near[c] = set(self.scene.nearby(q.min(axis=0), q.max(axis=0), reach).tolist())
        self._assign_slots(pts)
        for name, n in self.layout.slots:
            ids = set(self._by_type.get(name, []))
            if len(ids) > n and any(len(ids & near[c]) > n for c in near):
                self.slot_overflow = True
        for grp in self.groups:
            if grp.name != "clearance":
                continue
            if grp.kind == "mesh":  # the surface-point row: on when a mesh is near
                if not any(j in near[grp.corner] for j in self.mesh_ids):
                    mask[grp.start : grp.stop] = False
            elif self._slot_obstacle[(grp.corner, grp.kind, grp.slot)] not in near[grp.corner]:
                mask[grp.start : grp.stop] = False  # far, or an empty slot
        if self.row_mask is not None:  # a window: only the rows of its free variables
            mask &= self.row_mask
        return mask

    def bounds(self, active) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` with inactive rows free."""
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        for grp in self.groups:
            if not grp.equality:
                ubg[grp.start : grp.stop] = np.inf
        lbg[~active] = -np.inf
        ubg[~active] = np.inf
        return lbg, ubg

    # ------------------------------------------------------------------ diagnostics
    def violations(self, x, p, active=None) -> np.ndarray:
        """Constraint violation per row (0 when satisfied), in the rows' own units."""
        g = np.asarray(self.g_fn(x, p)).reshape(-1)
        lbg, ubg = self.bounds(np.ones(self.n_g, bool) if active is None else active)
        return np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0)

    def binding(self, x, p, active=None) -> str:
        """Label of the binding constraint.

        The most violated 3DSE clearance row if any is violated (which corner, which
        obstacle), else the most violated other row, else the tightest inequality.
        """
        v = self.violations(x, p, active)
        g = np.asarray(self.g_fn(x, p)).reshape(-1)
        clear = np.zeros(self.n_g, bool)
        ineq = np.zeros(self.n_g, bool)
        for grp in self.groups:
            if grp.name == "clearance":
                clear[grp.start : grp.stop] = True
            if not grp.equality:
                ineq[grp.start : grp.stop] = True
        if np.any(v[clear] > 0):
            row = int(np.argmax(np.where(clear, v, -1.0)))
        elif v.max() > 0:
            row = int(np.argmax(v))
        else:
            if active is not None:
                ineq &= active
            row = int(np.argmin(np.where(ineq, g, np.inf)))
        for gi, grp in enumerate(self.groups):
            if grp.start <= row < grp.stop:
                unit = " m" if grp.name == "clearance" else ""
                label = self.row_label(grp, row - grp.start)
                if grp.name == "clearance" and grp.kind == "mesh":  # name the mesh
                    v = np.asarray(self.pieces_fn(x, p)).reshape(-1)[self.piece_group == gi]
                    j = int(self._point_source[grp.corner][int(np.argmin(v))])
                    if j >= 0:
                        label = f"3DSE at T_{grp.corner} vs {self.scene.obstacles[j].name}"
                return f"{label} (value {g[row]:.4g}{unit})"
        return f"row {row}"


def plan_from_solution(problem, po, out, initial, reference_curve_, timings, stats, name, t_solve):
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


_SOLVERS: dict = {}


def cached_solver(kind: str, problem, initial: NodePath, key_options, build):
    """The solver ``build()`` of one problem, node count and options, built once per
    process (``kind`` keeps the NLP's and the SQP's apart); returns ``(solver, built)``.

    Keyed by the problem object and its content hash, the node count ``k`` and the
    options that shape the functions."""
    key = (kind, id(problem), problem.content_hash, initial.k, key_options)
    if key in _SOLVERS:
        return _SOLVERS[key], False
    solver = build()
    if len(_SOLVERS) > 16:
        _SOLVERS.pop(next(iter(_SOLVERS)))
    _SOLVERS[key] = solver
    return solver, True


def prebuild_path_problem(problem, opts, seed: int, get_solver) -> float:
    """Build (or load) an optimiser's functions for a problem without solving it: the warm
    start fixes the node count and the slots, then ``get_solver`` builds what the solve
    would; returns the seconds it took (0 when nothing was there to build)."""
    from hrm_opt.methods.warm_start import initial_path

    initial, _, _, _ = initial_path(problem, opts.warm_start, seed)
    if initial is None:
        return 0.0
    solver, built = get_solver(problem, initial, opts)
    return solver.build_time_s if built else 0.0


def solve_path_problem(problem, opts, seed: int, get_solver, label: str, solver_stats) -> PathPlan:
    """What the optimisers share: warm start, the cached solver, the timed solve, the plan.

    Parameters
    ----------
    problem : Problem
    opts : PathOptOptions subclass
        With ``warm_start``.
    seed : int
    get_solver : callable
        ``get_solver(problem, initial, opts) -> (solver, built)``; the solver has
        ``po`` (:class:`PathOptProblem`), ``build_time_s`` and
        ``solve(x0, reference, opts) -> dict``.
    label : str
        Name in messages (``"IPOPT"``, ``"SQP"``).
    solver_stats : callable
        ``solver_stats(out, t_solve) -> dict`` of the solver's own statistics.

    Returns
    -------
    PathPlan
        ``FAILED`` with the phase named when ``opts.time_limit`` (or the caller's tighter
        budget, :mod:`hrm_opt.methods.deadline`) is reached before the plan is made.
    """
    known: dict = {}  # the timings so far, for a run stopped by its time limit
    try:
        with time_budget(opts.time_limit):
            return _solve_path_problem(problem, opts, seed, get_solver, label, solver_stats,
                                       known)  # fmt: skip
    except TimeLimitReached as exc:
        t0 = known.pop("solve_t0", None)  # the solver had started: its time so far
        if t0 is not None:
            known["solve_s"] = time.perf_counter() - t0
        t0 = known.pop("build_t0", None)  # stopped while loading or building
        if t0 is not None:
            known["build_s"] = time.perf_counter() - t0
        return PathPlan(
            None,
            Status.FAILED,
            f"{label}: {exc}",
            solve_time_s=known.get("solve_s", 0.0),
            timings=known,
            stats={"time_limit_s": exc.limit_s, "time_limit_phase": exc.phase},
        )


def _solve_path_problem(problem, opts, seed, get_solver, label, solver_stats, known) -> PathPlan:
    from hrm_opt.methods.warm_start import initial_path

    initial, ref_curve, timings, error = initial_path(problem, opts.warm_start, seed)
    if initial is None:
        return PathPlan(None, Status.INFEASIBLE, f"no reference: {error}", timings=timings)
    warm = timings.pop("warm_start", opts.warm_start)
    timings = {k: v for k, v in timings.items() if isinstance(v, int | float)}
    known.update(timings)
    current_deadline().check(f"computing the {warm} warm start")
    known["build_t0"] = time.perf_counter()  # a build stopped by the time limit is timed too
    solver, built = get_solver(problem, initial, opts)
    known.pop("build_t0")
    timings["build_s"] = solver.build_time_s if built else 0.0
    known.update(timings)
    t0 = known["solve_t0"] = time.perf_counter()
    solver.po.slot_overflow = False
    out = solver.solve(solver.po.x_from_path(initial), initial, opts)
    rebuild = 0.0
    if solver.po.slot_overflow and not opts.slots:
        # a corner came near more obstacles of a type than it has slots: again, with a
        # slot for every obstacle (another layout, cached like the first)
        every = max(len(ids) for ids in solver.po._by_type.values())
        opts = dataclasses.replace(opts, slots=every)
        solver, built = get_solver(problem, initial, opts)
        rebuild = solver.build_time_s if built else 0.0
        timings["build_s"] += rebuild
        out = solver.solve(solver.po.x_from_path(initial), initial, opts)
    t_solve = time.perf_counter() - t0 - rebuild
    timings["solve_s"] = t_solve
    stats = {**solver_stats(out, t_solve), "k": initial.k, "warm_start": warm}
    stats["slots"] = ", ".join(f"{n} {name.lower()}" for name, n in solver.po.layout.slots)
    return plan_from_solution(
        problem, solver.po, out, initial, ref_curve, timings, stats, label, t_solve
    )
