"""A simulated depth sensor: the point cloud a scan of a surface gives.

:func:`sense_surface` lays points on a triangle surface at random, uniformly by area,
about ``spacing`` apart on average; keeps those seen from a viewpoint (the sight line
from the sensor reaches the point before any other triangle: exact ray casting,
:func:`hrm_opt.problem.scanpath.ray_first_hits`) and within its range; drops a fraction
at random and adds Gaussian noise. Seeded, so a problem file gives the same cloud every
time it is loaded.
"""

from __future__ import annotations

import math

import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = ["sense_surface"]

#: rays cast per block (memory: a block holds ``block x faces`` intersections)
_BLOCK = 256
#: most points a simulated scan lays on a surface (before visibility and dropout)
MAX_SENSOR_POINTS = 200_000


def sense_surface(
    vertices,
    faces,
    *,
    spacing: float,
    noise: float = 0.0,
    dropout: float = 0.0,
    viewpoint=None,
    max_range: float = math.inf,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate a depth sensor looking at a triangle surface.

    Parameters
    ----------
    vertices : (V, 3) array
        World vertices [m].
    faces : (F, 3) int array
    spacing : float
        Mean distance between neighbouring points [m], > 0 (one point per ``spacing**2``
        of area).
    noise : float
        Standard deviation of the measurement noise per axis [m], >= 0.
    dropout : float
        Fraction of the seen points lost, in ``[0, 1)``.
    viewpoint : (3,) array_like, optional
        Sensor position [m]; without one the whole surface is seen.
    max_range : float
        Points farther than this from the viewpoint are not seen [m].
    seed : int
        Seed of the sampling, the dropout and the noise.

    Returns
    -------
    cloud : (N, 3) array
        The measured points [m].
    truth : (N0, 3) array
        The surface points before visibility, dropout and noise [m] (the true surface as
        densely as the sensor samples it, for :func:`hrm_opt.geometry.pointcloud.cloud_gap`).
    """
    from hrm_opt.problem.scanpath import ray_first_hits

    for name, value, ok in (
        ("spacing", spacing, math.isfinite(spacing) and spacing > 0),
        ("noise", noise, math.isfinite(noise) and noise >= 0),
        ("dropout", dropout, 0.0 <= dropout < 1.0),
        ("max_range", max_range, max_range > 0),
    ):
        if not ok:
            raise BadInputError(f"out of range, got {value}", field=name)
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(int(seed))
    n = max(1, int(round(area.sum() / float(spacing) ** 2)))
    if n > MAX_SENSOR_POINTS:
        raise BadInputError(
            f"{n} points for {area.sum():.3g} m^2 at {1e3 * spacing:g} mm; at most "
            f"{MAX_SENSOR_POINTS}: give a spacing of at least "
            f"{1e3 * math.sqrt(area.sum() / MAX_SENSOR_POINTS):.1f} mm",
            field="spacing",
        )
    k = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])
    truth = np.einsum("nk,nkd->nd", w, tri[k])
    seen = np.ones(n, dtype=bool)
    if viewpoint is not None:
        eye = np.asarray(viewpoint, dtype=float).reshape(3)
        d = truth - eye
        dist = np.linalg.norm(d, axis=1)
        seen = dist <= max_range
        idx = np.flatnonzero(seen)
        for start in range(0, len(idx), _BLOCK):
            j = idx[start : start + _BLOCK]
            t, hit, _, _ = ray_first_hits(v, f, np.repeat(eye[None], len(j), 0), d[j])
            # seen: the first hit is the point's own triangle, or no sooner than the point
            seen[j] = (hit == k[j]) | (t >= 1.0 - 1e-9)
    cloud = truth[seen]
    if dropout > 0:
        cloud = cloud[rng.random(len(cloud)) >= dropout]
    if noise > 0:
        cloud = cloud + rng.normal(0.0, float(noise), cloud.shape)
    if not len(cloud):
        raise BadInputError("the sensor sees none of the surface", field="viewpoint")
    return cloud, truth
