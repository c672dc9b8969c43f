"""Rough tip references for traverses: waypoints, the paper's sine, or an OMPL plan.

The paper plans the reference *without* inflating obstacles (RRT with angle
constraints, then A*). hrm_opt plans the tip's path in R^3 with OMPL (RRTConnect by
default): a state is valid when its clearance from every obstacle is at least
``margin`` (0 for the reference; the inflation baseline passes its inflation), the
path is simplified by OMPL, and then **filleted**: every corner of the simplified
polyline (including the one at ``T_0``, where the path leaves the straight arm) is
replaced by a circular arc of radius ``R = L_D / (2 sin(theta / 2))`` with
``theta = bend_margin * theta_max``. Nodes ``L_D`` apart on an arc of that radius deflect
by exactly ``theta``, and chords across an arc-line junction deflect less, so the
discretised path respects the bend limit. The filleted curve is checked densely for
clearance; if it collides (or a segment is too short for its fillets) the planner runs
again with the next seed, up to ``attempts`` times. Deterministic for a given seed.

The base travels along its heading, so only the last ``N`` links of a path may leave
the base's line (the arm has ``N`` links). When the planned part needs more, the tip
first runs straight along the heading (the *straight entry*) and the planner starts from
the end of that run; the entry is lengthened until the planned part fits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hrm_opt.constants import PLANNERS
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.tracking import resample_polyline as resample
from hrm_opt.methods.deadline import current_deadline
from hrm_opt.ranges import MAX_MARGIN, MAX_TIME_LIMIT, SEED_MAX, check_ranges, option

__all__ = [
    "ReferencePath",
    "PlannerOptions",
    "plan_reference",
    "reference_curve",
    "fillet_polyline",
    "min_fillet_radius",
    "PointClearance",
]


@dataclass(frozen=True)
class PlannerOptions:
    """Options of the OMPL reference planner.

    Attributes
    ----------
    planner : str
        ``rrtconnect`` (default), ``rrt``, ``rrtstar``, ``prm``, ``bitstar``; one of:
        rrtconnect, rrt, rrtstar, prm, bitstar.
    time_limit : float
        Planning time limit per attempt [s]. Default 2; range (0, 86400] s.
    seed : int
        Random seed (OMPL's global RNG). Default 0; range [0, 4294967295].
    range : float or None
        Planner step [m]; default a third of the link length; range (0, 10] m.
    resolution : float
        Motion-checking step [m]. Default 0.004; range [1e-05, 0.1] m.
    margin : float
        Required clearance of the tip path [m]. Default 0 (no inflation); range
        [0, 1] m.
    bend_margin : float
        Fraction of the bend limit the discretised reference may use. Default 0.9; range
        (0, 1].
    attempts : int
        Planner runs (seeds ``seed, seed+1, ...``) before giving up. Default 5; range
        [1, 1000].
    padding : float
        Planning bounds: scene AABB grown by this [m]. Default 0.3; range [0, 10] m.
    smoothing_rounds : int
        Rounds of OMPL's validity-preserving B-spline smoothing tried before the fillet
        fallback. Default 2; range [0, 100].
    slack_links : int
        Links of the arm kept free for later detours: the planned winding part must fit
        in ``N - slack_links`` links. Default 0; range [0, 100].
    """

    planner: str = option(PLANNERS[0], choices=PLANNERS)
    time_limit: float = option(2.0, gt=0.0, le=MAX_TIME_LIMIT, unit="s")
    seed: int = option(0, ge=0, le=SEED_MAX)
    range: float | None = option(None, gt=0.0, le=10.0, unit="m", kind=float)
    resolution: float = option(0.004, ge=1e-5, le=0.1, unit="m")
    margin: float = option(0.0, ge=0.0, le=MAX_MARGIN, unit="m")
    bend_margin: float = option(0.9, gt=0.0, le=1.0)
    attempts: int = option(5, ge=1, le=1000)
    padding: float = option(0.3, ge=0.0, le=10.0, unit="m")
    smoothing_rounds: int = option(2, ge=0, le=100)
    slack_links: int = option(0, ge=0, le=100)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class ReferencePath:
    """A tip reference from ``T_0`` towards the goal.

    Attributes
    ----------
    curve : (m, 3) array
        Dense polyline samples of the reference [m], starting at ``T_0``.
    waypoints : (w, 3) array
        The (simplified) planner waypoints before filleting [m].
    status : str
        ``"ok"`` or ``"failed"``.
    message : str
    planning_time_s : float
    stats : dict
    """

    curve: np.ndarray
    waypoints: np.ndarray
    status: str = "ok"
    message: str = ""
    planning_time_s: float = 0.0
    stats: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class PointClearance:
    """Clearance of points from a scene, fast for single points (coal broad phase).

    Points inside a non-convex mesh (whose coal distance is not signed) are detected by
    the generalized winding number.
    """

    def __init__(self, scene):
        import coal

        self.scene = scene
        self._coal = coal
        self._probe = coal.CollisionObject(coal.Sphere(1e-9), coal.Transform3s())
        self._manager = scene._manager
        self._meshes = [
            (i, o) for i, o in enumerate(scene.obstacles) if o.kind == "mesh" and not o.convex
        ]

    def __call__(self, p) -> float:
        """Signed clearance of point ``p`` (3,) [m] (``inf`` in an empty scene)."""
        if not len(self.scene):
            return math.inf
        p = np.asarray(p, dtype=float)
        self._probe.setTranslation(p)
        self._probe.computeAABB()
        cb = self._coal.DistanceCallBackDefault()
        self._manager.distance(self._probe, cb)
        d = float(cb.data.result.min_distance)
        for i, mesh in self._meshes:
            lo, hi = self.scene.aabb_lower[i], self.scene.aabb_upper[i]
            if np.all(p >= lo) and np.all(p <= hi) and mesh.winding_number(p[None])[0] > 0.5:
                return -abs(d)
        return d


def min_fillet_radius(link_length: float, max_bend: float) -> float:
    """Smallest arc radius [m] whose ``L_D``-chords deflect by at most ``max_bend`` [rad]."""
    return link_length / (2.0 * math.sin(max_bend / 2.0))


def _arc_points(v, a, b, radius, spacing):
    """Fillet of the corner at ``v`` between unit directions ``a`` (in) and ``b`` (out).

    Returns the tangent points and samples of the arc, or None for a straight corner.
    """
    cos_t = float(np.clip(a @ b, -1.0, 1.0))
    theta = math.acos(cos_t)
    if theta < 1e-9:
        return None
    t = radius * math.tan(theta / 2.0)
    p_in, p_out = v - t * a, v + t * b
    bis = b - a
    bis /= np.linalg.norm(bis)
    center = v + bis * radius / math.cos(theta / 2.0)
    u0 = (p_in - center) / radius
    u1 = (p_out - center) / radius
    n = max(2, int(math.ceil(radius * theta / spacing)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    # slerp between u0 and u1 (angle theta)
    sin_th = math.sin(theta)
    arc = center + radius * (np.sin((1 - s) * theta) * u0 + np.sin(s * theta) * u1) / sin_th
    return t, arc


def fillet_polyline(points, radius: float, spacing: float, heading=None) -> np.ndarray:
    """Replace the corners of a polyline by circular arcs of one radius.

    Parameters
    ----------
    points : (w, 3) array_like
        Polyline vertices [m].
    radius : float
        Fillet radius [m].
    spacing : float
        Sampling step of the output [m].
    heading : (3,) array_like, optional
        Direction the curve must leave the first point with (the straight arm). The
        curve then runs straight along ``heading`` from the first point to a new corner
        ``V`` placed so that its fillet starts exactly at the first point.

    Returns
    -------
    (m, 3) array
        Dense samples of the filleted curve, starting at ``points[0]``.

    Raises
    ------
    BadInputError
        If two neighbouring fillets overlap (a segment is too short for them), or the
        first segment turns too sharply off ``heading``.
    """
    P = np.asarray(points, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-12])
    P = P[keep]
    if len(P) < 2:
        return P.copy()
    if heading is not None:
        h = np.asarray(heading, dtype=float)
        h = h / np.linalg.norm(h)
        c = _entry_tangent(P[1] - P[0], h, radius)
        if c > 1e-12:
            P = np.vstack([P[0], P[0] + c * h, P[1:]])
    seg = np.diff(P, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    dirs = seg / seg_len[:, None]
    used_start = np.zeros(len(seg))
    used_end = np.zeros(len(seg))
    arcs = {}
    for i in range(1, len(P) - 1):
        res = _arc_points(P[i], dirs[i - 1], dirs[i], radius, spacing)
        if res is None:
            continue
        t, arc = res
        used_end[i - 1] = t
        used_start[i] = t
        arcs[i] = arc
    for j in range(len(seg)):
        if used_start[j] + used_end[j] > seg_len[j] + 1e-9:
            a, b = (np.round(P[j], 3).tolist(), np.round(P[j + 1], 3).tolist())
            raise BadInputError(
                f"the corners at {a} and {b} are {seg_len[j]:.3f} m apart, too close for "
                f"their fillets of radius {radius:.3f} m (the bend limit), which need "
                f"{used_start[j] + used_end[j]:.3f} m",
                field="points",
            )
    out = [P[:1]]
    for j in range(len(seg)):
        a = P[j] + used_start[j] * dirs[j]
        b = P[j + 1] - used_end[j] * dirs[j]
        length = float(np.linalg.norm(b - a))
        if length > 1e-12:
            n = max(1, int(math.ceil(length / spacing)))
            s = np.arange(1, n + 1)[:, None] / n
            out.append(a + s * (b - a))
        if j + 1 in arcs:
            out.append(arcs[j + 1][1:])
    curve = np.vstack(out)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(curve, axis=0), axis=1) > 1e-12])
    return curve[keep]


def _summarise(reasons: list[str], last: int = 3) -> str:
    """The last ``last`` distinct failure reasons of ``"seed <s>: <reason>"`` lines, each
    with the seeds that gave it (``"seeds 0, 1, 2: <reason>"``)."""
    seeds: dict[str, list[str]] = {}
    for line in reasons:
        head, _, reason = line.partition(": ")
        seeds.setdefault(reason, []).append(head.removeprefix("seed "))
    parts = [
        f"seed{'s' if len(s) > 1 else ''} {', '.join(s)}: {reason}"
        for reason, s in list(seeds.items())[-last:]
    ]
    return "; ".join(parts)


def _entry_tangent(d, h, radius: float) -> float:
    """Tangent length ``c`` of the corner ``V = P0 + c h`` that leaves ``P0`` along ``h``
    and turns, on an arc of ``radius`` starting at ``P0``, straight towards ``P0 + d``.

    In the plane of ``h`` and ``d`` (``x`` along ``h``, ``y`` towards ``d``; ``d = (u, w)``,
    the arc's centre at ``(0, R)``) the arc turns by the ``phi`` with
    ``u sin(phi) + (R - w) cos(phi) = R`` whose tangent line reaches ``d`` forwards, and
    ``c = R tan(phi / 2)``.

    Raises
    ------
    BadInputError
        ``d`` lies inside the arc's circle or behind the start (a turn of half a circle or
        more): no arc of that radius reaches it.
    """
    d = np.asarray(d, dtype=float)
    u = float(d @ h)
    perp = d - u * h
    w = float(np.linalg.norm(perp))
    R = float(radius)
    rho = math.hypot(u, R - w)
    if w <= 1e-12 and u >= 0.0:
        return 0.0
    if rho > R:
        beta = math.atan2(R - w, u)
        base = math.asin(R / rho)
        best = math.inf
        for phi in (base - beta, math.pi - base - beta):
            phi %= 2.0 * math.pi
            point = np.array([R * math.sin(phi), R - R * math.cos(phi)])
            ahead = (np.array([u, w]) - point) @ np.array([math.cos(phi), math.sin(phi)])
            if ahead >= -1e-12 and phi < best:
                best = phi
        if best < math.pi - 1e-6:
            return R * math.tan(best / 2.0)
    off = math.degrees(math.atan2(w, u))
    raise BadInputError(
        f"the reference cannot leave the straight arm towards {np.round(d, 3).tolist()} m "
        f"from the tip ({off:.0f} deg off the base heading): a turn within the bend limit "
        f"needs a radius of {R:.3f} m",
        field="points",
    )


def _fillet_with_clearance(waypoints, heading, r_min, clearance, margin, spacing):
    """Fillet with the largest radius (<= 4 r_min, >= r_min) that keeps clearance.

    Returns ``(curve, radii)`` or ``(None, reason)``.
    """
    try:
        curve = fillet_polyline(waypoints, r_min, spacing, heading=heading)
    except BadInputError as exc:
        return None, exc.reason
    for p in curve:
        if clearance(p) < margin:
            return None, f"filleted reference passes within {margin:.3f} m of an obstacle"
    return curve, r_min


def _bounds(scene, points, padding):
    pts = np.asarray(points, dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if len(scene):
        slo, shi = scene.bounds()
        lo, hi = np.minimum(lo, slo), np.maximum(hi, shi)
    return lo - padding, hi + padding


def _ompl_plan(start, goal, scene, clearance, opts: PlannerOptions, seed: int, step: float):
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    # OMPL ignores seed 0 and takes 32 bits: seeds 0 .. 2**32 - 2 map to 1 .. 2**32 - 1
    ou.RNG.setSeed(int(seed) % SEED_MAX + 1)
    lo, hi = _bounds(scene, [start, goal], opts.padding)
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    margin = opts.margin

    def valid(state) -> bool:
        return clearance((state[0], state[1], state[2])) >= margin

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    extent = float(np.linalg.norm(hi - lo))
    si.setStateValidityCheckingResolution(min(0.5, opts.resolution / extent))
    s, g = space.allocState(), space.allocState()
    for i in range(3):
        s[i] = float(start[i])
        g[i] = float(goal[i])
    ss.setStartAndGoalStates(s, g)
    name = opts.planner.lower()
    planner = {
        "rrtconnect": og.RRTConnect,
        "rrt": og.RRT,
        "rrtstar": og.RRTstar,
        "prm": og.PRM,
        "bitstar": og.BITstar,
    }[name](si)
    if hasattr(planner, "setRange"):
        planner.setRange(float(opts.range or step))
    ss.setPlanner(planner)
    ss.setup()
    # no longer than the run's time budget leaves (hrm_opt.methods.deadline)
    status = ss.solve(current_deadline().cap(opts.time_limit))
    if not ss.haveExactSolutionPath():
        return None, status.asString()
    ss.simplifySolution()
    path = ss.getSolutionPath()
    waypoints = np.array([[st[i] for i in range(3)] for st in path.getStates()])
    smoothed = []
    simplifier = og.PathSimplifier(si)
    for _ in range(max(1, opts.smoothing_rounds)):
        # B-spline smoothing that keeps the path valid (OMPL checks every change)
        simplifier.smoothBSpline(path, 3)
        smoothed.append(np.array([[st[i] for i in range(3)] for st in path.getStates()]))
    return (waypoints, smoothed), status.asString()


def plan_reference(problem, options: PlannerOptions | None = None) -> ReferencePath:
    """Plan a tip reference for a traverse with OMPL, simplify it and fillet it.

    Parameters
    ----------
    problem : Problem
    options : PlannerOptions, optional
        Defaults from ``[task.reference]`` of the problem where given.

    Returns
    -------
    ReferencePath
        With ``status == "failed"`` and a message when no valid reference was found.
    """
    opts = options or PlannerOptions()
    robot = problem.robot
    t0 = time.perf_counter()
    start = robot.nodes(robot.neutral())[-1]
    goal = np.asarray(problem.task.goal, dtype=float)
    clearance = PointClearance(problem.scene)
    if clearance(start) < opts.margin:
        return ReferencePath(
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            "failed",
            f"the tip's start {start.round(4).tolist()} is within {opts.margin:.3f} m of an "
            "obstacle",
            time.perf_counter() - t0,
        )
    if clearance(goal) < opts.margin:
        return ReferencePath(
            np.zeros((0, 3)),
            np.zeros((0, 3)),
            "failed",
            f"the goal is within {opts.margin:.3f} m of an obstacle",
            time.perf_counter() - t0,
        )
    L = robot.link_length
    bend_limit = opts.bend_margin * float(robot.max_bend.min())
    r_min = min_fillet_radius(L, bend_limit)
    heading = problem.heading
    n_arm = max(1, robot.n_joints - opts.slack_links)
    reasons = []
    deadline = current_deadline()
    for attempt in range(opts.attempts):
        seed = opts.seed + attempt
        prefix = 0.0  # straight run of the tip along the heading before the planned part
        for _ in range(6):
            entry = start + prefix * heading
            if prefix > 0 and not _segment_clear(start, entry, clearance, opts.margin, L / 20):
                reasons.append(f"seed {seed}: the straight entry of {prefix:.3f} m is blocked")
                break
            deadline.check(f"planning the reference (OMPL, seed {seed})")
            plan, status = _ompl_plan(entry, goal, problem.scene, clearance, opts, seed, L / 3.0)
            deadline.check(f"planning the reference (OMPL, seed {seed})")
            if plan is None:
                reasons.append(f"seed {seed}: {status}")
                break
            pts, smoothed = plan
            planned, info = None, ""
            for candidate in smoothed:
                curve_c = resample(candidate, L / 20)
                if _max_bend(curve_c, heading, L) <= bend_limit:
                    planned = curve_c
                    break
            if planned is None:
                planned, info = _fillet_with_clearance(
                    pts, heading, r_min, clearance, opts.margin, L / 20
                )
            if planned is None:
                reasons.append(f"seed {seed}: {info}")
                break
            from hrm_opt.geometry.tracking import discretize, polyline_length

            k = discretize(planned, L).k
            if k <= n_arm:
                curve = planned
                if prefix > 0:
                    n = max(2, int(math.ceil(prefix / (L / 20))) + 1)
                    line = start + np.linspace(0.0, prefix, n)[:, None] * heading
                    curve = np.vstack([line[:-1], planned])
                return ReferencePath(
                    curve,
                    np.vstack([start, pts]) if prefix > 0 else pts,
                    "ok",
                    f"OMPL {opts.planner}: {status}",
                    time.perf_counter() - t0,
                    {
                        "attempts": attempt + 1,
                        "waypoints": len(pts),
                        "fillet_radius_m": r_min,
                        "straight_entry_m": prefix,
                        "reference_length_m": polyline_length(curve),
                    },
                )
            prefix += (k - n_arm) * L
        else:
            reasons.append(f"seed {seed}: could not fit the winding part into {n_arm} links")
    return ReferencePath(
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        "failed",
        "no valid reference: " + _summarise(reasons),
        time.perf_counter() - t0,
        {"attempts": opts.attempts},
    )


def _max_bend(curve, heading, L) -> float:
    """Largest deflection [rad] of the curve's ``L``-spaced nodes, the entry included."""
    from hrm_opt.geometry.tracking import deflection_angles, discretize

    nodes = discretize(curve, L).nodes
    full = np.vstack([nodes[0] - L * np.asarray(heading), nodes])
    bends = deflection_angles(full)
    return float(bends.max()) if len(bends) else 0.0


def _segment_clear(a, b, clearance, margin, step) -> bool:
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    return all(clearance(p) >= margin for p in a + np.linspace(0, 1, n)[:, None] * (b - a))


def reference_curve(problem, options: PlannerOptions | None = None) -> ReferencePath:
    """The tip reference of a traverse problem, whatever its ``[task.reference]`` kind.

    ``waypoints``: ``T_0``, the waypoints, the goal - filleted like a planned path.
    ``sine``: eq. (17) along the base heading from ``T_0``, ``y = A sin(2 pi s / wavelength
    + phase)`` in the horizontal plane, then straight to the goal if it is not the end.
    ``planner``: :func:`plan_reference` with the file's planner options.
    """
    robot = problem.robot
    ref = problem.task.reference
    start = robot.nodes(robot.neutral())[-1]
    goal = np.asarray(problem.task.goal, dtype=float)
    heading = problem.heading
    L = robot.link_length
    t0 = time.perf_counter()
    if ref.kind == "planner":
        opts = options or PlannerOptions(
            planner=ref.planner, time_limit=ref.time_limit, seed=ref.seed, range=ref.range
        )
        return plan_reference(problem, opts)
    if ref.kind == "sine":
        lateral = np.cross([0.0, 0.0, 1.0], heading)
        s = np.linspace(0.0, ref.length, max(200, int(ref.length / (L / 40))))
        phase = math.radians(ref.phase_deg)
        y = ref.amplitude * (np.sin(2 * math.pi * s / ref.wavelength + phase) - math.sin(phase))
        curve = start + s[:, None] * heading + y[:, None] * lateral
        if np.linalg.norm(curve[-1] - goal) > 1e-9:
            curve = np.vstack([curve, goal])
        return ReferencePath(
            curve, curve[[0, -1]], "ok", "sine, eq. (17)", time.perf_counter() - t0
        )
    pts = np.vstack([start, ref.points, goal])
    r_min = min_fillet_radius(L, 0.9 * float(robot.max_bend.min()))
    try:
        curve = fillet_polyline(pts, r_min, L / 20, heading=heading)
    except BadInputError as exc:
        raise BadInputError(
            f"the tip, the waypoints and the goal cannot be filleted: {exc.reason}",
            source=problem.source,
            field="task.reference.points",
        ) from None
    return ReferencePath(curve, pts, "ok", "waypoints, filleted", time.perf_counter() - t0)
