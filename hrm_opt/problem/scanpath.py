"""Camera scan paths over a blade surface: a serpentine raster and a loop around a defect.

A scan path is a sequence of camera poses for a camera carried at the tip of the arm:
the camera position ``p_k`` [m], stood off the surface by ``standoff`` along the outward
surface normal ``n_k`` of the viewed point, the unit camera axis ``a_k`` (pointing at the
surface) and the viewed surface point ``q_k``.

* ``vertical`` (:func:`vertical_scan`): a boustrophedon raster over the blade face seen
  from ``view_direction``. Grid points on a rectangle perpendicular to the view direction
  are cast as rays onto the mesh; each hit ``q`` gives ``p = q + standoff n``, ``a = -n``.
* ``surround`` (:func:`surround_scan`): a closed loop of cameras on a circle over a
  detected damage point ``q``, all looking at ``q``.

Meshes are plain ``vertices (V, 3)`` [m] / ``faces (F, 3)`` arrays in world coordinates,
e.g. ``trimesh.load(path)`` (the committed ``problems/meshes/blade_row_*.stl`` are
already in world coordinates) or ``obstacle.triangles()`` of a posed
:class:`~hrm_opt.geometry.obstacles.Mesh`. Ray casting and closest points are exact,
vectorised numpy (:func:`ray_first_hits`, :func:`closest_points`): trimesh's own queries
need the optional ``rtree`` package, which is not a dependency of hrm_opt.

Normals
    ``normals="smooth"`` (the default) interpolates corner normals over the hit triangle
    with its barycentric coordinates; a corner normal averages the (area weighted)
    normals of the faces around its vertex that lie within 30 deg of the face's own
    normal, so the camera axis turns continuously over a curved face while sharp edges
    (a blade's trailing edge, its tip cap, a box's edges) stay sharp and flat faces get
    exactly their face normal. ``normals="face"`` uses the hit triangle's normal: the
    camera is then exactly ``standoff`` from the facet's plane, but the axis jumps by the
    facet angle (up to about 2 deg on the committed blades) at every facet edge. In both
    modes ``|p - q| = standoff`` exactly and a ray from ``p`` along ``a`` comes back to
    ``q``; on curved, twisted faces the distance from ``p`` to the nearest surface point
    differs from the standoff by a few tens of micrometres (at most 3.1e-5 m on
    ``blade_row_0.stl`` at a 0.07 m standoff, either mode; the tests allow 1e-4 m).

Errors are :class:`~hrm_opt.exceptions.BadInputError` (a ``ValueError``) whose message
starts with the offending argument or field name, e.g.
``"standoff: must be positive, got -0.01"``; its ``field`` and ``reason`` attributes
hold the two parts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from hrm_opt.constants import MAX_COORDINATE
from hrm_opt.exceptions import BadInputError

__all__ = [
    "ScanPath",
    "MODES",
    "vertical_scan",
    "surround_scan",
    "scan_from_spec",
    "ray_first_hits",
    "closest_points",
]

MODES = ("vertical", "surround")
NORMALS = ("smooth", "face")
_CREASE_DEG = 30.0  # faces meeting at a larger angle are not smoothed across
_MAX_GRID = 200_000  # grid points of a vertical scan
_UNIT_TOL = 1e-6


# ----------------------------------------------------------------- scan path
@dataclass(frozen=True)
class ScanPath:
    """A sequence of camera poses over a surface.

    Attributes
    ----------
    positions : (M, 3) ndarray
        Camera positions [m], in scan order.
    axes : (M, 3) ndarray
        Unit camera axes (viewing directions, pointing at the surface).
    surface_points : (M, 3) ndarray
        The viewed surface points [m] (``positions + standoff-ish * axes``).
    mode : str
        ``"vertical"`` or ``"surround"``. A surround path is closed: its last pose
        repeats its first.
    """

    positions: np.ndarray
    axes: np.ndarray
    surface_points: np.ndarray
    mode: str

    def __post_init__(self):
        for name in ("positions", "axes", "surface_points"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(len(self.positions))

    @property
    def closed(self) -> bool:
        """Whether the path is a loop (its last pose repeats the first): ``surround``."""
        return self.mode == "surround"

    def length(self) -> float:
        """Length of the polyline through the camera positions [m] (0 below 2 poses)."""
        if len(self.positions) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def standoffs(self) -> np.ndarray:
        """Distances ``|p_k - q_k|`` [m] from each camera to its viewed point, ``(M,)``."""
        return np.linalg.norm(self.surface_points - self.positions, axis=1)

    def validate(self, source: str = "<scan>") -> None:
        """Check the path is usable.

        Parameters
        ----------
        source : str
            Origin named in the message (a file, a task name).

        Raises
        ------
        BadInputError
            (a ``ValueError``) if the mode is unknown, the arrays are not ``(M, 3)`` of
            one length, the path is empty, any value is NaN or infinite, or an axis is
            not a unit vector (tolerance 1e-6).
        """
        if self.mode not in MODES:
            raise BadInputError(
                f"unknown mode {self.mode!r}; valid: {', '.join(MODES)}",
                source=source,
                field="mode",
            )
        m = None
        for name in ("positions", "axes", "surface_points"):
            arr = getattr(self, name)
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise BadInputError(
                    f"must be an (M, 3) array, got shape {arr.shape}", source=source, field=name
                )
            if m is None:
                m = len(arr)
            elif len(arr) != m:
                raise BadInputError(
                    f"has {len(arr)} rows, positions has {m}", source=source, field=name
                )
            bad = ~np.all(np.isfinite(arr), axis=1)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise BadInputError(f"row {i} is not finite: {arr[i]}", source=source, field=name)
        if m == 0:
            raise BadInputError("the scan path has no poses", source=source, field="positions")
        norm = np.linalg.norm(self.axes, axis=1)
        off = np.abs(norm - 1.0) > _UNIT_TOL
        if np.any(off):
            i = int(np.flatnonzero(off)[0])
            raise BadInputError(
                f"row {i} is not a unit vector (norm {norm[i]:.6g})", source=source, field="axes"
            )


# ----------------------------------------------------------------- validation
def _bad(name: str, reason: str) -> BadInputError:
    """An input error whose message starts with the field name."""
    err = BadInputError(f"{name}: {reason}")
    err.field = name
    err.reason = reason
    return err


def _is_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(
        x, bool | np.bool_
    )


def _positive(name: str, value) -> float:
    """A positive length, at most :data:`~hrm_opt.constants.MAX_COORDINATE` [m]."""
    if not _is_number(value):
        raise _bad(name, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise _bad(name, f"must be finite, got {value!r}")
    if value <= 0:
        raise _bad(name, f"must be positive, got {value!r}")
    if value > MAX_COORDINATE:
        raise _bad(name, f"must be at most {MAX_COORDINATE:g} m, got {value!r}")
    return value


def _count(name: str, value, lo: int) -> int:
    if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_):
        raise _bad(name, f"must be an integer, got {value!r}")
    if value < lo:
        raise _bad(name, f"must be >= {lo}, got {value!r}")
    if value > _MAX_GRID:
        raise _bad(name, f"must be at most {_MAX_GRID}, got {value!r}")
    return int(value)


def _vec3(name: str, value, *, unit: bool = False) -> np.ndarray:
    seq = value.tolist() if isinstance(value, np.ndarray) else value
    if not isinstance(seq, list | tuple) or len(seq) != 3 or not all(_is_number(v) for v in seq):
        raise _bad(name, f"must be a list of 3 numbers, got {value!r}")
    arr = np.array(seq, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise _bad(name, f"must be finite, got {value!r}")
    if np.abs(arr).max() > MAX_COORDINATE:
        raise _bad(name, f"each value must be within +-{MAX_COORDINATE:g}, got {value!r}")
    if unit:
        norm = float(np.linalg.norm(arr))
        if norm < 1e-12:
            raise _bad(name, "must not be the zero vector")
        arr = arr / norm
    return arr


def _choice(name: str, value, choices) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _bad(name, f"unknown value {value!r}; valid: {', '.join(choices)}")
    return value


def _mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    try:
        v = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise _bad("vertices", "must be a (V, 3) array of numbers") from None
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
        raise _bad("vertices", f"must be a (V, 3) array with V >= 3, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise _bad("vertices", "must be finite (NaN or inf found)")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 1:
        raise _bad("faces", f"must be an (F, 3) array with F >= 1, got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise _bad("faces", "must hold integer vertex indices")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise _bad("faces", f"vertex indices must be in 0..{len(v) - 1}")
    return v, f


# ----------------------------------------------------------------- geometry
def _face_normals(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals ``(F, 3)`` (zero for degenerate faces) and twice the areas."""
    raw = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area2 = np.linalg.norm(raw, axis=1)
    unit = np.zeros_like(raw)
    ok = area2 > 0
    unit[ok] = raw[ok] / area2[ok, None]
    return unit, area2


