"""The certifier's own view of the obstacles, built from the problem's plain fields.

The planners see obstacles through :mod:`hrm_opt.geometry.scene` (coal geometry, smooth
signed distances, a broad phase, a winding-number inside test). The certifier must not
share any of that - a bug there would fool planner and certifier alike - so it reads
only each obstacle's plain data (``kind``, ``name``, ``position``, ``rotation`` and
``radius`` / ``length`` / ``size`` / ``vertices``, ``faces``, ``convex`` / ``points``,
``resolution``) and builds:

* its own coal geometry of every obstacle (:func:`coal_geometry`);
* its own axis-aligned bounds from the plain shape data (:attr:`CertObstacle.lower`,
  :attr:`CertObstacle.upper`);
* its own inside/outside test of closed non-convex meshes (coal distances to a mesh's
  triangles are unsigned): a ray-crossing parity count along three fixed directions,
  majority vote (:meth:`CertObstacle.inside`) - a different algorithm from the
  planners' generalized winding number, so the two cannot fail together;
* its own bounding volumes for the certifier's broad phase, in the local frame: a
  *core* segment with a radius whose swept sphere holds a sphere, capsule or
  cylinder (:attr:`CertObstacle.core`, :attr:`CertObstacle.core_radius`), and boxes
  that hold the shape (:attr:`CertObstacle.boxes`): the shape's own box for a box or
  cylinder, the vertices' box for a convex mesh, and for a closed mesh oriented boxes
  (principal axes) of groups of neighbouring triangles (a median split of their
  centroids), since coal measures the distance to a closed mesh's triangles; for a point
  cloud (coal's ``OcTree`` of its points, ``resolution`` wide voxels) the boxes of groups
  of points, grown by a voxel's diagonal.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field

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
    if kind == "points":  # voxels ``resolution`` wide that hold the points
        pts = np.ascontiguousarray(o.points, dtype=float)
        return coal.makeOctree(pts, float(o.resolution))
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
    if kind == "points":  # a voxel holding a point reaches up to one voxel edge beyond it
        p, res = np.asarray(o.points, dtype=float), float(o.resolution)
        return p.min(axis=0) - res, p.max(axis=0) + res
    v = np.asarray(o.vertices, dtype=float)
    return v.min(axis=0), v.max(axis=0)


#: most triangles of a closed mesh in one bounding box of the broad phase, and in one
#: of the smaller boxes each of those splits into
_LEAF_TRIANGLES = 32
_SUB_TRIANGLES = 8


def _oriented_boxes(t: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axes ``(K, 3, 3)`` (rows: the principal axes of the vertices) and bounds
    ``(K, 2, 3)`` along them of the groups ``t[bounds[k]:bounds[k + 1]]`` of triangles."""
    starts, sizes = bounds[:-1], np.diff(bounds)
    group = np.repeat(np.arange(len(starts)), sizes)
    mean = np.add.reduceat(t.sum(axis=1), starts, axis=0) / (3.0 * sizes)[:, None]
    r = t - mean[group][:, None, :]
    cov = np.add.reduceat(np.einsum("fvi,fvj->fij", r, r), starts, axis=0)
    axes = np.linalg.eigh(cov)[1].transpose(0, 2, 1)
    y = np.einsum("fvi,fji->fvj", t, axes[group])  # (F, 3 vertices, 3 axes)
    lower = np.minimum.reduceat(y.min(axis=1), starts, axis=0)
    upper = np.maximum.reduceat(y.max(axis=1), starts, axis=0)
    return axes, np.stack([lower, upper], axis=1)


