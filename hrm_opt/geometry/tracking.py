"""Trajectory discretisation (eq. (12)) and sliding-window follow-the-leader tracking (eq. (13)).

Discretisation puts nodes ``T_0 .. T_k`` on a reference curve with
``|T_i - T_{i-1}| = L_D`` exactly, by sphere-polyline intersection (not arc-length
steps). Tracking moves the mobile base a distance ``d_B`` along its heading and lets
every link slide along the node polyline with both ends on it (follow the leader):
node ``P_0`` is the base, each following node is the first point of the polyline, ahead
of the previous node, at distance ``L_D`` from it. That gives the whole-body
configuration ``q(d_B)`` through :meth:`HRM.q_from_nodes`.

The polyline the arm follows is the *track*: the arm's initial straight nodes (the
base's line of travel) followed by the planned nodes ``T_1 .. T_k`` beyond the tip
``T_0``. The base can only travel along its heading, so the part of the track the base
node passes over must be straight; :class:`SlidingWindow` reports it when it is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = [
    "NodePath",
    "discretize",
    "march_nodes",
    "march_nodes_batch",
    "polyline_length",
    "resample_polyline",
    "SlidingWindow",
    "deflection_angles",
]


def polyline_length(points) -> float:
    """Length of a polyline ``(m, 3)`` [m]."""
    p = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def resample_polyline(points, spacing: float) -> np.ndarray:
    """Points along a polyline at most ``spacing`` [m] apart, vertices kept."""
    p = np.asarray(points, dtype=float)
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.vstack(out)


def deflection_angles(nodes) -> np.ndarray:
    """Deflection ``alpha_i`` at every interior node of a polyline, eq. (13), [rad].

    ``nodes`` is ``(n, 3)``, or a stack ``(..., n, 3)`` of polylines (angles ``(..., n - 2)``,
    each computed exactly as for its polyline alone)."""
    d = np.diff(np.asarray(nodes, dtype=float), axis=-2)
    n = np.linalg.norm(d, axis=-1)
    d = d / np.where(n > 0, n, 1.0)[..., None]
    return np.arccos(np.clip(np.sum(d[..., :-1, :] * d[..., 1:, :], axis=-1), -1.0, 1.0))


@dataclass(frozen=True)
class NodePath:
    """Path nodes ``T_0 .. T_k`` with ``|T_i - T_{i-1}| = L_D``, and where the tip stops.

    Attributes
    ----------
    nodes : (k+1, 3) array
        The nodes, world [m]. ``T_0`` is the tip at the start of the traverse.
    link_length : float
        ``L_D`` [m].
    goal_fraction : float
        The tip stops at ``T_{k-1} + goal_fraction (T_k - T_{k-1})`` (in ``(0, 1]``), so the
        path need not be a whole number of links long.
    """

    nodes: np.ndarray
    link_length: float
    goal_fraction: float = 1.0

    @property
    def k(self) -> int:
        """Number of links ``k`` of the path."""
        return len(self.nodes) - 1

    @property
    def end(self) -> np.ndarray:
        """Where the tip stops, [m]."""
        if self.k == 0:
            return self.nodes[0]
        return self.nodes[-2] + self.goal_fraction * (self.nodes[-1] - self.nodes[-2])

    @property
    def length(self) -> float:
        """Length of the tip's path from ``T_0`` to :attr:`end`, [m]."""
        if self.k == 0:
            return 0.0
        return (self.k - 1 + self.goal_fraction) * self.link_length

    @property
    def deflections(self) -> np.ndarray:
        """Deflection at ``T_1 .. T_{k-1}``, [rad]."""
        return deflection_angles(self.nodes)

    def with_nodes(self, nodes) -> NodePath:
        return NodePath(np.asarray(nodes, dtype=float), self.link_length, self.goal_fraction)


def _first_hit(center, a, b, radius, t_min=0.0):
    """Smallest ``t >= t_min`` in [0, 1] with ``|a + t (b - a) - center| = radius``, or None."""
    e = b - a
    ee = float(e @ e)
    if ee < 1e-24:
        return None
    w = a - center
    bq = float(w @ e)
    cq = float(w @ w) - radius * radius
    disc = bq * bq - ee * cq
    if disc < 0:
        return None
    sq = math.sqrt(disc)
    for t in sorted(((-bq - sq) / ee, (-bq + sq) / ee)):
        if t >= t_min - 1e-12 and -1e-12 <= t <= 1 + 1e-12:
            # the crossing from inside to outside (distance increasing)
            if (w + t * e) @ e >= -1e-12:
                return min(max(t, 0.0), 1.0)
    return None


