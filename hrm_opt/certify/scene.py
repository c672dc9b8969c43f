"""The certifier's own view of the obstacles, built from the problem's plain fields.

The planners see obstacles through :mod:`hrm_opt.geometry.scene` (coal geometry, smooth
signed distances, a broad phase, a winding-number inside test). The certifier must not
share any of that - a bug there would fool planner and certifier alike - so it reads
only each obstacle's plain data (``kind``, ``name``, ``position``, ``rotation`` and
``radius`` / ``length`` / ``size`` / ``vertices``, ``faces``, ``convex``) and builds:

* its own coal geometry of every obstacle (:func:`coal_geometry`);
* its own axis-aligned bounds from the plain shape data (:attr:`CertObstacle.lower`,
  :attr:`CertObstacle.upper`);
* its own inside/outside test of closed non-convex meshes (coal distances to a mesh's
  triangles are unsigned): a ray-crossing parity count along three fixed directions,
  majority vote (:meth:`CertObstacle.inside`) - a different algorithm from the
  planners' generalized winding number, so the two cannot fail together.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = ["CertObstacle", "cert_obstacles", "coal_geometry"]

#: ray directions of the parity test (irrational-ish, so they avoid mesh edges)
_RAYS = np.array(
    [
        [0.5773502691896258, 0.5773502691896258, 0.5773502691896258],
        [-0.2672612419124244, 0.5345224838248488, 0.8017837257372732],
        [0.8164965809277261, -0.4082482904638631, 0.4082482904638631],
    ]
)


def coal_geometry(kind: str, o) -> coal.CollisionGeometry:
    """A coal shape for an obstacle's plain fields, in its local frame."""
    if kind == "sphere":
        return coal.Sphere(float(o.radius))
    if kind == "capsule":
        return coal.Capsule(float(o.radius), float(o.length))
    if kind == "cylinder":
        return coal.Cylinder(float(o.radius), float(o.length))
    if kind == "box":
        return coal.Box(*(float(s) for s in o.size))
    if kind == "mesh":
        v = np.asarray(o.vertices, dtype=float)
        f = np.asarray(o.faces, dtype=np.int64)
        if bool(getattr(o, "convex", False)):
            from scipy.spatial import ConvexHull

            hull = ConvexHull(v)
            pts = coal.StdVec_Vec3s()
            for p in v[hull.vertices]:
                pts.append(p)
            index = {int(j): i for i, j in enumerate(hull.vertices)}
            tris = coal.StdVec_Triangle()
            for s in hull.simplices:
                tris.append(coal.Triangle(index[int(s[0])], index[int(s[1])], index[int(s[2])]))
            return coal.Convex(pts, tris)
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(f), len(v))
        bvh.addVertices(v)
        bvh.addTriangles(f)
        bvh.endModel()
        return bvh
    raise BadInputError(f"the certifier knows no obstacle type {kind!r}", field="obstacles")


def _local_bounds(kind: str, o) -> tuple[np.ndarray, np.ndarray]:
    if kind == "sphere":
        r = float(o.radius)
        return np.full(3, -r), np.full(3, r)
    if kind in ("capsule", "cylinder"):
        r, h = float(o.radius), 0.5 * float(o.length)
        ext = np.array([r, r, h + (r if kind == "capsule" else 0.0)])
        return -ext, ext
    if kind == "box":
        half = 0.5 * np.asarray(o.size, dtype=float)
        return -half, half
    v = np.asarray(o.vertices, dtype=float)
    return v.min(axis=0), v.max(axis=0)


@dataclass
class CertObstacle:
    """One obstacle as the certifier sees it.

    Attributes
    ----------
    name, kind : str
    position : (3,) array
        World position of the local frame [m].
    rotation : (3, 3) array
        World orientation of the local frame.
    geometry : coal.CollisionGeometry
        Built here from the plain fields.
    lower, upper : (3,) arrays
        World axis-aligned bounds [m] (of the local bounds' eight corners).
    closed_mesh : bool
        A non-convex mesh, whose coal distance is unsigned: containment is checked
        separately with :meth:`inside`.
    """

    name: str
    kind: str
    position: np.ndarray
    rotation: np.ndarray
    geometry: coal.CollisionGeometry
    lower: np.ndarray
    upper: np.ndarray
    closed_mesh: bool = False
    _triangles: np.ndarray | None = None

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Ray-parity inside test of world points ``(m, 3)`` for a closed mesh, ``(m,)``."""
        p = (np.asarray(points, dtype=float) - self.position) @ self.rotation
        tri = self._triangles
        votes = np.zeros(len(p), dtype=int)
        for d in _RAYS:
            votes += _crossings(p, tri, d) % 2
        return votes >= 2

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance ``(m,)`` of world points to the obstacle's surface, by coal [m]."""
        probe = coal.Sphere(1e-12)
        req = coal.DistanceRequest()
        tf = coal.Transform3s(self.rotation, self.position)
        out = np.empty(len(points))
        for i, x in enumerate(np.asarray(points, dtype=float)):
            res = coal.DistanceResult()
            out[i] = max(
                coal.distance(self.geometry, tf, probe, coal.Transform3s(np.eye(3), x), req, res),
                0.0,
            )
        return out


def _crossings(p: np.ndarray, tri: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Number of triangles the ray ``p + t d`` (``t > 0``) crosses, per point (Moeller-
    Trumbore, vectorised over points and triangles in chunks)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)  # (F, 3)
    det = np.einsum("fi,fi->f", e1, h)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    out = np.zeros(len(p), dtype=int)
    for s in range(0, len(p), 256):
        sv = p[s : s + 256, None, :] - a[None]  # (m, F, 3)
        u = np.einsum("mfi,fi->mf", sv, h) * inv
        q_e1 = np.cross(sv, e1[None])
        v = np.einsum("mfi,i->mf", q_e1, d) * inv
        t = np.einsum("mfi,fi->mf", q_e1, e2) * inv
        hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t > 1e-12)
        out[s : s + 256] = hit.sum(axis=1)
    return out


def cert_obstacles(scene) -> list[CertObstacle]:
    """The certifier's obstacles from a scene's plain fields (see the module docstring)."""
    out = []
    for o in scene.obstacles:
        kind = str(o.kind)
        R = np.array(o.rotation, dtype=float)
        pos = np.array(o.position, dtype=float)
        lo, hi = _local_bounds(kind, o)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])  # fmt: skip
        world = corners @ R.T + pos
        closed = kind == "mesh" and not bool(getattr(o, "convex", False))
        tris = None
        if closed:
            v = np.asarray(o.vertices, dtype=float)
            tris = v[np.asarray(o.faces, dtype=np.int64)]
        out.append(
            CertObstacle(
                name=str(o.name),
                kind=kind,
                position=pos,
                rotation=R,
                geometry=coal_geometry(kind, o),
                lower=world.min(axis=0),
                upper=world.max(axis=0),
                closed_mesh=closed,
                _triangles=tris,
            )
        )
    return out
