"""Obstacles: shapes with coal geometry and exact signed distances (numpy and CasADi).

Each obstacle type knows its own coal geometry, its exact signed distance (numpy,
vectorised) and - for the analytic shapes - the same signed distance as a CasADi
expression for the optimisers. Signed distances are in metres, negative inside.

The CasADi forms are exact up to a regularisation of the Euclidean norm,
``|v| ~ sqrt(|v|^2 + eps^2)`` with ``eps = 1e-9 m``, which keeps derivatives finite
at the centre or axis of a shape and never changes the value by more than ``eps``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import casadi as ca
import coal
import numpy as np

from hrm_opt._linalg import cross3
from hrm_opt.constants import FINEST_SURFACE_COVER, MAX_COORDINATE
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.surface import SurfaceHierarchy

__all__ = ["Obstacle", "Sphere", "Capsule", "Cylinder", "Box", "Mesh", "rotation_from_axis"]

_EPS = 1e-9


def _sqrt_eps(x):
    return ca.sqrt(x + _EPS**2)


def rotation_from_axis(axis) -> np.ndarray:
    """A rotation whose ``z`` column is the unit ``axis`` (deterministic choice of x, y)."""
    z = np.asarray(axis, dtype=float)
    n = np.linalg.norm(z)
    if not (np.all(np.isfinite(z)) and n > 1e-12):
        raise BadInputError(f"axis must be a non-zero finite vector, got {axis!r}")
    z = z / n
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = cross3(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, cross3(z, x), z])


@dataclass(frozen=True, eq=False)
class Obstacle:
    """Base class of obstacles: a shape at a world pose.

    Attributes
    ----------
    name : str
        Label used in messages and results.
    position : (3,) array
        World position of the shape's centre, [m].
    rotation : (3, 3) array
        World orientation of the shape's frame.
    """

    name: str
    position: np.ndarray
    rotation: np.ndarray

    kind = "obstacle"
    analytic = True

    # -- coal ---------------------------------------------------------------
    def geometry(self) -> coal.CollisionGeometry:  # pragma: no cover - abstract
        raise NotImplementedError

    @cached_property
    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape (built once)."""
        return self.geometry()

    @cached_property
    def transform(self) -> coal.Transform3s:
        """World placement of the shape as a coal transform."""
        return coal.Transform3s(np.asarray(self.rotation), np.asarray(self.position))

    def collision_object(self) -> coal.CollisionObject:
        """A coal collision object (shape at its pose)."""
        return coal.CollisionObject(self.coal_geometry, self.transform)

    # -- geometry -----------------------------------------------------------
    def to_local(self, points) -> np.ndarray:
        """World points ``(m, 3)`` in the shape's frame."""
        return (np.asarray(points, dtype=float) - self.position) @ self.rotation

    def signed_distance(self, points) -> np.ndarray:
        """Exact signed distance ``(m,)`` [m] of world points ``(m, 3)`` (negative inside)."""
        return self._sd_local(self.to_local(np.atleast_2d(points)))

    def _sd_local(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    #: number of values of :meth:`params`: position (3), rotation (9, column-major),
    #: then the type's sizes (:meth:`_sizes`)
    N_PARAMS = 12

    def params(self) -> np.ndarray:
        """The shape and pose as one vector ``(N_PARAMS,)`` [m]: what
        :meth:`signed_distance_param` takes, so one CasADi function serves every obstacle
        of a type (obstacles become parameters, functions are built once)."""
        return np.concatenate(
            [self.position, np.asarray(self.rotation).reshape(-1, order="F"), self._sizes()]
        )

    def _sizes(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def signed_distance_param(cls, p, theta):
        """Signed distance of a CasADi 3-vector ``p`` [m] to the obstacle of this type whose
        :meth:`params` are ``theta`` (CasADi symbols or numbers)."""
        R = ca.reshape(theta[3:12], 3, 3)
        local = ca.mtimes(R.T, p - theta[0:3])
        return cls._sd_param_local(local, theta[12:])

    @classmethod
    def _sd_param_local(cls, p, sizes):  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def far_params(cls) -> np.ndarray:
        """Parameters of a small obstacle of this type 1 km away (an unused slot)."""
        theta = np.zeros(cls.N_PARAMS)
        theta[0] = 1e3
        theta[3:12] = np.eye(3).reshape(-1, order="F")
        theta[12:] = 1e-3
        return theta

    def signed_distance_casadi(self, p):
        """Signed distance of a CasADi 3-vector ``p`` [m] as a CasADi expression (this
        obstacle's :meth:`params` as constants)."""
        return self.signed_distance_param(p, ca.DM(self.params()))

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounding box ``(lower (3,), upper (3,))`` [m]."""
        obj = self.collision_object()
        obj.computeAABB()
        box = obj.getAABB()
        return np.array(box.min_), np.array(box.max_)

    def surface_points(self, spacing: float) -> np.ndarray:
        """Deterministic points on the surface, about ``spacing`` [m] apart, ``(m, 3)``."""
        v, f = self.triangles(max(8, int(math.ceil(2 * math.pi * self._size() / spacing))))
        return _sample_triangles(v, f, spacing)

    def _size(self) -> float:
        return 0.1

    def triangles(self, resolution: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """Triangle mesh ``(vertices (V, 3), faces (F, 3))`` of the surface in the world."""
        v, f = self._local_triangles(resolution)
        return v @ self.rotation.T + self.position, f

    def _local_triangles(self, resolution: int):  # pragma: no cover - abstract
        raise NotImplementedError

    def inflated(self, margin: float) -> Obstacle:  # pragma: no cover - abstract
        """The same obstacle grown by ``margin`` [m] (the inflation baseline)."""
        raise NotImplementedError

    def describe(self) -> dict:
        """A JSON-ready description."""
        return {"name": self.name, "type": self.kind, "position": self.position.tolist()}

    @cached_property
    def content_key(self) -> str:
        """SHA-256 of the shape and its pose (not the name): equal for equal geometry, so
        functions built for one obstacle serve every obstacle like it."""
        import hashlib

        h = hashlib.sha256(self.kind.encode())
        for f in dataclasses.fields(self):
            if f.name == "name" or f.name == "source":
                continue
            value = getattr(self, f.name)
            h.update(f.name.encode())
            h.update(np.ascontiguousarray(np.asarray(value, dtype=float)).tobytes())
        return h.hexdigest()


def _as_vec(x, name: str) -> np.ndarray:
    v = np.asarray(x, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise BadInputError(f"{name} must be 3 finite numbers, got {x!r}")
    return v


def _positive(x, name: str) -> float:
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise BadInputError(f"{name} must be positive and finite, got {x!r}")
    return x


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    """A sphere of ``radius`` [m] centred at ``position``."""

    radius: float = 0.05
    kind = "sphere"

    @classmethod
    def make(cls, name: str, center, radius: float) -> Sphere:
        return cls(name, _as_vec(center, "center"), np.eye(3), _positive(radius, "radius"))

    def geometry(self):
        return coal.Sphere(self.radius)

    def _size(self):
        return self.radius

    def _sd_local(self, p):
        return np.linalg.norm(p, axis=1) - self.radius

    N_PARAMS = 13

    def _sizes(self):
        return np.array([self.radius])

    @classmethod
    def _sd_param_local(cls, p, sizes):
        return _sqrt_eps(ca.sumsqr(p)) - sizes[0]

    def _local_triangles(self, resolution):
        return _uv_sphere(self.radius, resolution)

    def surface_points(self, spacing):
        n = max(12, int(math.ceil(4 * math.pi * self.radius**2 / spacing**2)))
        return _fibonacci_sphere(n) * self.radius + self.position

    def inflated(self, margin):
        return Sphere(self.name, self.position, self.rotation, self.radius + margin)

    def describe(self):
        return {**super().describe(), "radius": self.radius}


@dataclass(frozen=True, eq=False)
class Capsule(Obstacle):
    """A capsule: segment of ``length`` [m] along the local ``z`` axis, grown by ``radius``."""

    radius: float = 0.05
    length: float = 0.1
    kind = "capsule"

    @classmethod
    def make(cls, name: str, center, axis, radius: float, length: float) -> Capsule:
        return cls(
            name,
            _as_vec(center, "center"),
            rotation_from_axis(_as_vec(axis, "axis")),
            _positive(radius, "radius"),
            _positive(length, "length"),
        )

    def geometry(self):
        return coal.Capsule(self.radius, self.length)

    def _size(self):
        return self.radius + self.length / 2

    def _sd_local(self, p):
        z = np.clip(p[:, 2], -self.length / 2, self.length / 2)
        d = p.copy()
        d[:, 2] -= z
        return np.linalg.norm(d, axis=1) - self.radius

    N_PARAMS = 14

    def _sizes(self):
        return np.array([self.radius, self.length])

    @classmethod
    def _sd_param_local(cls, p, sizes):
        radius, half = sizes[0], sizes[1] / 2
        z = ca.fmin(ca.fmax(p[2], -half), half)
        return _sqrt_eps(p[0] ** 2 + p[1] ** 2 + (p[2] - z) ** 2) - radius

    def _local_triangles(self, resolution):
        v, f = _uv_sphere(self.radius, resolution)
        v = v.copy()
        v[:, 2] += np.where(v[:, 2] >= 0, self.length / 2, -self.length / 2)
        return v, f

    def surface_points(self, spacing):
        r, h = self.radius, self.length / 2
        n = max(12, int(math.ceil(4 * math.pi * r**2 / spacing**2)))
        ends = _fibonacci_sphere(n) * r
        ends[:, 2] += np.where(ends[:, 2] >= 0, h, -h)
        n_t = max(8, int(math.ceil(2 * math.pi * r / spacing)))
        t = np.linspace(0, 2 * math.pi, n_t, endpoint=False)
        z = np.linspace(-h, h, max(2, int(math.ceil(2 * h / spacing)) + 1))
        T, Z = np.meshgrid(t, z)
        side = np.column_stack([r * np.cos(T).ravel(), r * np.sin(T).ravel(), Z.ravel()])
        return np.vstack([ends, side]) @ self.rotation.T + self.position

    def inflated(self, margin):
        return Capsule(self.name, self.position, self.rotation, self.radius + margin, self.length)

    def describe(self):
        axis = self.rotation[:, 2].tolist()
        return {**super().describe(), "axis": axis, "radius": self.radius, "length": self.length}


@dataclass(frozen=True, eq=False)
class Cylinder(Obstacle):
    """A solid cylinder of ``radius`` and ``length`` [m] along the local ``z`` axis."""

    radius: float = 0.04
    length: float = 0.5
    kind = "cylinder"

    @classmethod
    def make(cls, name: str, center, axis, radius: float, length: float) -> Cylinder:
        return cls(
            name,
            _as_vec(center, "center"),
            rotation_from_axis(_as_vec(axis, "axis")),
            _positive(radius, "radius"),
            _positive(length, "length"),
        )

    def geometry(self):
        return coal.Cylinder(self.radius, self.length)

    def _size(self):
        return self.radius

    def _sd_local(self, p):
        dr = np.hypot(p[:, 0], p[:, 1]) - self.radius
        dz = np.abs(p[:, 2]) - self.length / 2
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        return outside + np.minimum(np.maximum(dr, dz), 0.0)

    N_PARAMS = 14

    def _sizes(self):
        return np.array([self.radius, self.length])

    @classmethod
    def _sd_param_local(cls, p, sizes):
        dr = _sqrt_eps(p[0] ** 2 + p[1] ** 2) - sizes[0]
        dz = _sqrt_eps(p[2] ** 2) - sizes[1] / 2
        outside = _sqrt_eps(ca.fmax(dr, 0) ** 2 + ca.fmax(dz, 0) ** 2)
        return outside + ca.fmin(ca.fmax(dr, dz), 0)

    def _local_triangles(self, resolution):
        return _cylinder_mesh(self.radius, self.length, resolution)

    def surface_points(self, spacing):
        n_theta = max(8, int(math.ceil(2 * math.pi * self.radius / spacing)))
        n_z = max(2, int(math.ceil(self.length / spacing)) + 1)
        th = np.linspace(0, 2 * math.pi, n_theta, endpoint=False)
        z = np.linspace(-self.length / 2, self.length / 2, n_z)
        T, Z = np.meshgrid(th, z)
        side = np.column_stack(
            [self.radius * np.cos(T).ravel(), self.radius * np.sin(T).ravel(), Z.ravel()]
        )
        caps = []
        for zc in (-self.length / 2, self.length / 2):
            for r in np.arange(spacing, self.radius, spacing):
                n = max(6, int(math.ceil(2 * math.pi * r / spacing)))
                t = np.linspace(0, 2 * math.pi, n, endpoint=False)
                caps.append(np.column_stack([r * np.cos(t), r * np.sin(t), np.full(n, zc)]))
            caps.append(np.array([[0.0, 0.0, zc]]))
        local = np.vstack([side, *caps])
        return local @ self.rotation.T + self.position

    def inflated(self, margin):
        return Cylinder(
            self.name, self.position, self.rotation, self.radius + margin, self.length + 2 * margin
        )

    def describe(self):
        axis = self.rotation[:, 2].tolist()
        return {**super().describe(), "axis": axis, "radius": self.radius, "length": self.length}


@dataclass(frozen=True, eq=False)
class Box(Obstacle):
    """A box of full edge lengths ``size`` [m] in its own frame."""

    size: tuple[float, float, float] = (0.1, 0.1, 0.1)
    kind = "box"

    @classmethod
    def make(cls, name: str, center, size, rotation=None) -> Box:
        s = _as_vec(size, "size")
        if np.any(s <= 0):
            raise BadInputError(f"size must be positive, got {size!r}")
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        if R.shape != (3, 3) or np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise BadInputError("rotation must be a proper 3x3 rotation matrix")
        return cls(name, _as_vec(center, "center"), R, tuple(float(x) for x in s))

    def geometry(self):
        return coal.Box(*self.size)

    def _size(self):
        return max(self.size) / 2

    @property
    def half(self) -> np.ndarray:
        return np.asarray(self.size) / 2

    def _sd_local(self, p):
        q = np.abs(p) - self.half
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    N_PARAMS = 15

    def _sizes(self):
        return np.asarray(self.size, dtype=float)

    @classmethod
    def _sd_param_local(cls, p, sizes):
        q = [_sqrt_eps(p[i] ** 2) - sizes[i] / 2 for i in range(3)]
        outside = _sqrt_eps(sum(ca.fmax(qi, 0) ** 2 for qi in q))
        return outside + ca.fmin(ca.fmax(ca.fmax(q[0], q[1]), q[2]), 0)

    def _local_triangles(self, resolution):
        return _box_mesh(self.half)

    def surface_points(self, spacing):
        pts = []
        h = self.half
        for axis in range(3):
            others = [i for i in range(3) if i != axis]
            grids = [
                np.linspace(-h[i], h[i], max(2, int(math.ceil(2 * h[i] / spacing)) + 1))
                for i in others
            ]
            A, B = np.meshgrid(*grids)
            for sign in (-1.0, 1.0):
                p = np.zeros((A.size, 3))
                p[:, others[0]] = A.ravel()
                p[:, others[1]] = B.ravel()
                p[:, axis] = sign * h[axis]
                pts.append(p)
        return np.vstack(pts) @ self.rotation.T + self.position

    def inflated(self, margin):
        # the exact inflation of a box is rounded; the box grown by the margin contains it
        return Box(
            self.name, self.position, self.rotation, tuple(s + 2 * margin for s in self.size)
        )

    def describe(self):
        return {**super().describe(), "size": list(self.size), "rotation": self.rotation.tolist()}


@contextlib.contextmanager
def _native_stderr_captured():
    """Send what native code writes on file descriptor 2 to a temporary file while the
    block runs (assimp reports unreadable files there, besides its exception)."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to redirect
        yield
        return
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def _loader_reason(text: str) -> str:
    """The reason in coal's multi-line loader report, on one line."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    keep = [ln.removeprefix("message:").strip() for ln in lines if not ln.startswith(
        ("From file:", "in function:", "at line:", "Hint:"))]  # fmt: skip
    reason = "; ".join(keep) or "unreadable"
    return reason if len(reason) <= 160 else reason[:157] + "..."


@dataclass(frozen=True, eq=False)
class Mesh(Obstacle):
    """A triangle mesh (``vertices (V, 3)`` in its local frame, ``faces (F, 3)``).

    Distances go through coal's BVH (``BVHModelOBBRSS``); with ``convex=True`` the mesh
    is treated as its convex hull (``coal.Convex``), which gives signed distances with
    penetration depth. The numpy signed distance of a closed mesh takes its sign from
    the generalized winding number.
    """

    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))
    source: str | None = None
    convex: bool = False
    kind = "mesh"
    analytic = False

    @classmethod
    def make(
        cls, name, vertices, faces, position=(0, 0, 0), rotation=None, source=None, convex=False
    ) -> Mesh:
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
            raise BadInputError("mesh needs at least 4 finite 3D vertices")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4 or f.min() < 0 or f.max() >= len(v):
            raise BadInputError("mesh faces must be (F, 3) vertex indices, F >= 4")
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        return cls(name, _as_vec(position, "position"), R, v, f, source, bool(convex))

    @classmethod
    def from_file(cls, name, path, position=(0, 0, 0), rotation=None, scale=1.0, convex=False):
        """Load an STL or OBJ file through coal's mesh loader (assimp).

        Raises
        ------
        BadInputError
            ``field="file"``: the file is missing, is not a mesh the loader reads (one
            line: the loader's own reason, its multi-line C++ report and anything it
            printed on the process's stderr are not passed on), or holds no triangles or
            non-finite vertices.
        """
        path = Path(path)
        if not path.is_file():
            raise BadInputError(f"mesh file not found: {path}", field="file")
        try:
            with _native_stderr_captured():
                bvh = coal.MeshLoader().load(str(path), np.full(3, float(scale)))
        except Exception as exc:  # coal raises its own exception types, in several lines
            raise BadInputError(
                f"cannot read mesh {path.name}: not an STL/OBJ mesh coal can load "
                f"({_loader_reason(str(exc))})",
                field="file",
            ) from None
        v = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
        f = np.array([[bvh.tri_indices(i)[k] for k in range(3)] for i in range(bvh.num_tris)])
        if len(f) == 0 or not np.all(np.isfinite(v)):
            raise BadInputError(
                f"mesh {path.name} holds no triangles or non-finite vertices", field="file"
            )
        if np.abs(v).max() > MAX_COORDINATE:
            raise BadInputError(
                f"mesh {path.name} (scaled by {scale:g}) has vertices beyond +-"
                f"{MAX_COORDINATE:g} m; give the file in metres or a smaller scale",
                field="file",
            )
        return cls.make(name, v, f, position, rotation, source=str(path), convex=convex)

    def geometry(self):
        if self.convex:
            from scipy.spatial import ConvexHull

            hull = ConvexHull(self.vertices)
            pts = coal.StdVec_Vec3s()
            for p in self.vertices[hull.vertices]:
                pts.append(p)
            index = {int(j): i for i, j in enumerate(hull.vertices)}
            tris = coal.StdVec_Triangle()
            for s in hull.simplices:
                tris.append(coal.Triangle(index[int(s[0])], index[int(s[1])], index[int(s[2])]))
            return coal.Convex(pts, tris)
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(len(self.faces), len(self.vertices))
        bvh.addVertices(self.vertices)
        bvh.addTriangles(self.faces)
        bvh.endModel()
        return bvh

    def _size(self):
        return float(np.ptp(self.vertices, axis=0).max()) / 2

    @cached_property
    def surface(self) -> SurfaceHierarchy:
        """The surface refined down to :data:`~hrm_opt.constants.FINEST_SURFACE_COVER`
        (world coordinates; built once), for clearances evaluated at surface points."""
        return SurfaceHierarchy(*self.triangles(), finest_cover=FINEST_SURFACE_COVER)

    def _local_triangles(self, resolution):
        return self.vertices, self.faces

    def surface_points(self, spacing):
        return _sample_triangles(*self.triangles(), spacing)

    def winding_number(self, points) -> np.ndarray:
        """Generalized winding number ``(m,)`` of world points (1 inside, 0 outside)."""
        p = self.to_local(np.atleast_2d(points))
        tri = self.vertices[self.faces]  # (F, 3, 3)
        out = np.empty(len(p))
        for start in range(0, len(p), 256):
            a = tri[None, :, 0, :] - p[start : start + 256, None, :]
            b = tri[None, :, 1, :] - p[start : start + 256, None, :]
            c = tri[None, :, 2, :] - p[start : start + 256, None, :]
            la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
            num = np.einsum("mfi,mfi->mf", a, np.cross(b, c))
            den = (
                la * lb * lc
                + np.einsum("mfi,mfi->mf", a, b) * lc
                + np.einsum("mfi,mfi->mf", b, c) * la
                + np.einsum("mfi,mfi->mf", c, a) * lb
            )
            out[start : start + 256] = np.arctan2(num, den).sum(axis=1) / (2 * math.pi)
        return out

    def signed_distance(self, points) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        probe = coal.Sphere(1e-12)
        req = coal.DistanceRequest()
        geom, tf = self.coal_geometry, self.transform
        d = np.empty(len(pts))
        for i, p in enumerate(pts):
            res = coal.DistanceResult()
            d[i] = coal.distance(geom, tf, probe, coal.Transform3s(np.eye(3), p), req, res)
            if d[i] <= 0:  # inside: distance to the surface instead
                d[i] = 0.0
        if not self.convex:
            # unsigned distance to the triangles for points inside
            inside = self.winding_number(pts) > 0.5
            if np.any(inside):
                d[inside] = -_point_triangle_distance(
                    self.to_local(pts[inside]), self.vertices, self.faces
                )
        else:
            from scipy.spatial import ConvexHull

            hull = ConvexHull(self.vertices)
            eq = hull.equations  # (F, 4): n.x + c <= 0 inside
            local = self.to_local(pts)
            depth = local @ eq[:, :3].T + eq[:, 3]
            inside = depth.max(axis=1) < 0
            d[inside] = depth[inside].max(axis=1)
        return d

    def inflated(self, margin):
        # meshes are inflated through the distance margin of the query, not geometrically
        raise BadInputError("mesh obstacles are inflated by a distance margin, not geometrically")

    def describe(self):
        return {**super().describe(), "source": self.source, "faces": int(len(self.faces))}


# ------------------------------------------------------------------ meshes
def _fibonacci_sphere(n: int) -> np.ndarray:
    """``(n, 3)`` nearly uniform unit vectors (golden-angle spiral), deterministic."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z**2)
    phi = math.pi * (3 - math.sqrt(5)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _uv_sphere(radius: float, n: int):
    n_lat = max(4, n // 2)
    n_lon = max(8, n)
    lat = np.linspace(0, math.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0, 2 * math.pi, n_lon, endpoint=False)
    La, Lo = np.meshgrid(lat, lon, indexing="ij")
    ring = np.column_stack(
        [
            np.sin(La).ravel() * np.cos(Lo).ravel(),
            np.sin(La).ravel() * np.sin(Lo).ravel(),
            np.cos(La).ravel(),
        ]
    )
    v = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * radius
    faces = []
    top, bottom = 0, len(v) - 1
    for j in range(n_lon):
        faces.append([top, 1 + j, 1 + (j + 1) % n_lon])
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a = 1 + i * n_lon + j
            b = 1 + i * n_lon + (j + 1) % n_lon
            c = a + n_lon
            d = b + n_lon
            faces += [[a, c, b], [b, c, d]]
    base = 1 + (n_lat - 2) * n_lon
    for j in range(n_lon):
        faces.append([base + j, bottom, base + (j + 1) % n_lon])
    return v, np.array(faces)


def _cylinder_mesh(radius: float, length: float, n: int):
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.column_stack([radius * np.cos(t), radius * np.sin(t)])
    bottom = np.column_stack([ring, np.full(n, -length / 2)])
    top = np.column_stack([ring, np.full(n, length / 2)])
    v = np.vstack([bottom, top, [[0, 0, -length / 2], [0, 0, length / 2]]])
    cb, ct = 2 * n, 2 * n + 1
    faces = []
    for j in range(n):
        k = (j + 1) % n
        faces += [[j, k, n + j], [k, n + k, n + j], [cb, k, j], [ct, n + j, n + k]]
    return v, np.array(faces)


def _box_mesh(half):
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    v = signs * half
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],
            [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
            [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ]
    )  # fmt: skip
    return v, faces


def _sample_triangles(v: np.ndarray, f: np.ndarray, spacing: float) -> np.ndarray:
    """Deterministic barycentric sampling of triangles, about ``spacing`` apart."""
    pts = [v]
    tri = v[f]
    edge = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    for n in np.unique(np.maximum(1, np.ceil(edge / spacing).astype(int))):
        sel = tri[np.maximum(1, np.ceil(edge / spacing).astype(int)) == n]
        if n == 1:
            pts.append(sel.mean(axis=1))
            continue
        ij = np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)], dtype=float) / n
        w = np.column_stack([ij, 1 - ij.sum(axis=1)])
        pts.append(np.einsum("kw,twd->tkd", w, sel).reshape(-1, 3))
    return np.vstack(pts)


def _point_triangle_distance(p: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unsigned distance ``(m,)`` of points to a triangle soup (vectorised, chunked)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    out = np.empty(len(p))
    for start in range(0, len(p), 128):
        q = p[start : start + 128, None, :]
        out[start : start + 128] = np.sqrt(_closest_sq(q, a, b, c).min(axis=1))
    return out


def _closest_sq(q, a, b, c):
    """Squared distance from points ``q (m,1,3)`` to triangles ``(F,3)`` (Ericson, 5.1.5)."""
    ab, ac, ap = b - a, c - a, q - a
    d1 = np.einsum("fi,mfi->mf", ab, ap)
    d2 = np.einsum("fi,mfi->mf", ac, ap)
    n = np.cross(ab, ac)
    nn = np.maximum(np.einsum("fi,fi->f", n, n), 1e-300)
    # projection onto the plane and barycentric coordinates
    dist_plane = np.einsum("fi,mfi->mf", n, ap) / np.sqrt(nn)
    proj = q - dist_plane[..., None] * (n / np.sqrt(nn)[:, None])
    v0, v1, v2 = ab, ac, proj - a
    d00 = np.einsum("fi,fi->f", v0, v0)
    d01 = np.einsum("fi,fi->f", v0, v1)
    d11 = np.einsum("fi,fi->f", v1, v1)
    d20 = np.einsum("mfi,fi->mf", v2, v0)
    d21 = np.einsum("mfi,fi->mf", v2, v1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    bv = (d11 * d20 - d01 * d21) / den
    bw = (d00 * d21 - d01 * d20) / den
    inside = (bv >= 0) & (bw >= 0) & (bv + bw <= 1)
    best = np.where(inside, dist_plane**2, np.inf)
    del d1, d2
    for s, e in ((a, b), (b, c), (c, a)):
        se = e - s
        t = np.clip(
            np.einsum("mfi,fi->mf", q - s, se) / np.maximum(np.einsum("fi,fi->f", se, se), 1e-300),
            0,
            1,
        )
        diff = q - (s + t[..., None] * se)
        best = np.minimum(best, np.einsum("mfi,mfi->mf", diff, diff))
    return best