def march_nodes(curve: np.ndarray, link_length: float, limit: int) -> tuple[list, bool]:
    """The sphere-polyline march of :func:`discretize`, stopped after ``limit`` nodes.

    Parameters
    ----------
    curve : (m, 3) array
        Polyline [m] (checked by the caller).
    link_length : float
        ``L_D`` [m].
    limit : int
        Most nodes to produce (``T_0`` included).

    Returns
    -------
    nodes : list of (3,) arrays
        The first nodes of the march, exactly as :func:`discretize` finds them (before
        its last node towards the end) [m].
    done : bool
        Whether the march reached the curve's end within ``limit`` nodes.
    """
    c, L = curve, float(link_length)
    nodes = [c[0].copy()]
    seg, t = 0, 0.0
    while len(nodes) < limit:
        center = nodes[-1]
        hit = None
        s, t0 = seg, t
        while s < len(c) - 1:
            tt = _first_hit(center, c[s], c[s + 1], L, t0)
            if tt is not None and np.linalg.norm(c[s] + tt * (c[s + 1] - c[s]) - center) > 0.5 * L:
                hit = (s, tt)
                break
            s, t0 = s + 1, 0.0
        if hit is None:
            return nodes, True
        seg, t = hit
        nodes.append(c[seg] + t * (c[seg + 1] - c[seg]))
    return nodes, False


def march_nodes_batch(curves: np.ndarray, link_length: float, limit: int):
    """:func:`march_nodes` of many polylines of the same point count at once.

    Parameters
    ----------
    curves : (S, m, 3) array
        ``S`` polylines [m].
    link_length : float
        ``L_D`` [m].
    limit : int
        Most nodes per polyline (``T_0`` included).

    Returns
    -------
    nodes : (S, limit, 3) array
        Each polyline's first nodes, as :func:`march_nodes` finds them (to rounding);
        ``nan`` beyond ``count`` [m].
    count : (S,) int array
        Nodes found per polyline.
    """
    P = np.asarray(curves, dtype=float)
    S, m = P.shape[:2]
    L = float(link_length)
    nodes = np.full((S, limit, 3), np.nan)
    nodes[:, 0] = P[:, 0]
    seg, t = np.zeros(S, dtype=int), np.zeros(S)
    count = np.ones(S, dtype=int)
    active = np.ones(S, dtype=bool)
    for i in range(1, limit):
        center = nodes[:, i - 1]
        s_cur, t0 = seg.copy(), t.copy()
        idx = np.flatnonzero(active)
        while len(idx):
            sc = s_cur[idx]
            end = sc >= m - 1
            active[idx[end]] = False  # the march reached the end of the polyline
            idx, sc = idx[~end], sc[~end]
            if not len(idx):
                break
            a, b = P[idx, sc], P[idx, sc + 1]
            tt = _first_hit_batch(center[idx], a, b, L, t0[idx])
            pt = a + tt[:, None] * (b - a)
            ok = np.isfinite(tt)
            ok[ok] = np.linalg.norm(pt[ok] - center[idx[ok]], axis=1) > 0.5 * L
            hit = idx[ok]
            seg[hit], t[hit], nodes[hit, i] = sc[ok], tt[ok], pt[ok]
            count[hit] += 1
            idx = idx[~ok]
            s_cur[idx] += 1
            t0[idx] = 0.0
    return nodes, count


def _first_hit_batch(center, a, b, radius, t_min):
    """:func:`_first_hit` of ``(n, 3)`` rows at once (``nan`` for no hit)."""
    e = b - a
    ee = np.sum(e * e, axis=1)
    w = a - center
    bq = np.sum(w * e, axis=1)
    cq = np.sum(w * w, axis=1) - radius * radius
    disc = bq * bq - ee * cq
    valid = (ee >= 1e-24) & (disc >= 0)
    sq = np.sqrt(np.where(valid, disc, 0.0))
    ee = np.where(valid, ee, 1.0)
    out = np.full(len(e), np.nan)
    for tt in ((-bq + sq) / ee, (-bq - sq) / ee):  # the smaller root wins: written last
        ok = valid & (tt >= t_min - 1e-12) & (tt >= -1e-12) & (tt <= 1 + 1e-12)
        ok &= np.sum((w + tt[:, None] * e) * e, axis=1) >= -1e-12
        out = np.where(ok, np.clip(tt, 0.0, 1.0), out)
    return out


