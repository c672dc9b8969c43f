"""Clearance of 3DSEs against real obstacles with coal, corner by corner and for a path.

The 3DSE of a corner (:class:`~hrm_opt.geometry.envelope.SafetyEnvelope`) is the planar region
``Omega = S (+) disk(d_w)`` extruded by the height planes ``|z| <= d_w``. For coal it is
covered by convex prisms that *contain* it, so coal's distances are conservative:

* the centreline region ``S`` is covered by the fan triangles ``Q_k`` from the corner to
  consecutive points of the envelope ``E`` (the region beyond the envelope is the
  intersection of the half-planes of the line family, hence convex, so every chord of the
  envelope lies beyond it and the fan covers ``S``);
* each piece is the right prism (height ``+-d_w``) over the polygon with ``n`` uniformly
  spaced edge normals circumscribing ``Q_k (+) disk(d_w)`` (closed form from support
  values, fixed topology).

The over-cover is at most ``d_w (sec(pi/n) - 1)`` from the polygon plus the sag of the
envelope chords (quadratic in their length); at the defaults (``n = 48``, 17 envelope
points) it stays below 1 mm (measured against a brute-force reference in the tests). The
signed clearance of a corner is the smallest coal distance (negative: penetration
depth) between its pieces and the obstacles the scene's broad phase reports nearby.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np

from hrm_opt.geometry.envelope import SafetyEnvelope

#: Broad-phase reach of this cross-check [m]: wider than the planners'
#: :data:`~hrm_opt.constants.BROAD_PHASE_REACH`, so it never misses what they consider.
PRISM_REACH = 0.2

__all__ = [
    "EnvelopePieces",
    "CornerClearance",
    "envelope_pieces",
    "corner_clearance",
    "path_clearance",
    "brute_force_clearance",
]


def _circumscribed(poly: np.ndarray, radius: float, sides: int) -> np.ndarray:
    """Vertices of a polygon circumscribing ``conv(poly) (+) disk(radius)`` (ccw).

    Its edges are the supporting lines ``n_j . x = h_j``, ``h_j = max_q (n_j . q) + radius``,
    for ``sides`` uniformly spaced normals plus the edge normals of ``poly`` itself (so the
    long straight edges are exact), sorted by angle; consecutive lines meet in closed form.
    Only the arcs around the vertices are approximated: the polygon exceeds the sum by at
    most ``radius (sec(pi / sides) - 1)``.
    """
    th = 2.0 * math.pi * np.arange(sides) / sides
    e = np.roll(poly, -1, axis=0) - poly
    keep = np.linalg.norm(e, axis=1) > 1e-12
    # outward normal of a ccw edge (dx, dy) is (dy, -dx); orientation fixed below
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    sign = 1.0 if area2 >= 0 else -1.0
    th_e = np.arctan2(-sign * e[keep, 0], sign * e[keep, 1])
    th = np.sort(np.mod(np.concatenate([th, th_e]), 2.0 * math.pi))
    # drop (nearly) repeated directions: parallel neighbours have no intersection
    gap = np.diff(np.concatenate([th, [th[0] + 2.0 * math.pi]]))
    th = th[gap > 1e-9]
    n = np.column_stack([np.cos(th), np.sin(th)])
    h = (poly @ n.T).max(axis=0) + radius
    th1 = np.roll(th, -1)
    h1 = np.roll(h, -1)
    den = np.sin(np.mod(th1 - th, 2.0 * math.pi))
    den = np.where(np.abs(den) < 1e-12, 1e-12, den)
    x = (h * np.sin(th1) - h1 * np.sin(th)) / den
    y = (h1 * np.cos(th) - h * np.cos(th1)) / den
    return np.column_stack([x, y])


_TRIANGLES: dict[int, coal.StdVec_Triangle] = {}


def _prism_triangles(m: int) -> coal.StdVec_Triangle:
    """Triangles of a right prism over a convex m-gon (top, bottom, sides), cached."""
    if m not in _TRIANGLES:
        tris = coal.StdVec_Triangle()
        for j in range(1, m - 1):  # top (ccw seen from +z) and bottom fans
            tris.append(coal.Triangle(0, j, j + 1))
            tris.append(coal.Triangle(m, m + j + 1, m + j))
        for j in range(m):  # sides
            k = (j + 1) % m
            tris.append(coal.Triangle(j, m + j, k))
            tris.append(coal.Triangle(k, m + j, m + k))
        _TRIANGLES[m] = tris
    return _TRIANGLES[m]


@dataclass
class EnvelopePieces:
    """Convex prisms covering one corner's 3DSE.

    Attributes
    ----------
    envelope : SafetyEnvelope
    polygons : list of (m, 2) arrays
        The pieces' sections in the corner plane (counter-clockwise), [m].
    geometries : list of coal.Convex
        The prisms in the corner frame.
    transform : coal.Transform3s
        Corner frame in the world.
    """

    envelope: SafetyEnvelope
    polygons: list
    geometries: list
    transform: coal.Transform3s

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World AABB of all pieces ``(lower, upper)`` [m]."""
        r = self.envelope.link_radius
        pts = np.vstack(
            [np.column_stack([p, np.full(len(p), s)]) for p in self.polygons for s in (r, -r)]
        )
        w = self.envelope.to_world(pts)
        return w.min(axis=0), w.max(axis=0)