def _corner_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Crease-aware unit normals ``(F, 3, 3)`` at each face corner (same winding as faces).

    The normal at corner ``(i, j)`` (vertex ``f[i, j]``) is the area-weighted mean of the
    normals of the faces sharing that vertex whose normal is within ``_CREASE_DEG`` of
    face ``i``'s normal; degenerate or isolated corners get the face normal.
    """
    fn, area2 = _face_normals(v, f)
    n_faces = len(f)
    corner_vertex = f.ravel()
    corner_face = np.repeat(np.arange(n_faces), 3)
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    counts = np.diff(np.r_[starts, len(order)])
    group = np.repeat(np.arange(len(starts)), counts)  # group of each sorted position
    rep = counts[group]  # partners of each sorted position
    first = np.repeat(np.arange(len(order)), rep)
    offset = np.arange(rep.sum()) - np.repeat(np.cumsum(rep) - rep, rep)
    second = starts[group[first]] + offset
    fa = corner_face[order[first]]
    fb = corner_face[order[second]]
    keep = np.einsum("ij,ij->i", fn[fa], fn[fb]) >= math.cos(math.radians(_CREASE_DEG))
    acc = np.zeros((len(order), 3))
    np.add.at(acc, first[keep], fn[fb[keep]] * area2[fb[keep], None])
    out = np.empty((len(order), 3))
    out[order] = acc
    out = out.reshape(n_faces, 3, 3)
    norm = np.linalg.norm(out, axis=2, keepdims=True)
    fallback = np.broadcast_to(fn[:, None, :], out.shape)
    return np.where(norm > 1e-300, out / np.maximum(norm, 1e-300), fallback)


def _interpolated_normals(v, f, tri, bary, face_unit, smooth: bool) -> np.ndarray:
    """Unit normals ``(m, 3)`` at points given by triangle ids and barycentrics."""
    if not smooth:
        return face_unit[tri]
    cn = _corner_normals(v, f)
    n = np.einsum("mj,mjk->mk", bary, cn[tri])
    norm = np.linalg.norm(n, axis=1)
    bad = norm < 1e-9
    n[~bad] /= norm[~bad, None]
    n[bad] = face_unit[tri[bad]]
    return n


def ray_first_hits(
    vertices, faces, origins, directions, *, t_min: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First intersection of each ray with a triangle mesh (Moller-Trumbore, vectorised).

    Parameters
    ----------
    vertices : (V, 3) array_like
        Mesh vertices [m].
    faces : (F, 3) array_like of int
        Triangles (vertex indices).
    origins : (m, 3) array_like
        Ray origins [m].
    directions : (3,) or (m, 3) array_like
        Ray directions (any non-zero length; ``t`` is measured in units of it).
    t_min : float
        Hits at ``t <= t_min`` are ignored.

    Returns
    -------
    t : (m,) ndarray
        Ray parameter of the first hit (``inf`` on a miss): the hit is ``o + t d``.
    triangle : (m,) ndarray of int
        Index of the triangle hit first (``-1`` on a miss; on a shared edge the lowest
        index).
    points : (m, 3) ndarray
        Hit points [m] (NaN on a miss).
    barycentric : (m, 3) ndarray
        Barycentric coordinates of the hit on its triangle (NaN on a miss).
    """
    v, f = _mesh_arrays(vertices, faces)
    o = np.atleast_2d(np.asarray(origins, dtype=float))
    d = np.asarray(directions, dtype=float)
    d = np.broadcast_to(d if d.ndim == 2 else d[None, :], o.shape)
    a = v[f[:, 0]]
    e1 = v[f[:, 1]] - a
    e2 = v[f[:, 2]] - a
    scale = np.linalg.norm(np.cross(e1, e2), axis=1)  # twice the area
    m = len(o)
    t_out = np.full(m, np.inf)
    tri_out = np.full(m, -1, dtype=np.int64)
    u_out = np.full(m, np.nan)
    w_out = np.full(m, np.nan)
    chunk = max(1, 1_000_000 // max(1, len(f)))
    eps = 1e-10
    for s in range(0, m, chunk):
        oc, dc = o[s : s + chunk, None, :], d[s : s + chunk, None, :]
        pvec = np.cross(dc, e2[None])
        det = np.einsum("fi,mfi->mf", e1, pvec)
        dn = np.linalg.norm(dc, axis=2)
        ok = np.abs(det) > 1e-12 * scale[None] * dn
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = oc - a[None]
        u = np.einsum("mfi,mfi->mf", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None])
        w = np.einsum("mfi,mfi->mf", dc, qvec) * inv
        t = np.einsum("fi,mfi->mf", e2, qvec) * inv
        hit = ok & (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps) & (t > t_min)
        t = np.where(hit, t, np.inf)
        j = np.argmin(t, axis=1)
        rows = np.arange(len(j))
        tj = t[rows, j]
        found = np.isfinite(tj)
        sl = slice(s, s + len(j))
        t_out[sl] = tj
        tri_out[sl] = np.where(found, j, -1)
        u_out[sl] = np.where(found, u[rows, j], np.nan)
        w_out[sl] = np.where(found, w[rows, j], np.nan)
    points = np.full(o.shape, np.nan)
    found = tri_out >= 0
    points[found] = o[found] + t_out[found, None] * d[found]
    bary = np.column_stack([1.0 - u_out - w_out, u_out, w_out])
    return t_out, tri_out, points, bary


