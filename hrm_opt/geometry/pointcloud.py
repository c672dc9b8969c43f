r"""Point-cloud obstacles: a scene known only from a sensor.

A :class:`PointCloud` is an obstacle given by measured surface points (a file, or a
simulated sensor looking at a mesh: :func:`hrm_opt.problem.sensor.sense_surface`). coal
stores it as an ``OcTree`` of voxels ``resolution`` wide (built by ``coal.makeOctree``);
the planners' 3DSE clearance treats it like a mesh surface whose elements are the points
(:class:`~hrm_opt.geometry.surface.SurfaceHierarchy` of one-point elements), so every
method and the constraint layer take it without a second formulation.

The conservative distance
    Every row keeps the 3DSE ``margin + pad`` from every cloud point, with

    .. math:: \mathrm{pad} = \sqrt{3}\,\mathrm{resolution} + 3\,\sigma ,

    ``sigma`` the sensor's noise (standard deviation [m]). A voxel that holds a point lies
    within ``sqrt(3) resolution`` of it, so a motion the rows accept keeps ``margin`` from
    the octree the certifier measures; ``3 sigma`` covers the noise of a point (a point is
    displaced by less than that with probability 99.7 % per axis-aligned Gaussian draw).
    What the sensor never saw - holes from dropout, the far side - no bound can cover:
    against the true surface the clearance is at least the certified one minus the
    cloud's *gap* (the largest distance from a true surface point to the nearest cloud
    point, :func:`cloud_gap`, measured for a simulated sensor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import coal
import numpy as np

from hrm_opt.constants import MAX_COORDINATE
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.obstacles import Obstacle, _as_vec
from hrm_opt.geometry.surface import SurfaceHierarchy

__all__ = ["PointCloud", "cloud_gap", "load_points"]

#: finest octree voxel a cloud may ask for [m] (finer voxels only deepen coal's octree)
MIN_RESOLUTION = 1e-4

#: file endings :func:`load_points` reads
POINT_FILES = (".npy", ".xyz", ".txt", ".ply", ".pcd")


def load_points(path) -> np.ndarray:
    """Read a point cloud ``(N, 3)`` [m] from ``.npy`` (an ``(N, 3)`` array), ``.xyz`` /
    ``.txt`` (whitespace columns, the first three are x y z), ``.ply`` (through trimesh)
    or ``.pcd`` (through pypcd4).

    Raises
    ------
    BadInputError
        ``field="file"``: missing, unreadable, empty, not three columns, or not finite.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in POINT_FILES:
        raise BadInputError(
            f"point cloud {path.name}: unknown file type {suffix or '(none)'!r}; "
            f"use one of {', '.join(POINT_FILES)}",
            field="file",
        )
    if not path.is_file():
        raise BadInputError(f"point cloud file not found: {path}", field="file")
    try:
        if suffix == ".npy":
            pts = np.load(path, allow_pickle=False)
        elif suffix in (".xyz", ".txt"):
            pts = np.loadtxt(path, ndmin=2)[:, :3]
        elif suffix == ".ply":
            import trimesh

            pts = np.asarray(trimesh.load(path, process=False).vertices)
        else:
            from pypcd4 import PointCloud as Pcd

            pts = Pcd.from_path(path).numpy(("x", "y", "z"))
    except Exception as exc:  # the readers raise their own types; one line for the user
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadInputError(
            f"cannot read point cloud {path.name}: {reason}", field="file"
        ) from None
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise BadInputError(
            f"point cloud {path.name}: expected (N, 3) points, got shape {pts.shape}", field="file"
        )
    return _check_points(pts, path.name)


def _check_points(pts, what: str) -> np.ndarray:
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise BadInputError(f"point cloud {what} is empty", field="file")
    if not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.all(np.isfinite(pts), axis=1)))
        raise BadInputError(f"point cloud {what}: {bad} non-finite point(s)", field="file")
    if np.abs(pts).max() > MAX_COORDINATE:
        raise BadInputError(
            f"point cloud {what} has points beyond +-{MAX_COORDINATE:g} m; give it in metres",
            field="file",
        )
    return pts