def _triangle_boxes(tri: np.ndarray, leaf: int = _LEAF_TRIANGLES, sub: int = _SUB_TRIANGLES):
    """Oriented boxes of groups of triangles ``(F, 3, 3)``, in two levels.

    The groups halve along the widest spread of their centroids until small enough (all
    groups of a level at once: each is a range of one permutation of the triangles). A
    group's box is along the principal axes of its vertices, so a nearly flat patch of a
    curved surface gets a thin box: ``lower <= axes @ x <= upper`` for its triangles.

    Returns
    -------
    dict
        ``box_axes`` ``(K, 3, 3)``, ``boxes`` ``(K, 2, 3)``: groups of at most ``leaf``;
        ``sub_axes``, ``sub_boxes``: their halves down to at most ``sub`` triangles;
        ``sub_of`` ``(K, S)``: the smaller boxes in each box (repeated to fill).
    """
    centre = tri.mean(axis=1)
    n = len(tri)
    if n == 0:
        return {}
    perm, bounds, coarse = np.arange(n), np.array([0, n]), None
    while True:
        sizes = np.diff(bounds)
        if coarse is None and sizes.max() <= leaf:
            coarse = bounds
        split = sizes > sub
        if not split.any():
            break
        starts, c = bounds[:-1], centre[perm]
        spread = np.maximum.reduceat(c, starts, axis=0) - np.minimum.reduceat(c, starts, axis=0)
        group = np.repeat(np.arange(len(sizes)), sizes)
        key = c[np.arange(n), np.argmax(spread, axis=1)[group]]
        perm = perm[np.lexsort((np.where(split[group], key, 0.0), group))]
        bounds = np.union1d(bounds, (starts + sizes // 2)[split])
    t = tri[perm]  # every level's groups are ranges of this last permutation
    box_axes, boxes = _oriented_boxes(t, coarse)
    sub_axes, sub_boxes = _oriented_boxes(t, bounds)
    parent = np.searchsorted(coarse, bounds[:-1], side="right") - 1
    count = np.bincount(parent, minlength=len(boxes))
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    rank = np.arange(len(parent)) - first[parent]
    sub_of = np.repeat(first[:, None], count.max(), axis=1)
    sub_of[parent, rank] = np.arange(len(parent))
    return {"box_axes": box_axes, "boxes": boxes, "sub_axes": sub_axes,
            "sub_boxes": sub_boxes, "sub_of": sub_of}  # fmt: skip


def _bounding_volumes(kind: str, o, lo: np.ndarray, hi: np.ndarray) -> dict:
    """Local bounding volumes of an obstacle: fields of :class:`CertObstacle`."""
    box = {"box_axes": np.eye(3)[None], "boxes": np.array([[lo, hi]], dtype=float)}
    if kind == "sphere":
        return {"core": np.zeros((2, 3)), "core_radius": float(o.radius)}
    if kind in ("capsule", "cylinder"):
        h = 0.5 * float(o.length)
        core = {"core": np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), "core_radius": float(o.radius)}
        return {**core, **box} if kind == "cylinder" else core
    if kind == "mesh" and not bool(getattr(o, "convex", False)):
        v = np.asarray(o.vertices, dtype=float)
        return _triangle_boxes(v[np.asarray(o.faces, dtype=np.int64)])
    if kind == "points":  # boxes of groups of points, grown to hold their voxels
        p = np.asarray(o.points, dtype=float)
        # thousands of points: larger groups than a mesh's (on paper_cylinders_scan the
        # certification takes 0.9 s instead of 1.5 s, with the same verdict and distance)
        vol = _triangle_boxes(np.repeat(p[:, None, :], 3, axis=1), leaf=256, sub=32)
        grow = np.sqrt(3.0) * float(o.resolution) * np.array([-1.0, 1.0])[:, None]
        vol["boxes"] = vol["boxes"] + grow
        vol["sub_boxes"] = vol["sub_boxes"] + grow
        return vol
    return box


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
    core : (2, 3) array or None
        Local end points of a segment: the shape lies within ``core_radius`` of it
        (spheres, capsules, cylinders).
    core_radius : float
        [m].
    box_axes, boxes : (K, 3, 3) and (K, 2, 3) arrays
        Oriented boxes: every point ``x`` (local frame) of the shape that coal measures
        to satisfies ``lower <= box_axes[k] @ x <= upper`` for one ``k`` (empty when
        ``core`` bounds the shape alone). The identity and the local bounds, but for
        closed meshes: a box per group of triangles.
    sub_axes, sub_boxes, sub_of : arrays
        Closed meshes: smaller oriented boxes (``(S, 3, 3)``, ``(S, 2, 3)``), and the
        ones that hold the triangles of each box ``k`` (``sub_of[k]``, repeated to
        fill). Empty otherwise.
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
    core: np.ndarray | None = None
    core_radius: float = 0.0
    box_axes: np.ndarray = field(default_factory=lambda: np.empty((0, 3, 3)))
    boxes: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 3)))
    sub_axes: np.ndarray = field(default_factory=lambda: np.empty((0, 3, 3)))
    sub_boxes: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 3)))
    sub_of: np.ndarray = field(default_factory=lambda: np.empty((0, 1), dtype=int))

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


#: meshes built before, by content: a certifier is built per certification, and coal's
#: BVH of a mesh costs milliseconds (the parts are read-only)
_MESHES: OrderedDict = OrderedDict()
_MESHES_KEPT = 64


def _mesh_parts(kind: str, o, lo: np.ndarray, hi: np.ndarray) -> tuple:
    """``(geometry, triangles, volumes)`` of a mesh or a point cloud (volumes:
    :func:`_bounding_volumes`), built once per content (vertices, faces, convexity; points,
    resolution)."""
    if kind == "points":
        v = np.ascontiguousarray(o.points, dtype=float)
        f = np.array([float(o.resolution)])
        convex = None
    else:
        v = np.ascontiguousarray(o.vertices, dtype=float)
        f = np.ascontiguousarray(o.faces, dtype=np.int64)
        convex = bool(getattr(o, "convex", False))
    digest = hashlib.blake2b(v.tobytes(), digest_size=16)
    digest.update(f.tobytes())
    key = (kind, convex, v.shape, f.shape, digest.hexdigest())
    parts = _MESHES.get(key)
    if parts is None:
        tris = None if convex or kind == "points" else v[f]
        volumes = _bounding_volumes(kind, o, lo, hi)
        for a in (tris, *volumes.values()):
            if isinstance(a, np.ndarray):
                a.setflags(write=False)
        parts = (coal_geometry(kind, o), tris, volumes)
        _MESHES[key] = parts
        while len(_MESHES) > _MESHES_KEPT:
            _MESHES.popitem(last=False)
    else:
        _MESHES.move_to_end(key)
    return parts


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
        if kind in ("mesh", "points"):
            geometry, tris, volumes = _mesh_parts(kind, o, lo, hi)
        else:
            geometry, tris, volumes = (
                coal_geometry(kind, o),
                None,
                _bounding_volumes(kind, o, lo, hi),
            )
        out.append(
            CertObstacle(
                name=str(o.name),
                kind=kind,
                position=pos,
                rotation=R,
                geometry=geometry,
                lower=world.min(axis=0),
                upper=world.max(axis=0),
                closed_mesh=closed,
                _triangles=tris,
                **volumes,
            )
        )
    return out