def closest_points(
    vertices, faces, points
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest point on a triangle mesh to each query point (exact, vectorised).

    Parameters
    ----------
    vertices : (V, 3) array_like
        Mesh vertices [m].
    faces : (F, 3) array_like of int
        Triangles (vertex indices).
    points : (m, 3) array_like
        Query points [m].

    Returns
    -------
    closest : (m, 3) ndarray
        Closest surface points [m].
    distance : (m,) ndarray
        Unsigned distances [m].
    triangle : (m,) ndarray of int
        Triangle of each closest point (lowest index on ties).
    barycentric : (m, 3) ndarray
        Barycentric coordinates of the closest point on that triangle.
    """
    v, f = _mesh_arrays(vertices, faces)
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    ab, ac = b - a, c - a
    d00 = np.einsum("fi,fi->f", ab, ab)
    d01 = np.einsum("fi,fi->f", ab, ac)
    d11 = np.einsum("fi,fi->f", ac, ac)
    den = d00 * d11 - d01 * d01
    good = den > 1e-30 * np.maximum(d00 * d11, 1e-300)
    m = len(p)
    out_pt = np.empty((m, 3))
    out_d = np.empty(m)
    out_tri = np.empty(m, dtype=np.int64)
    out_bary = np.empty((m, 3))
    chunk = max(1, 500_000 // max(1, len(f)))
    for s in range(0, m, chunk):
        q = p[s : s + chunk, None, :]
        ap = q - a[None]
        d20 = np.einsum("mfi,fi->mf", ap, ab)
        d21 = np.einsum("mfi,fi->mf", ap, ac)
        safe = np.where(good, den, 1.0)
        bv = (d11 * d20 - d01 * d21) / safe
        bw = (d00 * d21 - d01 * d20) / safe
        inside = good & (bv >= 0) & (bw >= 0) & (bv + bw <= 1)
        # barycentrics (of b, c) of the best candidate; start with the face interior
        best_v = np.where(inside, bv, 0.0)
        best_w = np.where(inside, bw, 0.0)
        cand = a[None] + best_v[..., None] * ab + best_w[..., None] * ac
        diff = q - cand
        best = np.where(inside, np.einsum("mfi,mfi->mf", diff, diff), np.inf)
        # edges ab (w = 0), ac (v = 0), bc
        for start, edge, kind in ((a, ab, 0), (a, ac, 1), (b, c - b, 2)):
            ee = np.maximum(np.einsum("fi,fi->f", edge, edge), 1e-300)
            t = np.clip(np.einsum("mfi,fi->mf", q - start[None], edge) / ee, 0.0, 1.0)
            diff = q - (start[None] + t[..., None] * edge)
            dist2 = np.einsum("mfi,mfi->mf", diff, diff)
            better = dist2 < best
            best = np.where(better, dist2, best)
            if kind == 0:
                ev, ew = t, np.zeros_like(t)
            elif kind == 1:
                ev, ew = np.zeros_like(t), t
            else:
                ev, ew = 1.0 - t, t
            best_v = np.where(better, ev, best_v)
            best_w = np.where(better, ew, best_w)
        j = np.argmin(best, axis=1)
        rows = np.arange(len(j))
        bvj, bwj = best_v[rows, j], best_w[rows, j]
        sl = slice(s, s + len(j))
        out_tri[sl] = j
        out_bary[sl] = np.column_stack([1.0 - bvj - bwj, bvj, bwj])
        out_pt[sl] = a[j] + bvj[:, None] * ab[j] + bwj[:, None] * ac[j]
        out_d[sl] = np.sqrt(best[rows, j])
    return out_pt, out_d, out_tri, out_bary


def _is_closed_outward(f: np.ndarray, v: np.ndarray) -> bool | None:
    """``True``/``False``: closed, consistently wound mesh with outward/inward winding;
    ``None`` if the mesh is open or inconsistently wound."""
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if len(np.unique(directed, axis=0)) != len(directed):
        return None  # an edge used twice in the same direction
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    if np.any(counts != 2):
        return None
    tri = v[f] - v[f].reshape(-1, 3).mean(axis=0)
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    if vol == 0:
        return None
    return bool(vol > 0)


def _orthonormal_pair(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``u, v`` with ``(u, v, n)`` right-handed: ``u`` is world ``z`` projected
    perpendicular to ``n`` (world ``x`` if ``n`` is within ~25 deg of ``z``)."""
    ref = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = ref - (ref @ n) * n
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


# ----------------------------------------------------------------- vertical
def vertical_scan(
    vertices,
    faces,
    *,
    view_direction,
    center,
    width: float,
    height: float,
    row_spacing: float,
    point_spacing: float,
    standoff: float,
    up=(0.0, 0.0, 1.0),
    normals: str = "smooth",
) -> ScanPath:
    """Serpentine (boustrophedon) raster over the face of a mesh seen from one direction.

    The grid lies in the plane through ``center`` perpendicular to ``view_direction``:
    ``e_v`` is ``up`` projected into that plane, ``e_h = view_direction x e_v`` (the
    camera's right). Columns ``row_spacing`` apart run along ``e_v``, points
    ``point_spacing`` apart along each column; the grid (``floor(width / row_spacing) + 1``
    columns by ``floor(height / point_spacing) + 1`` points) is centred on ``center``.
    The first column (leftmost, ``-e_h``) runs bottom to top, the next top to bottom, and
    so on. Each grid point is cast as a line along ``view_direction``: its first hit from
    the camera side of the whole mesh is the viewed point ``q`` (so ``center`` may lie
    inside the blade). With the normal ``n`` at ``q`` oriented towards the camera
    (``n . view_direction < 0``), the camera is at ``q + standoff n`` with axis ``-n``.
    Grid points whose ray misses the mesh are dropped (the order of the others is kept).

    Parameters
    ----------
    vertices : (V, 3) array_like
        Mesh vertices, world [m].
    faces : (F, 3) array_like of int
        Triangles (vertex indices; vertices shared between faces for ``"smooth"``).
    view_direction : (3,) array_like
        Direction from the camera towards the blade (normalised here).
    center : (3,) array_like
        Centre of the scan rectangle [m].
    width, height : float
        Size of the rectangle across (``e_h``) and along (``e_v``) the columns [m].
    row_spacing : float
        Distance between columns [m].
    point_spacing : float
        Distance between points along a column [m].
    standoff : float
        Camera distance from the viewed point along the normal [m].
    up : (3,) array_like
        Direction of the columns before projection; must not be parallel to
        ``view_direction``. Default world ``z``.
    normals : {"smooth", "face"}
        Surface normal used for the camera pose (see the module notes).

    Returns
    -------
    ScanPath
        ``mode="vertical"``, at least 2 poses.

    Raises
    ------
    BadInputError
        (a ``ValueError``) on a bad argument (the message starts with its name), or if
        fewer than 2 rays hit the mesh.
    """
    v, f = _mesh_arrays(vertices, faces)
    d = _vec3("view_direction", view_direction, unit=True)
    c = _vec3("center", center)
    width = _positive("width", width)
    height = _positive("height", height)
    row_spacing = _positive("row_spacing", row_spacing)
    point_spacing = _positive("point_spacing", point_spacing)
    standoff = _positive("standoff", standoff)
    up_v = _vec3("up", up, unit=True)
    normals = _choice("normals", normals, NORMALS)
    e_v = up_v - (up_v @ d) * d
    if np.linalg.norm(e_v) < 1e-6:
        raise _bad("up", f"is parallel to view_direction {d.round(6).tolist()}")
    e_v /= np.linalg.norm(e_v)
    e_h = np.cross(d, e_v)

    cols, rows = width / row_spacing, height / point_spacing  # inf for a spacing of 1e-320
    if (cols + 1) * (rows + 1) > 2 * _MAX_GRID:
        raise _bad(
            "point_spacing",
            f"the grid has about {cols + 1:.3g} x {rows + 1:.3g} points, more than {_MAX_GRID}: "
            "increase row_spacing or point_spacing",
        )
    n_cols = int(math.floor(cols + 1e-9)) + 1
    n_rows = int(math.floor(rows + 1e-9)) + 1
    if n_cols * n_rows > _MAX_GRID:
        raise _bad(
            "point_spacing",
            f"the grid has {n_cols} x {n_rows} points, more than {_MAX_GRID}: "
            "increase row_spacing or point_spacing",
        )
    h = (np.arange(n_cols) - (n_cols - 1) / 2) * row_spacing
    z = (np.arange(n_rows) - (n_rows - 1) / 2) * point_spacing
    hh = np.repeat(h, n_rows)
    zz = np.concatenate([z if i % 2 == 0 else z[::-1] for i in range(n_cols)])
    grid = c + hh[:, None] * e_h + zz[:, None] * e_v

    # start every ray on the camera side of the whole mesh
    depth = (v - c) @ d
    extent = float(np.ptp(v, axis=0).max())
    back = max(0.0, -float(depth.min())) + 1e-3 * (1.0 + extent)
    origins = grid - back * d
    t, tri, hits, bary = ray_first_hits(v, f, origins, d)
    keep = tri >= 0
    if keep.sum() < 2:
        lo, hi = v.min(axis=0), v.max(axis=0)
        raise _bad(
            "center",
            f"only {int(keep.sum())} of {len(grid)} grid rays along view_direction hit the "
            f"mesh (at least 2 needed): aim center / view_direction at it (mesh bounds "
            f"{lo.round(4).tolist()} .. {hi.round(4).tolist()} m)",
        )
    tri, hits, bary = tri[keep], hits[keep], bary[keep]
    face_unit, _ = _face_normals(v, f)
    n = _interpolated_normals(v, f, tri, bary, face_unit, normals == "smooth")
    sign = np.where(face_unit[tri] @ d > 0, -1.0, 1.0)  # orient towards the camera
    n *= sign[:, None]
    lean = n @ d >= 0  # a smooth normal leaning away at a grazing hit: use the facet's
    n[lean] = face_unit[tri[lean]] * sign[lean, None]
    return ScanPath(hits + standoff * n, -n, hits, "vertical")


# ----------------------------------------------------------------- surround
def surround_scan(
    vertices,
    faces,
    *,
    damage_point,
    radius: float,
    standoff: float,
    n_points: int = 24,
    view_direction=None,
    normals: str = "smooth",
) -> ScanPath:
    """Closed loop of cameras around a damage point, all looking at it.

    ``damage_point`` is projected onto the mesh (closest point ``q``, normal ``n``). The
    normal is oriented with ``n . view_direction < 0`` if ``view_direction`` is given;
    otherwise outwards if the mesh is closed and consistently wound (as the blade
    meshes are), else towards the world origin (the arm base of the problem files),
    ``n . q <= 0``. With ``(u, v, n)`` right-handed, ``u`` the world ``z`` axis projected
    perpendicular to ``n`` (world ``x`` when ``n`` is nearly vertical), the cameras are at
    ``c_k = q + standoff n + radius (cos t_k u + sin t_k v)``, ``t_k = 2 pi k / n_points``,
    with axes ``(q - c_k) / |q - c_k|`` and viewed point ``q``. The loop is closed
    explicitly: the first pose is repeated at the end, so the path has ``n_points + 1``
    poses and :meth:`ScanPath.length` is the full perimeter.

    Parameters
    ----------
    vertices : (V, 3) array_like
        Mesh vertices, world [m].
    faces : (F, 3) array_like of int
        Triangles (vertex indices).
    damage_point : (3,) array_like
        Detected damage point, on or near the surface [m].
    radius : float
        Radius of the camera circle [m].
    standoff : float
        Height of the circle's plane over the surface along ``n`` [m].
    n_points : int
        Distinct poses on the loop, >= 3. Default 24.
    view_direction : (3,) array_like, optional
        Rough direction from the cameras towards the surface (orients ``n``).
    normals : {"smooth", "face"}
        Surface normal at ``q`` (see the module notes).

    Returns
    -------
    ScanPath
        ``mode="surround"``, ``n_points + 1`` poses, last = first.

    Raises
    ------
    BadInputError
        (a ``ValueError``) on a bad argument; the message starts with its name.
    """
    v, f = _mesh_arrays(vertices, faces)
    p = _vec3("damage_point", damage_point)
    radius = _positive("radius", radius)
    standoff = _positive("standoff", standoff)
    n_points = _count("n_points", n_points, 3)
    d = None if view_direction is None else _vec3("view_direction", view_direction, unit=True)
    normals = _choice("normals", normals, NORMALS)

    q, _, tri, bary = closest_points(v, f, p[None])
    face_unit, _ = _face_normals(v, f)
    n = _interpolated_normals(v, f, tri, bary, face_unit, normals == "smooth")[0]
    q = q[0]
    if d is not None:
        sign = -1.0 if n @ d > 0 else 1.0
    else:
        outward = _is_closed_outward(f, v)
        if outward is None:
            sign = -1.0 if n @ q > 0 else 1.0
        else:
            sign = 1.0 if outward else -1.0
    n = sign * n
    u, w = _orthonormal_pair(n)
    t = 2 * math.pi * np.arange(n_points + 1) / n_points
    t[-1] = 0.0  # exactly the first pose again
    cams = q + standoff * n + radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
    axes = q - cams
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return ScanPath(cams, axes, np.repeat(q[None], n_points + 1, axis=0), "surround")


# ----------------------------------------------------------------- from a spec
_REQUIRED = {
    "vertical": (
        "view_direction",
        "center",
        "width",
        "height",
        "row_spacing",
        "point_spacing",
        "standoff",
    ),
    "surround": ("damage_point", "radius", "standoff"),
}
_OPTIONAL = {
    "vertical": ("up", "normals"),
    "surround": ("n_points", "view_direction", "normals"),
}


def scan_from_spec(spec: Mapping, vertices, faces, *, ignore: Iterable[str] = ()) -> ScanPath:
    """Build a scan path from a table of fields (as read from a TOML problem file).

    Parameters
    ----------
    spec : mapping
        ``mode`` (``"vertical"`` or ``"surround"``) and that mode's keyword arguments:
        vertical: ``view_direction``, ``center``, ``width``, ``height``, ``row_spacing``,
        ``point_spacing``, ``standoff``, optional ``up``, ``normals``; surround:
        ``damage_point``, ``radius``, ``standoff``, optional ``n_points`` (default 24),
        ``view_direction``, ``normals``. Lengths [m], vectors as 3-lists.
    vertices : (V, 3) array_like
        Mesh vertices, world [m].
    faces : (F, 3) array_like of int
        Triangles.
    ignore : iterable of str
        Keys the caller handles itself (e.g. ``"kind"``), skipped here.

    Returns
    -------
    ScanPath

    Raises
    ------
    BadInputError
        (a ``ValueError``) whose message starts with the field name, e.g.
        ``"standoff: must be positive, got -0.01"``, for a missing, unknown or invalid
        field.
    """
    if not isinstance(spec, Mapping):
        raise _bad("<spec>", f"must be a table, got {type(spec).__name__}")
    skip = set(ignore)
    fields = {k: val for k, val in spec.items() if k not in skip}
    if "mode" not in fields:
        raise _bad("mode", f"is required but missing; valid: {', '.join(MODES)}")
    mode = _choice("mode", fields.pop("mode"), MODES)
    allowed = _REQUIRED[mode] + _OPTIONAL[mode]
    for key in fields:
        if key not in allowed:
            raise _bad(
                str(key),
                f"unknown field for mode {mode!r}; valid fields: mode, {', '.join(allowed)}",
            )
    for key in _REQUIRED[mode]:
        if key not in fields:
            raise _bad(key, f"is required for mode {mode!r} but missing")
    build = vertical_scan if mode == "vertical" else surround_scan
    return build(vertices, faces, **fields)