def cloud_gap(points, truth) -> float:
    """Largest distance from a point of the true surface (``truth (M, 3)``, densely
    sampled) to the nearest cloud point [m]: how far the truth may lie beyond what the
    sensor saw."""
    from scipy.spatial import cKDTree

    return float(cKDTree(np.asarray(points, float)).query(np.asarray(truth, float))[0].max())


@dataclass(frozen=True, eq=False)
class PointCloud(Obstacle):
    """An obstacle known from measured points (``points (N, 3)`` in its local frame).

    Attributes
    ----------
    points : (N, 3) array
        The cloud, local frame [m].
    resolution : float
        Edge of the octree's voxels [m], in ``(0, link radius]``.
    noise : float
        Standard deviation of the sensor's noise per axis [m] (0: exact points).
    source : str or None
        Where the points came from (a file, or the mesh a simulated sensor looked at).
    gap : float
        The cloud's gap against its true surface when known (:func:`cloud_gap`) [m], else
        NaN: reported, never used by the planners.
    """

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    resolution: float = 0.005
    noise: float = 0.0
    source: str | None = None
    gap: float = float("nan")
    kind = "points"
    analytic = False

    @classmethod
    def make(
        cls, name, points, resolution, noise=0.0, position=(0, 0, 0), rotation=None, source=None,
        gap=float("nan"),
    ) -> PointCloud:  # fmt: skip
        pts = _check_points(points, source or name)
        if not (math.isfinite(resolution) and resolution >= MIN_RESOLUTION):
            raise BadInputError(
                f"must be at least {1e3 * MIN_RESOLUTION:g} mm, got {resolution}",
                field="resolution",
            )
        if not (math.isfinite(noise) and noise >= 0):
            raise BadInputError(f"must be >= 0, got {noise}", field="noise")
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        return cls(name, _as_vec(position, "position"), R, pts, float(resolution), float(noise),
                   source, float(gap))  # fmt: skip

    @property
    def pad(self) -> float:
        """What every clearance row adds to the margin for this cloud [m]:
        ``sqrt(3) resolution + 3 noise`` (the module docstring)."""
        return math.sqrt(3.0) * self.resolution + 3.0 * self.noise

    @cached_property
    def world_points(self) -> np.ndarray:
        """The cloud in the world [m] (read-only)."""
        w = self.points @ self.rotation.T + self.position
        w.setflags(write=False)
        return w

    def geometry(self):
        return coal.makeOctree(np.ascontiguousarray(self.points, dtype=float), self.resolution)

    def _size(self):
        return float(np.ptp(self.points, axis=0).max()) / 2

    @cached_property
    def surface(self) -> SurfaceHierarchy:
        """The points as one-point surface elements of cover :attr:`pad` (world; built once)."""
        return SurfaceHierarchy.from_points(self.world_points, self.pad)

    @cached_property
    def _tree(self):
        from scipy.spatial import cKDTree

        return cKDTree(self.world_points)

    def signed_distance(self, points) -> np.ndarray:
        """Distance ``(m,)`` of world points to the cloud's balls of radius :attr:`pad`
        around its points [m] (negative within one): the solid the rows keep clear of."""
        return self._tree.query(np.atleast_2d(np.asarray(points, dtype=float)))[0] - self.pad

    def _local_triangles(self, resolution):
        idx = np.arange(len(self.points))
        return self.points, np.column_stack([idx, idx, idx])

    def surface_points(self, spacing):
        return np.array(self.world_points)

    def inflated(self, margin):
        raise BadInputError(
            "point-cloud obstacles are inflated by a distance margin, not geometrically"
        )

    def describe(self):
        return {**super().describe(), "source": self.source, "points": int(len(self.points)),
                "resolution": self.resolution, "noise": self.noise}  # fmt: skip
