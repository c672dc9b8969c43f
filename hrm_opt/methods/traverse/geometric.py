"""``geometric``: the paper's Algorithm 1, 3DSE-based node update with a rotation search.

The reference is planned without inflation and discretised (eq. (12)). Corner by
corner, the 3DSE of the nodes ``(T_{c-1}, T_c, T_{c+1})`` is tested against the obstacles
(see :func:`get_checker`). When it
collides, ``T_c`` is rotated about ``T_{c-1}`` (rotation radius ``L_D``) by ``theta``,
growing in steps of ``delta_theta`` up to ``max_rotations`` steps, and ``T_{c+1}`` is put on
the segment ``T'_c T_{c+q}`` at distance ``L_D`` (eq. (14), ``q`` grown while that does not
clear the corner, and ``T_{c+q}`` shifted along with ``T_c`` when the reference itself grazes
the obstacle); the nodes after it are
re-discretised along ``T'_{c+1}, T_{c+q}, T_{c+q+1}, ..., goal``. The first candidate whose
3DSEs at ``T_{c-1}``, ``T_c`` and ``T_{c+1}`` are clear and whose bends are within the
limit is kept, and the sweep moves on to the next corner.

Deviations from the printed pseudo-code, all in the direction of its evident intent:

* the loop runs ``while d_et > D`` (the printed ``while d_et < D`` would never start), and
  stops at the last corner;
* the update direction "outward from the collision area" is chosen: the rotation turns
  the link ``T_{c-1} T_c`` away from the deepest obstacle point inside the 3DSE, about the
  axis ``u x w`` (``u`` the link direction, ``w`` the component of ``T_c - p`` normal to it);
  if that side fails up to the largest angle the opposite side is tried, then the two
  directions normal to that plane (a 3D path may need to go over or under);
* rotating ``T_c`` also changes the 3DSE at ``T_{c-1}``; candidates are accepted only if
  that one stays clear too, and the bend limit is checked at ``T_{c-1}``, ``T_c``, ``T_{c+1}``;
* when ``T_c`` cannot move (``T_0``, or the straight entry on the base line) the next node
  ``T_{c+1}`` is rotated about ``T_c`` instead;
* the collision test is the 3DSE corner clearance of the constraint layer, the very
  functions the optimisers use, evaluated as numbers
  (:class:`~hrm_opt.constraints.corner_clearance.SceneClearance`): analytic obstacles'
  smooth signed distances at boundary samples of the swept region, made conservative
  by half the sample gap; meshes by the smooth form of the 3DSE over their refined
  surface. It accounts for the link radius exactly as the links' capsules do.

Geometric and fast, as the paper claims: no optimisation, only envelope tests. The
rotation search of one side is vectorised (:class:`_SideSearch`): every step's rotated node
and every variant's first re-discretised nodes and bends at once, the corner clearances
in blocks with a broad phase, taken in the printed order; only the candidate kept is
re-discretised to the goal. It keeps the very candidate the printed step-by-step loop
keeps (a test runs both).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from hrm_opt.constants import GEOMETRIC_MARGIN
from hrm_opt.constraints.corner_clearance import SceneClearance
from hrm_opt.geometry.tracking import (
    NodePath,
    deflection_angles,
    discretize,
    march_nodes_batch,
)
from hrm_opt.methods.base import PathPlan
from hrm_opt.methods.deadline import current_deadline
from hrm_opt.methods.options import as_options
from hrm_opt.methods.reference import PlannerOptions, reference_curve
from hrm_opt.methods.registry import register_method
from hrm_opt.ranges import MAX_MARGIN, SEED_MAX, check_ranges, option
from hrm_opt.result import Status
from hrm_opt.robot.model import rotation_about

__all__ = [
    "GeometricOptions",
    "GeometricPlusOptions",
    "solve_geometric",
    "solve_geometric_plus",
    "update_nodes",
]


@dataclass(frozen=True)
class GeometricOptions:
    """Parameters of Algorithm 1.

    Attributes
    ----------
    delta_theta_deg : float
        Rotation search step ``delta theta`` [deg]. Default 2; range (0, 30] deg.
    max_rotations : int
        Rotation steps per side ``I_m``. Default 30 (up to 60 deg); range [1, 1000].
    lookahead : int
        ``q``: the following node is put on the segment towards ``T_{c+q}`` (eq. (14)).
        Default 3; range [1, 100].
    margin : float
        Clearance required between a 3DSE and the obstacles [m]. Default 0.002; range
        [0, 1] m.
    max_updates : int
        Cap on the number of corners updated. Default 200; range [1, 100000].
    slack_links : int
        Links kept free for detours when the reference is planned (only the last ``N``
        links may leave the base line). Default 1; range [0, 100].
    lookahead_search : int
        If the segment towards ``T_{c+q}`` does not clear the corner, ``q+1 .. q+this``
        are tried too. Default 3; range [0, 100].
    backtrack : int
        When no rotation of the node clears a corner, rotate up to this many nodes before
        it instead, one at a time, nearest first (``geometric+``). Default 0, the
        printed rule; range [0, 100].
    reference_clearance : float or None
        The planned reference keeps ``d_w`` plus this from the obstacles [m]. Default
        None: no clearance at all (the printed rule, no inflation); range [0, 1] m.
    restarts : int
        When Algorithm 1 fails, plan the reference again with other seeds and run it
        again, up to this many times (planned references only). Default 0; range
        [0, 100].
    """

    delta_theta_deg: float = option(2.0, gt=0.0, le=30.0, unit="deg")
    max_rotations: int = option(30, ge=1, le=1000)
    lookahead: int = option(3, ge=1, le=100)
    margin: float = option(GEOMETRIC_MARGIN, ge=0.0, le=MAX_MARGIN, unit="m")
    max_updates: int = option(200, ge=1, le=100000)
    slack_links: int = option(1, ge=0, le=100)
    lookahead_search: int = option(3, ge=0, le=100)
    backtrack: int = option(0, ge=0, le=100)
    reference_clearance: float | None = option(None, ge=0.0, le=MAX_MARGIN, unit="m", kind=float)
    restarts: int = option(0, ge=0, le=100)

    def __post_init__(self) -> None:
        check_ranges(self)


def _axes(nodes, moving, p_obs):
    """Rotation axes of ``T_moving`` about ``T_{moving-1}``: outward from the obstacle
    point ``p_obs`` first, then the other side, then the two directions normal to that
    plane (a 3D path may need to go over or under)."""
    pivot = nodes[moving - 1]
    u = nodes[moving] - pivot
    u /= np.linalg.norm(u)
    w = nodes[moving] - p_obs
    w = w - (w @ u) * u
    if np.linalg.norm(w) < 1e-9:
        w = np.cross(u, [0.0, 0.0, 1.0])
    w /= np.linalg.norm(w)
    axis = np.cross(u, w)
    axis /= np.linalg.norm(axis)
    return [axis, -axis, w, -w]


def _corner_nodes(nodes, c, virtual):
    prev = virtual if c == 0 else nodes[c - 1]
    return prev, nodes[c], nodes[c + 1]


def _retail_curve(head, tail_targets, goal):
    """The polyline ``head[-1] -> tail_targets -> goal`` the nodes after ``head`` follow
    (repeated points dropped).

    The path's last node ``T_k`` lies beyond the goal (the tip stops on the last link), so
    it is not a target: the polyline ends at the goal.
    """
    curve = np.vstack([head[-1:], tail_targets[:-1], goal[None]])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(curve, axis=0), axis=1) > 1e-12])
    return curve[keep]


def _retail(head, curve, L, goal):
    """The candidate path: ``head``, then the nodes re-discretised along ``curve``
    (:func:`_retail_curve`)."""
    if len(curve) < 2:
        return NodePath(np.array(head), L, 1.0)
    tail = discretize(curve, L, end=goal)
    return NodePath(np.vstack([head[:-1], tail.nodes]), L, tail.goal_fraction)


_AHEAD = 4  # re-discretised nodes a candidate's batched test needs: T_m .. T_{m+3}
# (its bends and corners read T_{m-2} .. T_{m+2}; a T_{m+3} shows that none is the last)


def update_nodes(
    path: NodePath,
    checker: SceneClearance,
    heading,
    max_bend: float,
    goal,
    options: GeometricOptions,
    fixed: int = 0,
) -> tuple[NodePath, dict]:
    """Run Algorithm 1 on a discretised path; see the module docstring.

    Parameters
    ----------
    path : NodePath
        Initial nodes ``T_0 .. T_k`` (``T_0`` fixed).
    checker : SceneClearance
        The 3DSE corner clearance against the scene (the constraint layer's, as numbers).
    heading : (3,) array
        Base heading; the virtual node behind ``T_0`` is ``T_0 - L h``.
    max_bend : float
        Bend limit [rad].
    goal : (3,) array
    options : GeometricOptions
    fixed : int
        Nodes ``T_0 .. T_fixed`` may not move (the straight entry).

    Returns
    -------
    path : NodePath
    info : dict
        ``clear`` (bool), ``message``, ``updates``, ``checks``, ``corner``/``obstacle`` of
        a failure.
    """
    L = path.link_length
    goal = np.asarray(goal, dtype=float)
    h = np.asarray(heading, dtype=float)
    virtual = path.nodes[0] - L * h
    margin = options.margin
    updates = 0
    cur = path
    c = 0
    deadline = current_deadline()  # a warm start's budget (hrm_opt.methods.deadline)

    def clear_at(nodes, cc):
        if cc < 0 or cc >= len(nodes) - 1:
            return math.inf, None, -1
        v = checker.corner(
            *_corner_nodes(nodes, cc, virtual),
            last=cc == len(nodes) - 2,
            threshold=margin,
            cutoff=margin,
        )
        return v.value, v.point, v.obstacle

    while c < cur.k:
        nodes = cur.nodes
        d, p_obs, j = clear_at(nodes, c)
        if d >= margin:
            c += 1
            continue
        deadline.check(f"updating nodes (Algorithm 1, update {updates + 1})")
        if updates >= options.max_updates:
            return cur, {
                "clear": False,
                "message": f"update cap reached at corner T_{c}",
                "updates": updates,
                "checks": checker.calls,
                "corner": c,
                "obstacle": j,
            }
        if c < fixed:
            name = checker.scene.obstacles[j].name if j >= 0 else "?"
            return cur, {
                "clear": False,
                "message": f"the straight entry collides with '{name}' at T_{c}",
                "updates": updates,
                "checks": checker.calls,
                "corner": c,
                "obstacle": j,
            }
        # the node to rotate and its pivot (T_0 and the straight entry cannot move)
        moving = c if c > fixed else fixed + 1
        accepted = None
        for mv in range(moving, max(moving - options.backtrack, fixed + 1) - 1, -1):
            search = _SideSearch(cur, c, mv, virtual, goal, max_bend, options, checker)
            for ax in _axes(nodes, mv, p_obs):
                found = search.first(ax)
                if found is not None:
                    accepted = search.candidate(ax, *found)
                    break
            if accepted is not None:
                moving = mv
                break
        updates += 1
        if accepted is None:
            name = checker.scene.obstacles[j].name if j >= 0 else "?"
            return cur, {
                "clear": False,
                "message": (
                    f"3DSE at T_{c} collides with '{name}' (clearance {d * 1000:.1f} mm) and no "
                    f"rotation of T_{moving} up to "
                    f"{options.max_rotations * options.delta_theta_deg:.0f} deg clears it"
                ),
                "updates": updates,
                "checks": checker.calls,
                "corner": c,
                "obstacle": j,
            }
        cur = accepted
        c = max(moving - 1, 0)  # re-check from the corner that moved
    return cur, {"clear": True, "message": "", "updates": updates, "checks": checker.calls}


class _SideSearch:
    """The rotation search of one update on one side (one rotation axis), vectorised.

    The printed rule tries rotation steps ``n = 1 .. I_m`` in turn and, for each, the
    eq. (14) variants ``(q, shift)`` in turn, and keeps the first candidate whose bends
    and 3DSEs pass. Here every step's rotated node, the first re-discretised nodes of
    every variant (:func:`~hrm_opt.geometry.tracking.march_nodes_batch`) and their bends
    are computed at once, and the corner clearances in blocks
    (:meth:`~hrm_opt.constraints.corner_clearance.SceneClearance.corners`), in the printed
    order, until the first candidate passes; that one is then built node by node
    (:meth:`candidate`) exactly as the printed loop builds it. A candidate whose tail is
    too short for the batched test (the path ends within ``T_{m+3}``) is tested that way
    too."""

    def __init__(self, path, c, moving, virtual, goal, max_bend, options, checker):
        self.nodes, self.k = path.nodes, path.k
        self.c, self.m = c, moving
        self.virtual, self.goal = virtual, goal
        self.max_bend, self.options, self.checker = max_bend, options, checker
        self.L = path.link_length
        self.margin = options.margin
        self.step = math.radians(options.delta_theta_deg)
        self.pivot = self.nodes[moving - 1]
        u = self.nodes[moving] - self.pivot
        self.u = u / np.linalg.norm(u)
        q = options.lookahead
        self.variants = [
            (qq, dx) for qq in range(q, q + options.lookahead_search + 1) for dx in (0.0, 1.0)
        ]

    def rotated(self, ax, n_step: int) -> np.ndarray:
        """``T'_m``: ``T_m`` rotated by ``n_step`` steps about ``ax`` through ``T_{m-1}``."""
        return self.pivot + self.L * (rotation_about(ax, n_step * self.step) @ self.u)

    def tail(self, qq: int, dx: float, shift: np.ndarray) -> np.ndarray:
        """The eq. (14) targets ``T_{m+q}, ...`` of a variant, shifted with ``T_m`` by
        ``dx`` (fading out towards the goal); ``shift`` ``(3,)`` or a stack ``(S, 3)``."""
        nodes, m, k = self.nodes, self.m, self.k
        target_idx = min(m + qq, k)
        if target_idx <= m:
            return np.zeros(shift.shape[:-1] + (0, 3))
        tail = np.broadcast_to(nodes[target_idx:], shift.shape[:-1] + nodes[target_idx:].shape)
        if dx and target_idx < k:
            fade = np.linspace(1.0, 0.0, tail.shape[-2])[:, None]
            return tail + dx * fade * shift[..., None, :]
        return tail.copy()

    def candidate(self, ax, n_step: int, v: int) -> NodePath:
        """The candidate of step ``n_step`` and variant ``v``, re-discretised to the goal."""
        head = np.array(list(self.nodes[: self.m]) + [self.rotated(ax, n_step)])
        qq, dx = self.variants[v]
        curve = _retail_curve(head, self.tail(qq, dx, head[-1] - self.nodes[self.m]), self.goal)
        return _retail(head, curve, self.L, self.goal)

    def _bends_ok(self, cn) -> np.ndarray:
        """Bends at ``T_{m-1}, T_m, T_{m+1}`` within the limit, for candidates given by
        their nodes ``T_{m-2} .. T_{m+2}`` ``(..., 5, 3)`` (``T_{-1}`` the virtual node)."""
        return np.all(deflection_angles(cn) <= self.max_bend + 1e-9, axis=-1)

    def _passes(self, cand: NodePath) -> bool:
        """The printed test of one whole candidate (bends, then its corners' 3DSEs)."""
        m, c, margin = self.m, self.c, self.margin
        full = np.vstack([self.virtual, cand.nodes])
        bends = deflection_angles(full)
        lo, hi = max(m - 1, 0), min(max(m, c) + 1, len(bends) - 1)
        if not np.all(bends[lo : hi + 1] <= self.max_bend + 1e-9):
            return False
        # the printed rule's corners: T_c, and with a backtrack T_m .. T_c (the corner
        # T_{m-1} behind the moved node is tested first, in first())
        for cc in range(c if c <= m else m, c + 1):
            if cc < len(cand.nodes) - 1:
                t = (self.virtual if cc == 0 else cand.nodes[cc - 1], *cand.nodes[cc : cc + 2])
                v = self.checker.corner(*t, last=cc == len(cand.nodes) - 2, threshold=margin,
                                        cutoff=margin)  # fmt: skip
                if v.value < margin:
                    return False
        return True

    def first(self, ax):
        """``(n_step, v)`` of the first candidate on this side that passes, or None."""
        nodes, m, c, L, margin = self.nodes, self.m, self.c, self.L, self.margin
        S, V = self.options.max_rotations, len(self.variants)
        new_m = np.array([self.rotated(ax, n) for n in range(1, S + 1)])  # (S, 3)
        # the corner behind T'_m depends on the rotation only: every step's at once, or,
        # where corners are costly (meshes, point clouds), step by step as the printed
        # loop reaches it
        lazy = self.checker.has_meshes
        behind_needed = 0 <= m - 1 < c
        prev = self.virtual if m == 1 else nodes[m - 2]
        alive, seen = None, {}
        if behind_needed and not lazy:
            S3 = (S, 3)
            alive = self.checker.corners(
                np.broadcast_to(prev, S3), np.broadcast_to(nodes[m - 1], S3), new_m, margin
            )
            alive = alive >= margin
            if not alive.any():
                return None

        def behind_ok(s) -> bool:
            if not behind_needed:
                return True
            if alive is not None:
                return bool(alive[s])
            if s not in seen:
                v = self.checker.corner(prev, nodes[m - 1], new_m[s], threshold=margin,
                                        cutoff=margin)  # fmt: skip
                seen[s] = v.value >= margin
            return seen[s]

        if c > m:  # a node before the corner moved (backtrack): candidate by candidate
            for s in range(S):
                if not behind_ok(s):
                    continue
                for v in range(V):
                    if self._passes(self.candidate(ax, s + 1, v)):
                        return s + 1, v
            return None
        shift = new_m - nodes[m]
        # per variant: the test's nodes T_{m-2} .. T_{m+2}, whether it is batched
        rows = np.empty((S, V, 5, 3))
        rows[:, :, 0], rows[:, :, 1], rows[:, :, 2] = prev, nodes[m - 1], new_m[:, None]
        batched = np.zeros((S, V), dtype=bool)
        for v, (qq, dx) in enumerate(self.variants):
            tail = self.tail(qq, dx, shift)  # (S, T, 3)
            curve = np.concatenate(
                [new_m[:, None], tail[:, :-1], np.broadcast_to(self.goal, (S, 1, 3))], axis=1
            )
            seg = np.linalg.norm(np.diff(curve, axis=1), axis=2)
            ahead, count = march_nodes_batch(curve, L, _AHEAD)
            batched[:, v] = (count == _AHEAD) & np.all(seg > 1e-12, axis=1)
            rows[:, v, 3:] = ahead[:, 1:3]
        ok = np.where(batched, self._bends_ok(rows), True)
        # the corner being fixed: T_c = T'_m (c = m), or T_c = T_{m-1} (the straight entry)
        corner = rows[:, :, 1:4] if c == m else rows[:, :, 0:3]
        pending: list = []

        def flush():
            if not pending:
                return None
            cells = np.array(pending)
            t = corner[cells[:, 0], cells[:, 1]]
            clear = self.checker.corners(t[:, 0], t[:, 1], t[:, 2], margin) >= margin
            pending.clear()
            if clear.any():
                s, v = cells[int(np.argmax(clear))]
                return int(s) + 1, int(v)
            return None

        block = 1 if lazy else _CORNER_BLOCK
        for s, v in zip(*np.nonzero(ok), strict=True):  # in the printed order
            if not behind_ok(int(s)):
                continue
            if batched[s, v]:
                pending.append((s, v))
                if len(pending) < block:
                    continue
                found = flush()
            else:
                found = flush()
                if found is None and self._passes(self.candidate(ax, int(s) + 1, int(v))):
                    found = int(s) + 1, int(v)
            if found is not None:
                return found
        return flush()


_CORNER_BLOCK = 16  # candidates whose corner is tested per call


def get_checker(problem) -> SceneClearance:
    """The 3DSE corner clearance of the problem's scene and robot, as numbers."""
    robot = problem.robot
    return SceneClearance(problem.scene, robot.link_length, robot.link_radius).build()


@dataclass(frozen=True)
class GeometricPlusOptions(GeometricOptions):
    """:class:`GeometricOptions` of ``geometric+``: Algorithm 1 with what its rules allow
    beyond the printed version (issue 18's study of the failures on tight gaps, where
    every failure was "no rotation of T_c clears it").

    Defaults differ from ``geometric`` in five fields: ``backtrack = 2`` (rotate one of the
    two nodes before the corner when the corner's own node cannot clear it),
    ``lookahead = 1`` with ``lookahead_search = 5`` (eq. (14)'s target ``T_{c+q}`` from
    the very next node on, so a detour rejoins the reference as soon as it can),
    ``reference_clearance = 0.005`` m (the reference keeps ``d_w + 5 mm``, so its nodes
    start outside the obstacles' reach; where no passage is that wide, the reference is
    planned without clearance) and ``restarts = 3`` (up to three more
    references from other seeds when Algorithm 1 fails).

    Attributes
    ----------
    backtrack : int
        Default 2; range [0, 100].
    lookahead : int
        Default 1; range [1, 100].
    lookahead_search : int
        Default 5; range [0, 100].
    reference_clearance : float or None
        Default 0.005 m; range [0, 1] m.
    restarts : int
        Default 3; range [0, 100].
    printed_first : bool
        Run the printed rule (``geometric``'s defaults, with this ``margin`` and
        ``slack_links``) first and keep its path when it clears; the rules above only
        where it fails. So ``geometric+`` solves whatever ``geometric`` solves, with the
        same path. Default True.
    """

    backtrack: int = option(2, ge=0, le=100)
    lookahead: int = option(1, ge=1, le=100)
    lookahead_search: int = option(5, ge=0, le=100)
    reference_clearance: float | None = option(0.005, ge=0.0, le=MAX_MARGIN, unit="m", kind=float)
    restarts: int = option(3, ge=0, le=100)
    printed_first: bool = option(True)


def solve_geometric(problem, options=None, seed: int = 0) -> PathPlan:
    """Plan the reference, then Algorithm 1; see the module docstring."""
    return _solve(problem, as_options(GeometricOptions, options, "methods.geometric"), seed)


def solve_geometric_plus(problem, options=None, seed: int = 0) -> PathPlan:
    """``geometric+``: Algorithm 1 with :class:`GeometricPlusOptions`.

    The plan's ``timings`` (and ``solve_time_s``) add up every attempt (the printed rule's
    and each reference's); ``stats`` describe the attempt returned, with ``rule``
    (``"printed"`` or ``"plus"``) and ``references`` (which reference of that rule gave
    it). The printed attempt uses ``geometric``'s defaults except ``margin`` and
    ``slack_links``."""
    opts = as_options(GeometricPlusOptions, options, "methods.geometric+")
    return _solve(problem, opts, seed)


def _solve(problem, opts: GeometricOptions, seed: int) -> PathPlan:
    """Reference, then Algorithm 1, again from another reference on a failure
    (``restarts``)."""
    ref_spec = problem.task.reference
    tries = opts.restarts + 1 if ref_spec.kind == "planner" else 1
    timings = {"reference_s": 0.0, "build_s": 0.0, "solve_s": 0.0}
    if getattr(opts, "printed_first", False):
        printed = GeometricOptions(margin=opts.margin, slack_links=opts.slack_links)
        plan = _solve_once(problem, printed, seed, 0, timings)
        plan.stats["references"] = 1
        plan.stats["rule"] = "printed"
        if plan.status is Status.SUCCESS:
            return plan
    plan = None
    for attempt in range(tries):
        plan = _solve_once(problem, opts, seed, attempt, timings)
        plan.stats["references"] = attempt + 1
        plus = isinstance(opts, GeometricPlusOptions)
        plan.stats["rule"] = "plus" if plus else "printed"
        if plus:
            what = f"Algorithm 1 (geometric+ rules, reference {attempt + 1}):"
            plan = dataclasses.replace(plan, message=plan.message.replace("Algorithm 1:", what, 1))
        if plan.status is Status.SUCCESS:
            break
    return plan


def _solve_once(problem, opts: GeometricOptions, seed: int, attempt: int, timings) -> PathPlan:
    robot = problem.robot
    ref_spec = problem.task.reference
    planner_opts = None
    if ref_spec.kind == "planner":
        clearance = opts.reference_clearance
        planner_opts = PlannerOptions(
            planner=ref_spec.planner,
            time_limit=ref_spec.time_limit,
            # each restart's seeds after those the planner itself may try
            seed=(seed + attempt * PlannerOptions().attempts) % (SEED_MAX + 1),
            range=ref_spec.range,
            slack_links=opts.slack_links,
            margin=0.0 if clearance is None else robot.link_radius + clearance,
        )
    ref = reference_curve(problem, planner_opts)
    timings["reference_s"] += ref.planning_time_s
    if not ref.ok and planner_opts is not None and planner_opts.margin > 0:
        # no passage keeps that clearance: the printed reference (no inflation)
        planner_opts = dataclasses.replace(planner_opts, margin=0.0)
        ref = reference_curve(problem, planner_opts)
        timings["reference_s"] += ref.planning_time_s
    if not ref.ok:
        return PathPlan(None, Status.INFEASIBLE, f"no reference: {ref.message}", timings=timings)
    t0 = time.perf_counter()
    checker = get_checker(problem)
    timings["build_s"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    path = discretize(ref.curve, robot.link_length, end=problem.task.goal)
    fixed = int(round(ref.stats.get("straight_entry_m", 0.0) / robot.link_length))
    new_path, info = update_nodes(
        path,
        checker,
        problem.heading,
        float(robot.max_bend.min()),
        problem.task.goal,
        opts,
        fixed=fixed,
    )
    timings["solve_s"] += time.perf_counter() - t0
    elapsed = timings["solve_s"]
    stats = {
        "updates": info["updates"],
        "envelope_checks": info["checks"],
        "k": new_path.k,
        **ref.stats,
    }
    if not info["clear"]:
        # where it stopped, for the viewer: the nodes as far as Algorithm 1 got, the
        # corner whose 3DSE collides and the obstacle (not a path: nothing certified)
        stats["failed_nodes"] = np.asarray(new_path.nodes, dtype=float).round(6).tolist()
        if "corner" in info:
            j = info.get("obstacle", -1)
            stats["failed_corner"] = int(info["corner"])
            stats["failed_obstacle"] = checker.scene.obstacles[j].name if j >= 0 else ""
        return PathPlan(
            None,
            Status.FAILED,
            f"Algorithm 1: {info['message']}",
            solve_time_s=elapsed,
            reference=ref.curve,
            timings=timings,
            stats=stats,
        )
    return PathPlan(
        new_path,
        Status.SUCCESS,
        f"Algorithm 1: {info['updates']} node update(s), every 3DSE clear by "
        f"{opts.margin * 1000:.1f} mm",
        solve_time_s=elapsed,
        reference=ref.curve,
        timings=timings,
        stats=stats,
    )


register_method(
    "geometric",
    "traverse",
    GeometricOptions,
    solve_geometric,
    color="#1f77b4",
    summary="the paper's Algorithm 1: 3DSE checks with node rotations and eq. (14)",
)
register_method(
    "geometric+",
    "traverse",
    GeometricPlusOptions,
    solve_geometric_plus,
    color="#393b79",
    summary="Algorithm 1 with backtracking, eq. (14) from the next node, a reference clear "
    "of d_w, and restarts",
)
