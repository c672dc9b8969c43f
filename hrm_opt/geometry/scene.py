"""A scene: a set of obstacles with coal's broad phase and closest-distance queries.

The obstacle types themselves are in :mod:`hrm_opt.geometry.obstacles`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.obstacles import Obstacle

__all__ = ["Scene", "ClearanceQuery"]


@dataclass(frozen=True)
class ClearanceQuery:
    """The smallest signed distance between a query geometry and a scene.

    Attributes
    ----------
    distance : float
        Signed distance [m] (negative: penetration depth); ``inf`` for an empty scene.
    obstacle : int
        Index of the closest obstacle (-1 if none).
    point_query, point_obstacle : (3,) array
        Closest points on the query geometry and on the obstacle, world [m].
    """

    distance: float
    obstacle: int
    point_query: np.ndarray
    point_obstacle: np.ndarray


class Scene:
    """A set of obstacles with a coal broad phase.

    Parameters
    ----------
    obstacles : sequence of Obstacle
    """

    def __init__(self, obstacles=()):
        self.obstacles: list[Obstacle] = list(obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise BadInputError(f"obstacle names must be unique, repeated: {', '.join(dup)}")
        self._objects = [o.collision_object() for o in self.obstacles]
        self._manager = coal.DynamicAABBTreeCollisionManager()
        for obj in self._objects:
            obj.computeAABB()
            self._manager.registerObject(obj)
        self._manager.setup()
        if self.obstacles:
            boxes = [o.aabb() for o in self.obstacles]
            self.aabb_lower = np.array([b[0] for b in boxes])
            self.aabb_upper = np.array([b[1] for b in boxes])
        else:
            self.aabb_lower = self.aabb_upper = np.zeros((0, 3))

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self):
        return iter(self.obstacles)

    def index(self, name: str) -> int:
        """Index of the obstacle called ``name``."""
        for i, o in enumerate(self.obstacles):
            if o.name == name:
                return i
        raise BadInputError(
            f"no obstacle named {name!r}; obstacles: {', '.join(o.name for o in self.obstacles)}",
            field="name",
        )

    def nearby(self, lower, upper, margin: float = 0.0) -> np.ndarray:
        """Indices of obstacles whose AABB overlaps the box ``[lower, upper]`` grown by ``margin``.

        Uses coal's dynamic AABB tree (broad phase), so the cost grows gently with the
        number of obstacles.
        """
        if not self.obstacles:
            return np.zeros(0, dtype=int)
        lo = np.asarray(lower, dtype=float) - margin
        hi = np.asarray(upper, dtype=float) + margin
        half = np.maximum((hi - lo) / 2, 1e-9)
        probe = coal.CollisionObject(
            coal.Box(*(2 * half)), coal.Transform3s(np.eye(3), (lo + hi) / 2)
        )
        probe.computeAABB()
        cb = coal.CollisionCallBackCollect(len(self._objects) + 1)
        # the AABB tree prunes; the probe box's narrow phase keeps what reaches the box
        self._manager.collide(probe, cb)
        if cb.numCollisionPairs() == 0:
            return np.zeros(0, dtype=int)
        hits = [
            i for i, obj in enumerate(self._objects) if cb.exist(obj, probe) or cb.exist(probe, obj)
        ]
        return np.array(hits, dtype=int)

    def nearby_aabb(self, lower, upper, margin: float = 0.0) -> np.ndarray:
        """Same as :meth:`nearby` with a vectorised numpy AABB test (reference)."""
        lo = np.asarray(lower, dtype=float) - margin
        hi = np.asarray(upper, dtype=float) + margin
        ok = np.all((self.aabb_lower <= hi) & (self.aabb_upper >= lo), axis=1)
        return np.flatnonzero(ok)

    def distance(self, geometry, transform, candidates=None) -> ClearanceQuery:
        """Smallest signed distance from a coal geometry at ``transform`` to the obstacles.

        Parameters
        ----------
        geometry : coal.CollisionGeometry
        transform : coal.Transform3s
        candidates : array_like of int, optional
            Obstacle indices to test (default all).
        """
        best = ClearanceQuery(math.inf, -1, np.full(3, np.nan), np.full(3, np.nan))
        req = coal.DistanceRequest()
        idx = range(len(self.obstacles)) if candidates is None else candidates
        for i in idx:
            o = self.obstacles[i]
            res = coal.DistanceResult()
            d = coal.distance(geometry, transform, o.coal_geometry, o.transform, req, res)
            if d < best.distance:
                best = ClearanceQuery(
                    float(d),
                    int(i),
                    np.array(res.getNearestPoint1()),
                    np.array(res.getNearestPoint2()),
                )
        return best

    def signed_distance(self, points) -> np.ndarray:
        """Smallest signed distance ``(m,)`` [m] of points to any obstacle."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.obstacles:
            return np.full(len(pts), np.inf)
        return np.min([o.signed_distance(pts) for o in self.obstacles], axis=0)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """AABB of the whole scene ``(lower, upper)`` [m]."""
        return self.aabb_lower.min(axis=0), self.aabb_upper.max(axis=0)