def discretize(curve, link_length: float, end=None, max_nodes: int = 10_000) -> NodePath:
    """Nodes on a reference curve ``L_D`` apart, eq. (12).

    ``T_0`` is the curve's first point. Each next node is the first point of the curve
    ahead of the current one at distance ``L_D`` (sphere-polyline intersection). When
    the rest of the curve fits inside the sphere, the last node is put on the ray
    towards the curve's end (or ``end``), so that the end lies on the last link.

    Parameters
    ----------
    curve : (m, 3) array_like
        The reference as a polyline (dense samples of a smooth curve are fine), [m].
    link_length : float
        ``L_D`` [m].
    end : (3,) array_like, optional
        Where the tip must stop; default the curve's last point.
    max_nodes : int
        Safety cap.

    Returns
    -------
    NodePath
    """
    c = np.asarray(curve, dtype=float)
    if c.ndim != 2 or c.shape[1] != 3 or len(c) < 2 or not np.all(np.isfinite(c)):
        raise BadInputError("reference curve must be at least 2 finite [x, y, z] points")
    if not (math.isfinite(link_length) and link_length > 0):
        raise BadInputError(f"link length must be positive, got {link_length}")
    target = c[-1] if end is None else np.asarray(end, dtype=float)
    L = float(link_length)
    nodes, done = march_nodes(c, L, max_nodes + 1)
    if not done:
        raise BadInputError(f"reference needs more than {max_nodes} nodes")
    # the end lies within L of the last node: one more link through it
    last = nodes[-1]
    gap = float(np.linalg.norm(target - last))
    if gap < 1e-9:
        return NodePath(np.array(nodes), L, 1.0) if len(nodes) > 1 else NodePath(np.array(nodes), L)
    if gap > L + 1e-9:
        raise BadInputError("the end of the reference is farther than one link from its last node")
    direction = (target - last) / gap
    nodes.append(last + L * direction)
    return NodePath(np.array(nodes), L, gap / L)