def _prism(poly: np.ndarray, half_height: float) -> coal.Convex:
    m = len(poly)
    verts = np.vstack(
        [
            np.column_stack([poly, np.full(m, half_height)]),
            np.column_stack([poly, np.full(m, -half_height)]),
        ]
    )
    pts = coal.StdVec_Vec3s()
    pts.extend(list(verts))
    return coal.Convex(pts, _prism_triangles(m))


def envelope_pieces(
    envelope: SafetyEnvelope, positions: int = 17, sides: int = 48
) -> EnvelopePieces:
    """Cover a 3DSE with convex prisms that contain it (see the module docstring).

    Parameters
    ----------
    envelope : SafetyEnvelope
    positions : int
        Points on the envelope (pieces = positions - 1; a straight corner is one piece).
    sides : int
        Sides of the polygon circumscribing the disk of radius ``d_w``.
    """
    from hrm_opt.geometry.envelope import envelope_curve

    r = envelope.link_radius
    L = envelope.link_length
    if envelope.alpha <= 1e-9:
        fans = [np.array([[-L, 0.0], [0.0, 0.0], [L, 0.0]])]
    else:
        # fan triangles from the corner O to consecutive envelope points: the region
        # beyond the envelope is convex (an intersection of half-planes), so each chord
        # lies beyond the curve and the fan covers S
        env = envelope_curve(envelope.alpha, L, max(2, int(positions)))
        fans = [np.array([[0.0, 0.0], env[k], env[k + 1]]) for k in range(len(env) - 1)]
    polygons, geoms = [], []
    for tri in fans:
        poly = _circumscribed(tri, r, sides)
        polygons.append(poly)
        geoms.append(_prism(poly, r))
    tf = coal.Transform3s(np.asarray(envelope.rotation), np.asarray(envelope.origin))
    return EnvelopePieces(envelope, polygons, geoms, tf)


@dataclass(frozen=True)
class CornerClearance:
    """Signed clearance of a 3DSE (or a path) from a scene.

    Attributes
    ----------
    distance : float
        [m], negative = penetration depth (``inf`` when nothing is nearby).
    obstacle : int
        Index of the closest obstacle (-1 if none).
    corner : int
        Index of the corner (path queries; -1 for the straight parts).
    point_envelope, point_obstacle : (3,) arrays
        The closest points [m].
    """

    distance: float
    obstacle: int
    corner: int
    point_envelope: np.ndarray
    point_obstacle: np.ndarray


def corner_clearance(
    pieces: EnvelopePieces, scene, reach: float = PRISM_REACH, corner: int = -1, near=None
) -> CornerClearance:
    """Clearance of one corner's 3DSE from the obstacles within ``reach`` [m] (broad phase).

    ``near`` (obstacle indices) replaces the broad-phase query when given.
    """
    if near is None:
        lo, hi = pieces.aabb()
        near = scene.nearby(lo, hi, reach)
    best = CornerClearance(math.inf, -1, corner, np.full(3, np.nan), np.full(3, np.nan))
    for geom in pieces.geometries:
        q = scene.distance(geom, pieces.transform, near)
        if q.distance < best.distance:
            best = CornerClearance(q.distance, q.obstacle, corner, q.point_query, q.point_obstacle)
    return best


