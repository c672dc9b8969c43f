r"""A triangle surface as points with a cover radius, refined level by level.

A clearance lower bound that is only evaluated at points of an obstacle's surface (the
3DSE's smooth form, :mod:`hrm_opt.constraints.smooth_envelope`) becomes a bound for the
whole surface through the *cover radius* of each triangle: every point ``x`` of a
triangle ``t`` lies within ``c_t`` of one of its vertices ``v``, and distances are
1-Lipschitz, so ``dist(x, A) >= min_v dist(v, A) - c_t`` for any set ``A``.

For a triangle, the point farthest from all three vertices is the circumcentre when the
triangle is acute (``c = R``, the circumradius), and a point of the longest edge
otherwise (:func:`cover_radius`). Splitting every triangle at its edge midpoints into four
similar ones halves ``c`` (:func:`split`), so a query can prove most of a surface clear
on the coarse triangles and refine only where the bound is inconclusive
(:func:`hrm_opt.constraints.corner_clearance.surface_clearance`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SurfaceHierarchy", "cover_radius", "split"]


def cover_radius(tri: np.ndarray) -> np.ndarray:
    """Largest distance from a point of each triangle to its nearest vertex [m].

    Parameters
    ----------
    tri : (F, 3, 3) array
        Triangle vertices [m].

    Returns
    -------
    (F,) array
        The circumradius of acute (and right) triangles. Obtuse ones: the farthest
        point lies on the longest edge ``c`` where the perpendicular bisector of another
        edge crosses it, ``d_a = b^2 c / (b^2 + c^2 - a^2)`` from one end (and ``d_b``
        symmetrically), at ``max(min(d_a, c - d_a), min(d_b, c - d_b))``.
    """
    e = np.stack(
        [
            np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1),
            np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1),
            np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1),
        ],
        axis=1,
    )
    a, b, c = np.sort(e, axis=1).T  # c the longest
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    acute = c * c <= a * a + b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        R = a * b * c / (4.0 * area)
        d_a = b * b * c / (b * b + c * c - a * a)
        d_b = a * a * c / (a * a + c * c - b * b)
    obtuse = np.maximum(np.minimum(d_a, c - d_a), np.minimum(d_b, c - d_b))
    out = np.where(acute, R, obtuse)
    # degenerate (zero-area) triangles: half the longest edge bounds it
    return np.where(np.isfinite(out) & (area > 0), out, 0.5 * c)


def split(tri: np.ndarray) -> np.ndarray:
    """Midpoint 4-split of triangles ``(F, 3, 3)`` -> ``(4 F, 3, 3)`` (children of
    triangle ``i`` are rows ``4 i .. 4 i + 3``); every child's cover radius is half its
    parent's (the children are similar to it, scaled by 1/2)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
    kids = np.stack(
        [
            np.stack([a, ab, ca], axis=1),
            np.stack([ab, b, bc], axis=1),
            np.stack([ca, bc, c], axis=1),
            np.stack([ab, bc, ca], axis=1),
        ],
        axis=1,
    )
    return kids.reshape(-1, 3, 3)


class SurfaceHierarchy:
    """A triangle surface ready for refinement: its triangles, cover radii, bounding spheres.

    Refinement is done on the fly by :func:`split` (only where a query needs it), down
    to :attr:`finest_cover`.

    Parameters
    ----------
    vertices : (V, 3) array
        World vertices [m].
    faces : (F, 3) int array
    finest_cover : float
        Refine until a triangle's cover radius is at most this [m]. Default 2 mm.

    Attributes
    ----------
    triangles : (F, 3, 3) array
        [m].
    cover : (F,) array
        Cover radius of each triangle [m] (:func:`cover_radius`).
    centre, radius : (F, 3), (F,) arrays
        Centroid and bounding-sphere radius of each triangle [m].
    depth : int
        Splits needed for the largest triangle to reach :attr:`finest_cover`.
    """

    #: every element is one point (:meth:`from_points`): evaluated once, not per vertex
    points_only = False

    def __init__(self, vertices, faces, finest_cover: float = 0.002):
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        self.triangles = v[f]
        self.cover = cover_radius(self.triangles)
        self.centre = self.triangles.mean(axis=1)
        self.radius = np.linalg.norm(self.triangles - self.centre[:, None, :], axis=2).max(axis=1)
        self.finest_cover = float(finest_cover)
        worst = float(self.cover.max()) if len(self.cover) else 0.0
        self.depth = max(0, int(np.ceil(np.log2(max(worst / self.finest_cover, 1.0)))))

    @classmethod
    def from_points(cls, points, cover: float) -> SurfaceHierarchy:
        """Measured points as one-point elements (each a triangle ``(p, p, p)``) of cover
        radius ``cover`` [m]: the surface is taken to lie within ``cover`` of the points,
        and there is nothing to refine (``depth = 0``; a point cloud,
        :class:`~hrm_opt.geometry.pointcloud.PointCloud`)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        h = cls.__new__(cls)
        h.triangles = np.repeat(p[:, None, :], 3, axis=1)
        h.cover = np.full(len(p), float(cover))
        h.centre = p.copy()
        h.radius = np.zeros(len(p))
        h.finest_cover = float(cover)
        h.depth = 0
        h.points_only = True
        return h