class SlidingWindow:
    """Follow-the-leader motion of the mobile HRM along a node path, eq. (13).

    Parameters
    ----------
    robot : HRM
        A robot with a mobile platform (``robot.has_platform``).
    path : NodePath
        Planned nodes, ``T_0`` at the tip of the straight initial configuration.
    q0 : (nq,) array_like, optional
        Initial configuration (default: neutral; the arm must be straight along the
        base heading).
    """

    def __init__(self, robot, path: NodePath, q0=None):
        if not robot.has_platform:
            raise BadInputError("follow-the-leader tracking needs a robot with a mobile platform")
        self.robot = robot
        self.path = path
        self.L = float(path.link_length)
        if abs(robot.link_length - self.L) > 1e-9:
            raise BadInputError("path nodes are not spaced by the robot's link length")
        self.q0 = robot.neutral() if q0 is None else np.asarray(q0, dtype=float)
        start = robot.nodes(self.q0)
        if np.linalg.norm(start[-1] - path.nodes[0]) > 1e-6:
            raise BadInputError("the path must start at the tip of the initial configuration (T_0)")
        self.n = robot.n_joints
        # the track: initial arm nodes, then T_1 .. T_k
        self.track = np.vstack([start, path.nodes[1:]])
        jt, _ = robot.platform_joint_ids
        self._iq_travel = robot.model.joints[jt].idx_q
        self.travel0 = float(self.q0[self._iq_travel])
        self.yaw = float(self.q0[robot.model.joints[robot.platform_joint_ids[1]].idx_q])
        heading = start[1] - start[0]
        self.heading = heading / np.linalg.norm(heading)
        self.base0 = start[0]
        self._seg = self.track[1:] - self.track[:-1]

    @property
    def travel_max(self) -> float:
        """Base travel [m] at which the tip reaches the path's end (``T_k`` or the goal).

        The tip's fraction along its last link is not the base's, so this is found by a
        search on the last window (the tip's progress is monotone in ``d_B``): each round
        evaluates 64 travels at once and keeps the bracket around the crossing, to
        ``L_D / 64**6`` (below 1e-11 L_D).
        """
        if self.path.k == 0:
            return 0.0
        if self.path.goal_fraction >= 1.0 - 1e-12:
            return self.travel_whole
        if not hasattr(self, "_travel_max"):
            a = self.track[-2]
            e = self._seg[-1]
            lo, hi = (self.path.k - 1) * self.L, self.path.k * self.L
            for _ in range(6):
                d = np.linspace(lo, hi, 65)
                f = (self.nodes_at(d)[:, -1] - a) @ e / (self.L * self.L)
                i = int(np.searchsorted(f, self.path.goal_fraction))  # first f >= goal
                lo, hi = d[max(i - 1, 0)], d[min(i, 64)]
            self._travel_max = float(0.5 * (lo + hi))
        return self._travel_max

    @property
    def travel_whole(self) -> float:
        """Base travel [m] at which the tip reaches ``T_k``."""
        return self.path.k * self.L

    def nodes_at(self, d) -> np.ndarray:
        """Joint centres for base travels ``d`` (M,) [m]; returns ``(M, N+1, 3)``.

        ``P_0`` is the point of the track at arc length ``d`` (which must lie on the
        base's straight line, see :meth:`base_offsets`), and each following node is the
        intersection of the sphere of radius ``L_D`` around the previous one with the
        next segment of the track. Vectorised over ``d``.
        """
        d = np.atleast_1d(np.asarray(d, dtype=float))
        if np.any(d < -1e-12) or np.any(d > self.travel_whole + 1e-9):
            raise BadInputError(f"base travel must be in [0, {self.travel_whole:.4f}] m")
        L = self.L
        s = np.clip(np.floor(d / L + 1e-12).astype(int), 0, len(self._seg) - 1)
        u = np.clip(d / L - s, 0.0, 1.0)
        out = np.empty((len(d), self.n + 1, 3))
        p = self.track[s] + u[:, None] * self._seg[s]
        # each link spans exactly one corner: node j lies on segment s + j
        out[:, 0] = p
        for j in range(1, self.n + 1):
            # next node on segment s+1 (from track[s+1] to track[s+2])
            a = self.track[s + 1] - p
            e = self._seg[np.minimum(s + 1, len(self._seg) - 1)]
            ae = np.einsum("ij,ij->i", a, e)
            aa = np.einsum("ij,ij->i", a, a)
            disc = np.maximum(ae * ae - L * L * (aa - L * L), 0.0)
            t = (-ae + np.sqrt(disc)) / (L * L)
            t = np.clip(t, 0.0, 1.0)
            p = self.track[s + 1] + t[:, None] * e
            out[:, j] = p
            s = np.minimum(s + 1, len(self._seg) - 1)
        return out

    def base_offsets(self, d) -> np.ndarray:
        """Distance of ``P_0(d)`` from the base's line of travel ``(M,)`` [m]."""
        d = np.atleast_1d(np.asarray(d, dtype=float))
        P0 = self.nodes_at(d)[:, 0]
        line = self.base0 + d[:, None] * self.heading
        return np.linalg.norm(P0 - line, axis=1)

    def check_base_line(self, tol: float = 1e-6) -> None:
        """Raise if the base would have to leave its straight line of travel."""
        # P_0 passes over the track vertices up to travel_max (and runs along the
        # segment towards the next one unless it stops on a vertex); they must be
        # collinear
        n_vertices = int(math.ceil(self.travel_max / self.L - 1e-9))
        pts = self.track[: n_vertices + 1]
        rel = pts - self.base0
        off = np.linalg.norm(rel - np.outer(rel @ self.heading, self.heading), axis=1)
        if np.any(off > tol):
            i = int(np.argmax(off > tol))
            raise BadInputError(
                f"the base would have to leave its line of travel: path node T_{i - self.n} is "
                f"{off[i]:.3g} m off the line, but only the last {self.n} of the path's "
                f"{self.path.k} links may leave it (the arm has {self.n} links)"
            )

    def configurations(self, d) -> np.ndarray:
        """``q(d_B)`` for base travels ``d`` (M,) [m]; returns ``(M, nq)``.

        Not clipped: joint-limit violations are left for the certifier to report.
        """
        return self.robot.q_from_nodes_batch(self.nodes_at(d), yaw=self.yaw, tol=1e-6)

    def samples(self, step: float | None = None) -> np.ndarray:
        """Base travels from 0 to :attr:`travel_max`, at most ``step`` [m] apart (L_D/50)."""
        step = self.L / 50 if step is None else float(step)
        n = max(2, int(math.ceil(self.travel_max / step)) + 1)
        d = np.linspace(0.0, self.travel_max, n)
        # include every node crossing exactly
        marks = np.arange(0.0, self.travel_max + 1e-12, self.L)
        return np.unique(np.concatenate([d, marks]))