def path_clearance(
    nodes, link_length: float, link_radius: float, scene, heading=None, reach=PRISM_REACH
):
    """Clearance of a whole node path: every corner's 3DSE and the straight ends.

    Parameters
    ----------
    nodes : (k+1, 3) array_like
        Path nodes ``T_0 .. T_k``, ``L_D`` apart [m].
    link_length, link_radius : float
        [m].
    scene : Scene
    heading : (3,) array_like, optional
        Direction of the straight arm behind ``T_0``; adds the corner at ``T_0``.
    reach : float
        Broad-phase reach [m].

    Returns
    -------
    CornerClearance
        The smallest over all corners (``corner`` tells which).
    """
    P = np.asarray(nodes, dtype=float)
    if heading is not None:
        h = np.asarray(heading, dtype=float)
        P = np.vstack([P[0] - link_length * h / np.linalg.norm(h), P])
    best = CornerClearance(math.inf, -1, -1, np.full(3, np.nan), np.full(3, np.nan))
    offset = 1 if heading is not None else 0
    # Cheap lower bounds first: each 3DSE lies in the right prism (height +-1.01 d_w) over
    # a hexagon-plus-edges polygon circumscribing its corner triangle
    # (T_i - L e_in, T_i, T_i + L e_out) grown by 1.01 d_w (the pieces exceed the exact
    # region by less than 0.3 %). Corners are refined with their exact pieces in the order
    # of these bounds, and the rest skipped once a positive bound exceeds the best found:
    # the result is the same as refining every corner, at a fraction of the cost.
    candidates = []
    r = link_radius
    for i in range(1, len(P) - 1):
        env = SafetyEnvelope.from_nodes(P[i - 1], P[i], P[i + 1], link_length, r)
        a = env.alpha
        tri = np.array(
            [
                [-link_length, 0.0],
                [0.0, 0.0],
                [link_length * math.cos(a), link_length * math.sin(a)],
            ]
        )
        rot, org = np.asarray(env.rotation), np.asarray(env.origin)
        world = org + tri @ rot[:, :2].T
        near = scene.nearby(world.min(axis=0) - 1.5 * r, world.max(axis=0) + 1.5 * r, reach)
        if len(near) == 0:
            continue
        hull = _prism(_circumscribed(tri, 1.01 * r, 6), 1.01 * r)
        bound = scene.distance(hull, coal.Transform3s(rot, org), near).distance
        candidates.append((bound, i, env, near))
    candidates.sort(key=lambda c: c[0])
    for bound, i, env, near in candidates:
        # (a bound <= 0 proves nothing: penetration depths of a union are not the
        # minimum over its parts, so such corners are always refined)
        if bound > 0 and bound >= best.distance:
            break
        c = corner_clearance(envelope_pieces(env), scene, reach, corner=i - offset, near=near)
        if c.distance < best.distance:
            best = c
    # the first and last links at rest on their segments (capsules)
    for a, b, idx in ((P[0], P[1], -1), (P[-2], P[-1], len(P) - 2 - offset)):
        lo = np.minimum(a, b) - link_radius
        hi = np.maximum(a, b) + link_radius
        q = _capsule_distance(scene, a, b, link_radius, scene.nearby(lo, hi, reach))
        if q.distance < best.distance:
            best = CornerClearance(q.distance, q.obstacle, idx, q.point_query, q.point_obstacle)
    return best


def _capsule_distance(scene, a, b, radius: float, near):
    """Scene distance of the capsule of ``radius`` [m] around the segment ``a b`` [m]."""
    from hrm_opt.geometry.obstacles import rotation_from_axis

    cap = coal.Capsule(radius, float(np.linalg.norm(b - a)))
    axis = b - a if np.linalg.norm(b - a) > 1e-12 else np.array([0.0, 0.0, 1.0])
    tf = coal.Transform3s(rotation_from_axis(axis), 0.5 * (a + b))
    return scene.distance(cap, tf, near)


def brute_force_clearance(envelope: SafetyEnvelope, scene, spacing: float = 0.002) -> float:
    """Reference clearance: dense obstacle surface samples against the exact 3DSE [m].

    Every obstacle surface is sampled ``spacing`` apart and tested with the exact
    signed distance of :meth:`SafetyEnvelope.signed_distance`; the minimum over the
    samples (an upper bound of the true clearance, tight to about ``spacing / 2``).
    """
    best = math.inf
    for obs in scene.obstacles:
        pts = obs.surface_points(spacing)
        best = min(best, float(envelope.signed_distance(pts).min()))
    return best
