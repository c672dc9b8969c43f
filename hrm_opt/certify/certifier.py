"""The independent certifier: replay a motion and check it against the real geometry.

The certifier takes a sampled motion - configurations ``q`` along the base travel
``d_B`` of a traverse (replayed densely by the method layer, base-travel step at most
``L_D / 50``), or the configurations of a scan - puts the robot at every sample through
Pinocchio forward kinematics, and measures the distance from every collision geometry
of the URDF to every obstacle with coal (``pinocchio.computeDistances`` over a geometry
model that holds both). It checks bends and joint limits from ``q``, the tip error at
the goal, and how far the links deviate from the node polyline.

It shares no code with the planners: its obstacles are its own coal objects built from
the problem's plain fields (:mod:`hrm_opt.certify.scene`), with its own inside/outside
test of closed meshes, and it imports nothing of :mod:`hrm_opt.geometry`,
:mod:`hrm_opt.constraints`, :mod:`hrm_opt.methods` or :mod:`hrm_opt.problem` (a test
checks the whole import closure), so a planner bug cannot hide behind a shared helper.

Broad phase (default; ``Certifier(problem, broad_phase=False)`` checks every pair at
every sample, each sample through Pinocchio: the reference). Every sample is placed at
once by the certifier's own numpy forward kinematics of the chain, checked against
Pinocchio (the joint centres at ``_FK_CHECKS`` samples along the motion, every robot
geometry at the first and the last; on a mismatch the certifier falls back to the
reference). The robot geometries are bounded by swept spheres of segments (a link
cylinder by its axis and radius, a sphere by its centre), the obstacles by their own
volumes (:mod:`hrm_opt.certify.scene`), which give a lower bound of every
robot-geometry/obstacle distance at every sample: coarse (bounding spheres against
world boxes) for all, fine (segments against cores, oriented boxes, a closed mesh's
smaller boxes) where the coarse one is low. Coal's exact distance
(``pinocchio.computeDistance``) is taken only where a bound does not exceed the
smallest distance found so far, samples and pairs in order of their bounds (branch and
bound). The smallest distance, its pair, its sample (``clearance_at``, the earliest on
a tie), its closest points and so every failure are those of the reference; a sample
with a distance ``<= 1e-9`` is checked over every pair, as the reference does. The
bends, limits and deviation are screened with numpy and confirmed exactly, to the same
figures.

Every query starts from fresh coal requests: Pinocchio keeps each pair's last GJK
guess in its request, so a distance would otherwise depend on which samples were
measured before it (by up to coal's tolerance); here it depends on ``q`` alone, with
or without the broad phase.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from hrm_opt.certify.scene import cert_obstacles
from hrm_opt.constants import GOAL_TOLERANCE
from hrm_opt.exceptions import BadInputError
from hrm_opt.result import Status

__all__ = ["Certificate", "Certifier", "certify_trajectory", "certify_scan", "certify_reach"]

log = logging.getLogger(__name__)

#: lower bounds of the broad phase give this much away [m] and relative, far more than
#: coal's GJK tolerance (1e-6 relative) and the numpy kinematics' rounding (~1e-15 m)
_SLACK_ABS = 1e-5
_SLACK_REL = 1e-4
#: a distance at or below this is confirmed by a collision query (as in ``clearances``)
_CONTACT = 1e-9
#: pieces each robot segment is cut into for its boxes against obstacle boxes
_PIECES = 4
#: pairs of lowest coarse bound given a fine one first, for an upper bound of the minimum
_PROBES = 255
#: samples at which the numpy kinematics is compared with Pinocchio's
_FK_CHECKS = 8


@dataclass
class Certificate:
    """The certifier's verdict on a motion.

    Attributes
    ----------
    passed : bool
        True when the motion is collision-free (clearance >= margin), within bend and
        joint limits, and reaches the goal within tolerance.
    failures : list of str
        One line per failed check (empty when passed).
    status : Status
        ``SUCCESS``, ``COLLISION`` or ``INFEASIBLE`` (limits or goal missed).
    min_clearance_m : float
        Smallest signed distance between the robot and any obstacle over all samples [m].
    clearance_link, clearance_obstacle : str
        The robot geometry and the obstacle of that closest pair.
    clearance_at : float
        Where it happens: base travel ``d_B`` [m] (or sample index for scans).
    clearance_points : list
        The two closest points ``[[x, y, z] robot, [x, y, z] obstacle]`` [m].
    max_bend_deg : float
        Largest bend of any universal joint over the motion [deg].
    bend_limit_deg : float
        Smallest bend limit of the robot [deg].
    limit_violations : list of str
        Joint-limit and bend-limit violations (first few).
    tip_error_m : float
        Distance of the tip from the goal at the end [m].
    tip_path_length_m : float
        Length of the path the tip travels [m].
    deviation_m : float
        Largest distance of a point of any link's centreline from the node polyline [m].
    samples : int
        Number of configurations checked.
    step_m : float
        Largest base-travel step between samples [m].
    max_point_motion_m : float
        Largest displacement of any joint centre between consecutive samples [m]; the
        sampled clearance is exact at the samples and can be lower between them by at
        most this much.
    time_s : float
        Time spent certifying [s].
    extra : dict
        Task-specific figures (scans: per-point tip and camera-axis errors).
    """

    passed: bool
    failures: list = field(default_factory=list)
    status: Status = Status.SUCCESS
    min_clearance_m: float = math.inf
    clearance_link: str = ""
    clearance_obstacle: str = ""
    clearance_at: float = float("nan")
    clearance_points: list = field(default_factory=list)
    max_bend_deg: float = 0.0
    bend_limit_deg: float = 0.0
    limit_violations: list = field(default_factory=list)
    tip_error_m: float = float("nan")
    tip_path_length_m: float = 0.0
    deviation_m: float = 0.0
    samples: int = 0
    step_m: float = 0.0
    max_point_motion_m: float = 0.0
    time_s: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def message(self) -> str:
        """One line: ``"certified"`` or the failed checks."""
        return "certified" if self.passed else "; ".join(self.failures)

    @property
    def success(self) -> bool:
        return self.status == Status.SUCCESS

    def to_dict(self) -> dict:
        """JSON-ready: the status as its value, non-finite numbers as ``None``."""
        d = asdict(self)
        d["status"] = self.status.value
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def _point_polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance ``(m,)`` of points ``(m, 3)`` to a polyline ``(n, 3)``."""
    a, b = poly[:-1], poly[1:]
    e = b - a
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    out = np.full(len(points), np.inf)
    for start in range(0, len(points), 2048):
        p = points[start : start + 2048, None, :]
        t = np.clip(np.einsum("mij,ij->mi", p - a, e) / ee, 0.0, 1.0)
        d = np.linalg.norm(p - (a + t[..., None] * e), axis=2)
        out[start : start + 2048] = d.min(axis=1)
    return out


def _max_deviation(nodes: np.ndarray, poly: np.ndarray, n_points: int = 9) -> float:
    """Largest distance from the polyline ``(n >= 2, 3)`` of ``n_points`` points along
    every link of ``nodes`` ``(M, N + 1, 3)``.

    The same value as measuring every point against every segment: a point is measured
    so only when its distance to the segments nearest its link's two end points (at
    least its distance to the polyline) could exceed the largest distance found.
    """
    m, n1, _ = nodes.shape
    a, e = poly[:-1], poly[1:] - poly[:-1]
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    # the segment nearest each node, from expanded squares (only to choose segments)
    flat = nodes.reshape(-1, 3)
    pe = flat @ e.T - np.einsum("ij,ij->i", a, e)
    t = np.clip(pe / ee, 0.0, 1.0)
    d2 = np.einsum("ij,ij->i", flat, flat)[:, None] - 2.0 * flat @ a.T
    d2 += np.einsum("ij,ij->i", a, a) - 2.0 * t * pe + t * t * ee
    near = d2.argmin(axis=1).reshape(m, n1)
    # squared distance of every link point to those two segments, expanded along the link
    s = np.linspace(0.0, 1.0, n_points)
    start, step = nodes[:, :-1], nodes[:, 1:] - nodes[:, :-1]  # (M, N, 3)
    dd = np.einsum("mni,mni->mn", step, step)[..., None]
    upper2 = np.full((m, n1 - 1, n_points), np.inf)
    for j in (near[:, :-1], near[:, 1:]):
        w, ej, eej = start - a[j], e[j], ee[j][..., None]
        we = np.einsum("mni,mni->mn", w, ej)[..., None]
        de = np.einsum("mni,mni->mn", step, ej)[..., None]
        ww = np.einsum("mni,mni->mn", w, w)[..., None]
        wd = np.einsum("mni,mni->mn", w, step)[..., None]
        proj = we + s * de
        t = np.clip(proj / eej, 0.0, 1.0)
        r2 = ww + s * (2.0 * wd + s * dd) - t * (2.0 * proj - t * eej)
        upper2 = np.minimum(upper2, r2)
    upper2 = upper2.ravel()
    sc = s[:, None]

    def exact(idx):
        mi, rest = np.divmod(idx, (n1 - 1) * n_points)
        ki, si = np.divmod(rest, n_points)
        pts = nodes[mi, ki] * (1 - sc[si]) + nodes[mi, ki + 1] * sc[si]
        return float(_point_polyline_distance(pts, poly).max())

    top = np.argpartition(-upper2, min(255, len(upper2) - 1))[:256]
    best = exact(top)
    upper2[top] = -np.inf
    rest = np.flatnonzero(upper2 + 1e-12 > best * best)  # 1e-12 m^2: the expansion's rounding
    return max(best, exact(rest)) if len(rest) else best


def _segment_segment_distance(p1, q1, p2, q2) -> np.ndarray:
    """Distance between segments ``[p1, q1]`` and ``[p2, q2]``, components first: arrays
    ``(3, n)`` (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = (d1 * d1).sum(axis=0)
    e = (d2 * d2).sum(axis=0)
    f = (d2 * r).sum(axis=0)
    c = (d1 * r).sum(axis=0)
    b = (d1 * d2).sum(axis=0)
    tiny = 1e-300
    pa, pe = a > 1e-24, e > 1e-24
    denom = a * e - b * b
    general = pa & pe & (denom > 1e-12 * a * e)
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = np.where(pe, (b * s + f) / np.maximum(e, tiny), 0.0)
    s_lo = np.where(pa, np.clip(-c / np.maximum(a, tiny), 0.0, 1.0), 0.0)
    s_hi = np.where(pa, np.clip((b - c) / np.maximum(a, tiny), 0.0, 1.0), 0.0)
    # t < 0, or a point as the second segment (t = 0): the first segment's point
    # nearest p2; t > 1: nearest q2
    s = np.where((t < 0.0) | ~pe, s_lo, np.where(t > 1.0, s_hi, s))
    t = np.clip(t, 0.0, 1.0)
    gap = r + s * d1 - t * d2
    return np.sqrt((gap * gap).sum(axis=0))


def _pieces_box_distance(la: np.ndarray, lb: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Lower bound of the distance from segments ``[la, lb]`` to boxes ``[lo, hi]``
    (components first, broadcast: ``(3, n)`` each, or segments ``(3, K, n)`` in the
    frames of ``K`` boxes ``(3, K, 1)``): the smallest distance from the boxes of
    ``_PIECES`` pieces of each segment, ``(n,)`` or ``(K, n)``."""
    total = None
    for i in range(_PIECES):
        f0, f1 = i / _PIECES, (i + 1) / _PIECES
        g2 = 0.0
        for ax in range(3):
            x0 = la[ax] + f0 * (lb[ax] - la[ax])
            x1 = la[ax] + f1 * (lb[ax] - la[ax])
            pmin, pmax = np.minimum(x0, x1), np.maximum(x0, x1)
            g = np.maximum(np.maximum(lo[ax] - pmax, pmin - hi[ax]), 0.0)
            g2 = g2 + g * g
        total = g2 if total is None else np.minimum(total, g2)
    return np.sqrt(total)


def _cylinder_bound(axial: np.ndarray, dist: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Lower bound of the distance from a cylinder (axis segment, radius ``r``) to a set
    whose points are at least ``dist`` from the axis segment and at least ``axial``
    beyond the planes of its ends (along the axis).

    A point ``x`` at axial excess ``a`` and distance ``D`` from the segment is at
    ``sqrt(a^2 + (sqrt(D^2 - a^2) - r)_+^2)`` from the cylinder, which grows with both,
    so the bounds give a bound. It is ``(dist - r)_+`` (the capsule's) for ``axial = 0``
    and exact straight beyond an end, where the capsule's cap gives ``r`` away.
    """
    d = np.maximum(dist, axial)
    radial = np.maximum(np.sqrt(np.maximum(d * d - axial * axial, 0.0)) - r, 0.0)
    return np.sqrt(axial * axial + radial * radial)


_AXES = {
    "JointModelRX": ("revolute", (1.0, 0.0, 0.0)),
    "JointModelRY": ("revolute", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("revolute", (0.0, 0.0, 1.0)),
    "JointModelPX": ("prismatic", (1.0, 0.0, 0.0)),
    "JointModelPY": ("prismatic", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("prismatic", (0.0, 0.0, 1.0)),
}


class _ChainKinematics:
    """The certifier's own forward kinematics of a serial chain of 1-DOF revolute and
    prismatic joints, vectorised over samples (numpy); ``None`` from :meth:`build` for
    other joints."""

    def __init__(self, joints, njoints):
        self.joints = joints
        self.njoints = njoints

    @classmethod
    def build(cls, model) -> _ChainKinematics | None:
        joints = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            name = jm.shortname()
            if name in _AXES:
                kind, axis = _AXES[name]
                axis = np.array(axis)
            elif name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                kind = "revolute" if "Revolute" in name else "prismatic"
                axis = np.asarray(jm.axis, dtype=float).reshape(3)
            else:
                return None
            if jm.nq != 1 or model.parents[j] >= j:
                return None
            pl = model.jointPlacements[j]
            joints.append(
                (j, int(model.parents[j]), int(jm.idx_q), kind, axis,
                 np.array(pl.rotation), np.array(pl.translation))
            )  # fmt: skip
        return cls(joints, model.njoints)

    def placements(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations ``(M, J, 3, 3)`` and translations ``(M, J, 3)`` of every joint."""
        m = len(qs)
        R = np.empty((m, self.njoints, 3, 3))
        t = np.empty((m, self.njoints, 3))
        R[:, 0] = np.eye(3)
        t[:, 0] = 0.0
        for j, parent, iq, kind, axis, R0, p0 in self.joints:
            Rp = R[:, parent]
            base = Rp if np.array_equal(R0, np.eye(3)) else Rp @ R0
            t[:, j] = t[:, parent] if not p0.any() else t[:, parent] + Rp @ p0
            theta = qs[:, iq]
            if kind == "prismatic":
                R[:, j] = base
                t[:, j] += (base @ axis) * theta[:, None]
                continue
            c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
            unit = np.flatnonzero(axis == 1.0)
            if len(unit) == 1 and np.count_nonzero(axis) == 1:
                # about a frame axis: turn the other two columns
                x = int(unit[0])
                u, v = (x + 1) % 3, (x + 2) % 3
                R[:, j, :, x] = base[:, :, x]
                R[:, j, :, u] = c * base[:, :, u] + s * base[:, :, v]
                R[:, j, :, v] = c * base[:, :, v] - s * base[:, :, u]
                continue
            K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                          [-axis[1], axis[0], 0.0]])  # fmt: skip
            rot = np.eye(3) + s[:, :, None] * K + (1.0 - c)[:, :, None] * (K @ K)
            R[:, j] = base @ rot
        return R, t


def _robot_segments(gm: pin.GeometryModel, n_robot: int):
    """Per robot geometry: its parent joint, the end points of a segment in the parent
    joint's frame and a radius whose swept sphere holds the shape."""
    import coal

    parents, ends, radii, flat = [], [], [], []
    for i in range(n_robot):
        g = gm.geometryObjects[i]
        shape = g.geometry
        if isinstance(shape, coal.Sphere):
            local, r = np.zeros((2, 3)), float(shape.radius)
        elif isinstance(shape, (coal.Cylinder, coal.Capsule)):
            h = float(shape.halfLength)
            local, r = np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(shape.radius)
        elif isinstance(shape, coal.Box):
            half = np.array(shape.halfSide, dtype=float)
            k = int(np.argmax(half))
            local = np.zeros((2, 3))
            local[0, k], local[1, k] = -half[k], half[k]
            r = float(np.linalg.norm(np.delete(half, k)))
        else:
            shape.computeLocalAABB()
            c = np.array(shape.aabb_center, dtype=float)
            local, r = np.array([c, c]), float(shape.aabb_radius)
        pl = g.placement
        flat.append(isinstance(shape, coal.Cylinder) and float(shape.halfLength) > 0.0)
        parents.append(int(g.parentJoint))
        ends.append(local @ np.array(pl.rotation).T + np.array(pl.translation))
        radii.append(r)
    return (
        np.array(parents, dtype=int),
        np.array(ends).reshape(-1, 2, 3),
        np.array(radii),
        np.array(flat, dtype=bool),
    )


class _BroadPhase:
    """Bounding volumes of the broad phase, arrays components first.

    Robot geometry ``g``: a segment (mid point ``mid``, half vector ``half`` in its
    parent joint's frame) with a radius whose swept sphere holds the shape, and the
    sphere about ``mid`` that holds that. Obstacle ``o``: its world box, and in its local
    frame a core segment with a radius and/or boxes (:mod:`hrm_opt.certify.scene`).
    """

    def __init__(self, kin: _ChainKinematics, gm, n_robot: int, obstacles):
        self.kin = kin
        self.parents, ends, self.radius, self.cylinder = _robot_segments(gm, n_robot)
        placements = [gm.geometryObjects[i].placement for i in range(n_robot)]
        self.local_rotation = np.array([pl.rotation for pl in placements]).reshape(-1, 3, 3)
        self.local_translation = np.array([pl.translation for pl in placements]).reshape(-1, 3)
        self.mid = 0.5 * (ends[:, 0] + ends[:, 1])
        self.half = 0.5 * (ends[:, 1] - ends[:, 0])
        self.rho = self.radius + np.linalg.norm(self.half, axis=1)
        lower = np.array([o.lower for o in obstacles]).reshape(-1, 3)
        upper = np.array([o.upper for o in obstacles]).reshape(-1, 3)
        self.box_mid, self.box_half = 0.5 * (lower + upper), 0.5 * (upper - lower)
        n = len(obstacles)
        self.rot = np.array([o.rotation for o in obstacles]).reshape(n, 3, 3)
        self.pos = np.array([o.position for o in obstacles]).reshape(n, 3)
        self.has_core = np.array([o.core is not None for o in obstacles], dtype=bool)
        core = np.zeros((n, 2, 3))
        for j, o in enumerate(obstacles):
            if o.core is not None:
                core[j] = o.core
        self.core, self.core_radius = core, np.array([o.core_radius for o in obstacles])
        # one box along the obstacle's own axes, or the lower and upper corners of K
        # oriented boxes (3, K, 1), components first, their axes (K, 3, 3), and the
        # smaller boxes within them (corners (3, S), axes, sub_of) or None
        single = np.zeros((n, 2, 3))
        self.n_boxes = np.zeros(n, dtype=int)
        self.many_boxes = {}
        for j, o in enumerate(obstacles):
            if len(o.boxes) == 1 and np.array_equal(o.box_axes[0], np.eye(3)):
                single[j], self.n_boxes[j] = o.boxes[0], 1
            elif len(o.boxes):
                corners = o.boxes.transpose(1, 2, 0)[..., None]  # (2, 3, K, 1)
                sub = None
                if len(o.sub_boxes):
                    sub_corners = o.sub_boxes.transpose(1, 2, 0)  # (2, 3, S)
                    sub = (sub_corners[0], sub_corners[1], o.sub_axes, o.sub_of)
                self.many_boxes[j] = (corners[0], corners[1], o.box_axes, sub)
                self.n_boxes[j] = len(o.boxes)
        self.refinable = np.array([len(o.sub_boxes) > 0 for o in obstacles], dtype=bool)
        self.single_box = single

    def segments(self, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World mid points and half vectors ``(3, M, G)`` of the robot segments."""
        Rg, tg = R[:, self.parents], t[:, self.parents]
        c = np.einsum("mgij,gj->img", Rg, self.mid) + tg.transpose(2, 0, 1)
        h = np.einsum("mgij,gj->img", Rg, self.half)
        return np.ascontiguousarray(c), np.ascontiguousarray(h)

    def coarse(self, c: np.ndarray) -> np.ndarray:
        """``(M, G * O)`` lower bounds: bounding spheres against the world boxes."""
        _, m, g = c.shape
        flat = c.reshape(3, -1)
        acc = np.zeros((len(self.box_mid), m * g))
        for ax in range(3):
            gap = np.abs(flat[ax][None, :] - self.box_mid[:, ax, None])
            gap -= self.box_half[:, ax, None]
            np.maximum(gap, 0.0, out=gap)
            acc += gap * gap
        np.sqrt(acc, out=acc)
        out = acc.T.reshape(m, g, -1) - self.rho[:, None]
        return out.reshape(m, -1)

    def fine(self, c, h, gi, oi, cap: float | None = None) -> np.ndarray:
        """Lower bounds ``(n,)`` for segments ``c -+ h`` (``(3, n)``) of robot geometries
        ``gi`` against obstacles ``oi``, from the obstacles' own volumes. With ``cap``,
        a closed mesh's boxes whose bound is at most ``cap`` are bounded again by their
        smaller boxes."""
        out = np.full(len(gi), -np.inf)
        if not len(gi):
            return out
        r = self.radius[gi]
        # both end points in each obstacle's frame: x_local = R^T (x - p)
        rot, pos = self.rot[oi], self.pos[oi]
        la, lb = (
            np.einsum("ijn,in->jn", rot.transpose(1, 2, 0), x - pos.T) for x in (c - h, c + h)
        )
        hl = np.sqrt(((lb - la) ** 2).sum(axis=0)) * 0.5  # half length
        cyl = self.cylinder[gi] & (hl > 0.0)
        inv = np.where(cyl, 1.0 / np.where(cyl, hl, 1.0), 0.0)

        def bound(sel, dist, axial):
            """Robot cylinders: ``_cylinder_bound``; other shapes: ``dist - r`` (the
            entries ``sel`` along the last axis)."""
            rs, cs = r[sel], cyl[sel]
            return np.where(cs, _cylinder_bound(axial, dist, rs), dist - rs)

        def box_bound(sel, sa, sb, lo, hi):
            """Bound against boxes ``[lo, hi]``, the segments ``sa``/``sb`` in their frames
            (components first, broadcast, the entries ``sel`` along the last axis)."""
            d = _pieces_box_distance(sa, sb, lo, hi)
            us, cs = 0.5 * (sb - sa), 0.5 * (sa + sb)
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            # the box along the axis: centre offset and half extent, times |u|
            centre = (us * (mid - cs)).sum(axis=0)
            extent = (np.abs(us) * half).sum(axis=0)
            axial = np.maximum(np.abs(centre) - extent, 0.0) * inv[sel] - hl[sel]
            return bound(sel, d, np.maximum(axial, 0.0))

        core = self.has_core[oi]
        if core.any():
            sel = np.flatnonzero(core)
            cc = self.core[oi[sel]]
            w0, w1 = cc[:, 0].T, cc[:, 1].T
            sa, sb = la[:, sel], lb[:, sel]
            d = _segment_segment_distance(sa, sb, w0, w1)
            # the core's end points along the axis, from the segment's centre [m]
            us, cs = 0.5 * (sb - sa), 0.5 * (sa + sb)
            p0 = (us * (w0 - cs)).sum(axis=0) * inv[sel]
            p1 = (us * (w1 - cs)).sum(axis=0) * inv[sel]
            h = hl[sel]
            axial = np.maximum(np.maximum(np.minimum(p0, p1) - h, -h - np.maximum(p0, p1)), 0.0)
            b = bound(sel, d, axial) - self.core_radius[oi[sel]]
            out[sel] = np.maximum(out[sel], b)

        sel = np.flatnonzero(self.n_boxes[oi] == 1)
        if len(sel):
            box = self.single_box[oi[sel]]
            b = box_bound(sel, la[:, sel], lb[:, sel], box[:, 0].T, box[:, 1].T)
            out[sel] = np.maximum(out[sel], b)
        for j, (lo, hi, axes, sub) in self.many_boxes.items():
            sel = np.flatnonzero(oi == j)
            if not len(sel):
                continue
            # the segments in every box's frame, (3, K, n)
            k_count = len(axes)
            flat_axes = axes.reshape(-1, 3)
            sa = (flat_axes @ la[:, sel]).reshape(k_count, 3, -1).transpose(1, 0, 2)
            sb = (flat_axes @ lb[:, sel]).reshape(k_count, 3, -1).transpose(1, 0, 2)
            b = box_bound(sel, sa, sb, lo, hi)  # (K, n)
            if cap is not None and sub is not None:
                sub_lo, sub_hi, sub_axes, sub_of = sub
                k, e = np.nonzero(b <= cap)
                if len(e):
                    ch = sub_of[k].T  # (S, P): the smaller boxes of each near box
                    ax = sub_axes[ch]  # (S, P, 3, 3)
                    xa, xb = la[:, sel[e]], lb[:, sel[e]]
                    pa = np.stack([sum(ax[..., q, i] * xa[i] for i in range(3)) for q in range(3)])
                    pb = np.stack([sum(ax[..., q, i] * xb[i] for i in range(3)) for q in range(3)])
                    bs = box_bound(sel[e], pa, pb, sub_lo[:, ch], sub_hi[:, ch]).min(axis=0)
                    b[k, e] = np.maximum(b[k, e], bs)
            out[sel] = np.maximum(out[sel], b.min(axis=0))
        return np.where(np.isnan(out), -np.inf, out)


class Certifier:
    """Checks motions of a problem's robot against its obstacles (build once, reuse).

    Parameters
    ----------
    problem : Problem
    margin : float
        Required clearance [m] (default 0: touching is not allowed, any gap is).
    broad_phase : bool
        Prune robot-geometry/obstacle pairs by bounding volumes before coal's exact
        distance (default; same verdict, clearance, pair and place as without). False:
        every pair at every sample, each sample through Pinocchio (the reference).
    obstacles : sequence, optional
        The obstacles to check against (default: the problem's scene); anything with
        their plain fields (the scene after some events, :func:`scene_after`).
    """

    def __init__(self, problem, margin: float = 0.0, *, broad_phase: bool = True, obstacles=None):
        self.problem = problem
        self.broad_phase = bool(broad_phase)
        self.robot = problem.robot
        self.margin = float(margin)
        robot = self.robot
        gm = pin.GeometryModel()
        n_robot = 0
        if robot.collision_model is not None:
            for g in robot.collision_model.geometryObjects:
                gm.addGeometryObject(pin.GeometryObject(g))
                n_robot += 1
        self.n_robot = n_robot
        scene = problem.scene if obstacles is None else _Obstacles(list(obstacles))
        self.obstacles = cert_obstacles(scene)
        self.obstacle_names = []
        for o in self.obstacles:
            placement = pin.SE3(o.rotation, o.position)
            gm.addGeometryObject(pin.GeometryObject(f"obstacle:{o.name}", 0, placement, o.geometry))
            self.obstacle_names.append(o.name)
        for i in range(n_robot):
            for j in range(n_robot, n_robot + len(self.obstacle_names)):
                gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = gm.createData()
        self.model = robot.model
        self.data = robot.model.createData()
        self._pairs = [(cp.first, cp.second) for cp in gm.collisionPairs]
        # Pinocchio stores each query's GJK guess in its request and starts the next
        # query of the pair from it, so a distance would depend on which samples were
        # measured before (by up to coal's tolerance, ~1e-6 relative). Every sample
        # starts from fresh requests instead: a distance depends on q alone.
        fresh = gm.createData()
        self._distance_requests = fresh.distanceRequests
        self._collision_requests = fresh.collisionRequests
        self._bounds = None  # broad-phase data, built on first use

    # ------------------------------------------------------------------ broad phase
    def _broad(self):
        """The broad phase's kinematics and bounding volumes (None without them)."""
        if self._bounds is None:
            kin = _ChainKinematics.build(self.model)
            if kin is None:
                self._bounds = False
            else:
                self._bounds = _BroadPhase(kin, self.geom_model, self.n_robot, self.obstacles)
        return self._bounds or None

    @staticmethod
    def _adjusted(raw: np.ndarray) -> np.ndarray:
        """Lower bounds of coal's distance from lower bounds ``raw`` of the true one.

        ``-inf`` where ``raw <= 0``: the bounding volumes touch and the pair may
        penetrate arbitrarily. Positive bounds give coal's tolerance away, and bounds at
        or below ``_CONTACT`` are lowered to ``-_CONTACT`` at most, for a contact that
        the collision query of :meth:`clearances` turns into ``-1e-9``.
        """
        lb = np.where(raw > 0.0, raw - (_SLACK_ABS + _SLACK_REL * np.abs(raw)), -np.inf)
        return np.where(lb > _CONTACT, lb, np.minimum(lb, -_CONTACT))

    def _exact(self, q, k: int) -> float:
        """Coal's distance of pair ``k`` at ``q`` (fresh requests, as :meth:`clearances`)."""
        gm, gd = self.geom_model, self.geom_data
        pin.updateGeometryPlacements(self.model, self.data, gm, gd, q)
        gd.distanceRequests = self._distance_requests
        return pin.computeDistance(gm, gd, k).min_distance

    def _closest_broad(self, qs: np.ndarray, at: np.ndarray, R: np.ndarray, t: np.ndarray):
        """The closest pair over all samples, as :meth:`clearances` at every sample would
        find it (earliest sample on a tie), by branch and bound.

        1. A coarse lower bound of every pair at every sample: each robot geometry's
           bounding sphere against each obstacle's world box.
        2. ``U``: exact distances of the pairs with the lowest fine bounds among those
           with the lowest coarse ones. The minimum is at most ``U``, so only pairs whose
           coarse bound is at most ``U`` get a fine bound (their segments against the
           obstacles' own volumes).
        3. Samples in order of their lowest bound, pairs in order of theirs; exact
           distances only while a bound does not exceed the best found (nor ``U``).
        """
        bp: _BroadPhase = self._bounds
        c, h = bp.segments(R, t)  # (3, M, G) mid points and half segments
        m_count, g_count, n_obs = len(qs), len(bp.parents), len(bp.box_mid)
        n_pairs = g_count * n_obs
        raw = bp.coarse(c).ravel()  # pair k: robot geometry k // O, obstacle k % O
        flat = self._adjusted(raw)
        done = np.zeros(flat.size, dtype=bool)

        def refine(idx, cap=None):
            mi, k = np.divmod(idx, n_pairs)
            gi, oi = np.divmod(k, n_obs)
            fine = bp.fine(c[:, mi, gi], h[:, mi, gi], gi, oi, cap)
            flat[idx] = self._adjusted(np.maximum(raw[idx], fine))
            done[idx] = True

        first = np.argpartition(flat, min(_PROBES, flat.size - 1))[: _PROBES + 1]
        refine(first)
        upper_bound = math.inf
        # the lowest finite bounds (usually the closest pairs: the bounds of link
        # cylinders are tight) and the lowest touching ones (a collision), of distinct
        # samples
        order = first[np.argsort(flat[first], kind="stable")]
        finite = np.isfinite(flat[order])
        for group, count in ((order[finite], 4), (order[~finite], 2)):
            tried = set()
            for i in group:
                m = int(i // n_pairs)
                if m not in tried:
                    tried.add(m)
                    upper_bound = min(upper_bound, self._exact(qs[m], int(i % n_pairs)))
                    if len(tried) == count:
                        break
        # the pairs that can still matter; closed meshes down to their smaller boxes
        rest = np.flatnonzero(flat <= upper_bound)
        rest = rest[~done[rest] | bp.refinable[rest % n_pairs % n_obs]]
        if len(rest):
            refine(rest, upper_bound)
        lb = flat.reshape(m_count, n_pairs)
        per_sample = lb.min(axis=1)

        # 3. branch and bound
        gm, gd, model, data = self.geom_model, self.geom_data, self.model, self.data
        best_d, best_m, best = math.inf, -1, (math.inf, -1, None, None, float("nan"))
        for m in np.argsort(per_sample, kind="stable"):
            if per_sample[m] > best_d:
                break
            cap = min(best_d, upper_bound)
            row = lb[m]
            cand = np.flatnonzero(row <= cap)
            if not len(cand):
                continue
            pin.updateGeometryPlacements(model, data, gm, gd, qs[m])
            gd.distanceRequests = self._distance_requests
            local, lk = math.inf, -1
            for k in cand[np.argsort(row[cand], kind="stable")]:
                if row[k] > min(cap, local):
                    break
                dk = pin.computeDistance(gm, gd, int(k)).min_distance
                if dk < local or (dk == local and k < lk):
                    local, lk = dk, int(k)
            if lk < 0 or local > cap:
                continue
            if local <= _CONTACT:  # the contact check of clearances, over every pair
                d, k, p1, p2 = self.clearances(qs[m])
            else:
                r = gd.distanceResults[lk]
                d, k = local, lk
                p1, p2 = np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2())
            if d < best_d or (d == best_d and m < best_m):
                best_d, best_m = d, int(m)
                best = (d, k, p1, p2, float(at[m]))
        return best

    def _kinematics_agree(self, R, t, qs, nodes) -> bool:
        """The numpy kinematics places the joint centres and the tip (``nodes``) where
        Pinocchio does at ``_FK_CHECKS`` samples spread over the motion, and every robot
        geometry at the first and the last, within 1e-9 m."""
        for m in np.unique(np.linspace(0, len(qs) - 1, _FK_CHECKS).round().astype(int)):
            if not np.abs(nodes[m] - self.robot.nodes(qs[m])).max() <= 1e-9:
                return False
        bp: _BroadPhase = self._bounds
        gm, gd = self.geom_model, self.geom_data
        for m in {0, len(qs) - 1} if self.n_robot else ():
            pin.updateGeometryPlacements(self.model, self.data, gm, gd, qs[m])
            Rg = R[m, bp.parents]
            mine = np.concatenate(
                [Rg @ bp.local_rotation, (Rg @ bp.local_translation[..., None])[..., 0]
                 [..., None] + t[m, bp.parents][..., None]], axis=2)  # fmt: skip
            theirs = np.array([gd.oMg[i].homogeneous[:3] for i in range(self.n_robot)])
            if not np.abs(mine - theirs).max() <= 1e-9:
                return False
        return True

    def _tip_positions(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``(M, 3)`` tip positions from the joint placements of :class:`_ChainKinematics`."""
        frame = self.model.frames[self.robot.tip_frame_id]
        j = int(frame.parentJoint)
        return R[:, j] @ np.array(frame.placement.translation) + t[:, j]

    # ------------------------------------------------------------------ distances
    def clearances(self, q) -> tuple[float, int, np.ndarray, np.ndarray]:
        """Smallest robot-obstacle signed distance at one configuration.

        Returns
        -------
        distance : float
            [m], negative on penetration (``inf`` without obstacles).
        pair : int
            Index of the collision pair.
        p_robot, p_obstacle : (3,) arrays
            The closest points [m].
        """
        if not self._pairs:
            return math.inf, -1, np.full(3, np.nan), np.full(3, np.nan)
        self.geom_data.distanceRequests = self._distance_requests
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        results = self.geom_data.distanceResults
        d = np.fromiter((r.min_distance for r in results), float, len(results))
        k = int(np.argmin(d))
        dist = float(d[k])
        if dist <= 1e-9:
            # meshes (BVH) report 0 on contact: confirm with a collision query
            self.geom_data.collisionRequests = self._collision_requests
            pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, False)
            hit = [i for i, r in enumerate(self.geom_data.collisionResults) if r.isCollision()]
            if hit and dist > 0:
                dist, k = -1e-9, hit[0]
        r = results[k]
        return dist, k, np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2())

    def _containment(self, nodes: np.ndarray, at: np.ndarray, best: tuple) -> tuple:
        """Links wholly inside a closed non-convex mesh (whose coal distance is unsigned).

        The joint centres and link midpoints inside a mesh's AABB are tested with the
        generalized winding number; a point inside is a penetration at least as deep as
        its distance to the surface.
        """
        meshes = [(j, o) for j, o in enumerate(self.obstacles) if o.closed_mesh]
        if not meshes:
            return best
        mids = 0.5 * (nodes[:, :-1] + nodes[:, 1:])
        pts = np.concatenate([nodes, mids], axis=1)  # (M, 2N+1, 3)
        flat = pts.reshape(-1, 3)
        sample = np.repeat(np.arange(len(nodes)), pts.shape[1])
        for j, mesh in meshes:
            cand = np.flatnonzero(np.all((flat >= mesh.lower) & (flat <= mesh.upper), axis=1))
            if not len(cand):
                continue
            inside = cand[mesh.inside(flat[cand])]
            if len(inside):
                depth = -mesh.surface_distance(flat[inside])
                k = int(np.argmin(depth))
                d = float(depth[k]) - self.robot.link_radius
                if d < best[0]:
                    p = flat[inside[k]]
                    best = (d, -1 - j, p, p, float(at[sample[inside[k]]]))
        return best

    def pair_names(self, k: int) -> tuple[str, str]:
        if k < 0:  # containment found by _containment: obstacle index -1 - k
            return "link (inside mesh)", self.obstacle_names[-1 - k]
        i, j = self._pairs[k]
        link = self.geom_model.geometryObjects[i].name
        obstacle = self.obstacle_names[j - self.n_robot]
        return link, obstacle

    # ------------------------------------------------------------------ checks
    def check(
        self,
        qs,
        *,
        at=None,
        nodes_poly=None,
        goal=None,
        goal_tolerance=None,
        tip_frame_samples=None,
    ) -> Certificate:
        """Certify a sampled motion.

        Parameters
        ----------
        qs : (M, nq) array_like
            Configurations along the motion.
        at : (M,) array_like, optional
            Their base travels ``d_B`` [m] (default: sample index).
        nodes_poly : (n, 3) array_like, optional
            The polyline the links should follow (for the deviation).
        goal : (3,) array_like, optional
            Goal of the tip [m]; checked at the last sample.
        goal_tolerance : float, optional
            Accepted tip error [m].
        """
        t0 = time.perf_counter()
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        at = np.arange(len(qs), dtype=float) if at is None else np.asarray(at, dtype=float)
        robot = self.robot
        failures: list[str] = []
        if not np.all(np.isfinite(qs)):
            cert = Certificate(
                False, ["trajectory contains NaN or inf"], Status.INFEASIBLE, samples=len(qs)
            )
            cert.time_s = time.perf_counter() - t0
            return cert

        broad = self._broad() if self.broad_phase and len(qs) else None
        if broad is not None:
            # every sample at once: the joint centres and the tip from the numpy
            # kinematics, checked against Pinocchio's along the motion
            R, t = broad.kin.placements(qs)
            nodes = np.concatenate(
                [t[:, robot.node_joint_ids], self._tip_positions(R, t)[:, None]], axis=1
            )
            if not self._kinematics_agree(R, t, qs, nodes):
                log.warning("certifier: numpy kinematics disagrees with Pinocchio; no broad phase")
                broad = None
        if broad is None:
            # the joint centres and the tip from Pinocchio, at every sample (the reference)
            nodes = np.array([robot.nodes(q) for q in qs]).reshape(len(qs), robot.n_joints + 1, 3)
        if broad is not None:
            best = (
                self._closest_broad(qs, at, R, t)
                if self._pairs
                else (math.inf, -1, None, None, float("nan"))
            )
        else:
            best = (math.inf, -1, None, None, float("nan"))
            for q, a in zip(qs, at, strict=True):
                d, k, p1, p2 = self.clearances(q)
                if d < best[0]:
                    best = (d, k, p1, p2, float(a))

        best = self._containment(nodes, at, best)
        cert = Certificate(passed=True, samples=len(qs))
        cert.min_clearance_m = float(best[0])
        if best[2] is not None:
            cert.clearance_link, cert.clearance_obstacle = self.pair_names(best[1])
            cert.clearance_points = [best[2].tolist(), best[3].tolist()]
            cert.clearance_at = best[4]
        if best[0] < self.margin:
            failures.append(
                f"collision: {cert.clearance_link} vs obstacle '{cert.clearance_obstacle}' at "
                f"d_B = {cert.clearance_at:.4f}: clearance {best[0] * 1000:.2f} mm < "
                f"{self.margin * 1000:.2f} mm"
            )

        # bends and joint limits, from q
        lim_tol = 1e-7
        if broad is not None:
            # numpy bends; the largest from the robot's own bend_angles at the samples
            # whose numpy bend comes within 1e-9 of it
            idx = np.array([uj.q_index for uj in robot.joints], dtype=int).reshape(-1, 2)
            cosb = np.cos(qs[:, idx[:, 0]]) * np.cos(qs[:, idx[:, 1]])
            bends = np.arccos(np.clip(cosb, -1.0, 1.0))
            top = np.flatnonzero(bends.max(axis=1) >= bends.max() - 1e-9)
            cert.max_bend_deg = float(
                np.degrees(max(float(robot.bend_angles(qs[m]).max()) for m in top))
            )
        else:
            bends = np.array([robot.bend_angles(q) for q in qs]).reshape(len(qs), robot.n_joints)
            cert.max_bend_deg = float(np.degrees(bends.max())) if bends.size else 0.0
        if broad is not None:
            # the robot's own limit check only where a coordinate or a bend comes within
            # 1e-9 of its limit (the same comparisons as ``limit_violations``)
            lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
            flagged = (
                np.any(qs < lo - lim_tol + 1e-9, axis=1)
                | np.any(qs > hi + lim_tol - 1e-9, axis=1)
                | np.any(bends > np.asarray(robot.max_bend) + lim_tol - 1e-9, axis=1)
            )
            to_check = np.flatnonzero(flagged)
        else:
            to_check = range(len(qs))
        cert.bend_limit_deg = float(np.degrees(robot.max_bend.min()))
        violations = []
        for m in to_check:
            for v in robot.limit_violations(qs[m], tol=lim_tol):
                violations.append(f"{v} at {at[m]:.4f}")
                if len(violations) >= 5:
                    break
            if len(violations) >= 5:
                break
        cert.limit_violations = violations
        if violations:
            failures.append(f"limits: {violations[0]}")

        tips = nodes[:, -1]
        cert.tip_path_length_m = float(np.linalg.norm(np.diff(tips, axis=0), axis=1).sum())
        if goal is not None:
            tip = tips[-1] if broad is None else robot.nodes(qs[-1])[-1]  # Pinocchio's
            cert.tip_error_m = float(np.linalg.norm(tip - np.asarray(goal, dtype=float)))
            tol = goal_tolerance if goal_tolerance is not None else GOAL_TOLERANCE
            if cert.tip_error_m > tol:
                failures.append(
                    f"goal missed: tip is {cert.tip_error_m * 1000:.2f} mm from the goal "
                    f"(tolerance {tol * 1000:.2f} mm)"
                )
        if nodes_poly is not None and len(qs):
            poly = np.asarray(nodes_poly, dtype=float)
            if broad is not None and len(poly) >= 2:
                cert.deviation_m = _max_deviation(nodes, poly)
            else:
                s = np.linspace(0.0, 1.0, 9)[:, None]
                pts = (nodes[:, :-1, None, :] * (1 - s) + nodes[:, 1:, None, :] * s).reshape(-1, 3)
                cert.deviation_m = float(_point_polyline_distance(pts, poly).max())
        if len(qs) > 1:
            cert.step_m = float(np.abs(np.diff(at)).max())
            cert.max_point_motion_m = float(np.linalg.norm(np.diff(nodes, axis=0), axis=2).max())

        cert.failures = failures
        cert.passed = not failures
        if any(f.startswith("collision") for f in failures):
            cert.status = Status.COLLISION
        elif failures:
            cert.status = Status.INFEASIBLE
        cert.time_s = time.perf_counter() - t0
        return cert


class _Obstacles:
    """A plain list of obstacles where a scene is expected (``.obstacles``)."""

    def __init__(self, obstacles):
        self.obstacles = obstacles


def scene_after(problem, travel: float) -> list:
    """The obstacles valid once the base has travelled ``travel`` [m]: the problem's scene
    with its events (``problem.events``: ``at_travel``, ``action``, ``name``,
    ``obstacle``) up to then applied - read from their plain fields, in order."""
    obstacles = {str(o.name): o for o in problem.scene.obstacles}
    for e in getattr(problem, "events", ()):
        if float(e.at_travel) > travel:
            break
        if e.action == "remove":
            obstacles.pop(str(e.name), None)
        else:
            obstacles[str(e.name)] = e.obstacle
    return list(obstacles.values())


def certify_trajectory(
    problem, d, qs, nodes_poly=None, margin: float = 0.0, *, broad_phase: bool = True
) -> Certificate:
    """Certify a traverse given as sampled ``q(d_B)``; see :meth:`Certifier.check`
    (``broad_phase``: see :class:`Certifier`).

    With scene events (``problem.events``), each stretch of the motion is checked against
    the scene valid then: the samples from one event's travel to the next against the
    scene after it, the sample before an event against both scenes (the move between the
    two samples around an event is checked on either side of it). The certificate is the
    whole motion's (limits, goal, deviation) with the smallest clearance of any stretch.
    """
    task = problem.task
    cert = Certifier(problem, margin, broad_phase=broad_phase).check(
        qs, at=d, nodes_poly=nodes_poly, goal=task.goal, goal_tolerance=task.goal_tolerance
    )
    events = sorted({float(e.at_travel) for e in getattr(problem, "events", ())})
    if not events or d is None or not len(qs):
        return cert
    d = np.asarray(d, dtype=float)
    qs = np.asarray(qs, dtype=float)
    bounds = [-math.inf, *events, math.inf]
    stretches = []  # (certificate, scene after) of each stretch with samples
    for k in range(len(bounds) - 1):
        idx = np.flatnonzero((d >= bounds[k]) & (d < bounds[k + 1]))
        if not len(idx):
            continue
        lo = max(int(idx[0]) - 1, 0)  # the sample before: its move into the stretch
        part = np.arange(lo, int(idx[-1]) + 1)
        scene = scene_after(problem, bounds[k]) if k else list(problem.scene.obstacles)
        c = Certifier(problem, margin, broad_phase=broad_phase, obstacles=scene).check(
            qs[part], at=d[part]
        )
        stretches.append((c, bounds[k]))
    worst, after = min(stretches, key=lambda e: e[0].min_clearance_m)
    for f in ("min_clearance_m", "clearance_link", "clearance_obstacle", "clearance_at",
              "clearance_points"):  # fmt: skip
        setattr(cert, f, getattr(worst, f))
    if math.isfinite(after):
        cert.extra["clearance_scene_after_m"] = after
    # any stretch that collides has a clearance below the margin, so the worst one does
    cert.failures = [f for f in worst.failures if f.startswith("collision")] + [
        f for f in cert.failures if not f.startswith("collision")
    ]
    cert.passed = not cert.failures
    if any(f.startswith("collision") for f in cert.failures):
        cert.status = Status.COLLISION
    elif cert.failures:
        cert.status = Status.INFEASIBLE
    else:
        cert.status = Status.SUCCESS
    return cert


def certify_scan(
    problem, qs, *, max_step: float = 0.01, margin: float = 0.0, broad_phase: bool = True
) -> Certificate:
    """Certify a scan: every configuration and the straight joint-space moves between them.

    Parameters
    ----------
    problem : Problem
        A ``kind = "scan"`` problem (its scan path gives the targets and camera axes).
    qs : (M, nq) array_like
        One configuration per scan point [rad] (NaN rows: points the method failed).
    max_step : float
        Largest joint change between replayed samples [rad]. Default 0.01.
    margin : float
        Required clearance [m].
    broad_phase : bool
        Prune pairs by bounding volumes (default; the same certificate); see
        :class:`Certifier`.

    Returns
    -------
    Certificate
        Clearance, bends and limits over the dense replay (``clearance_at`` is the
        fractional scan-point index), plus in ``extra``: per-point tip position error
        [m] and camera-axis error [deg] (Pinocchio FK), their max and median.
    """
    task = problem.task
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    robot = problem.robot
    targets = np.asarray(task.path.positions, dtype=float)
    axes = np.asarray(task.path.axes, dtype=float)
    if len(qs) != len(targets):
        raise BadInputError(f"{len(qs)} configurations for {len(targets)} scan points", field="qs")
    ok = np.all(np.isfinite(qs), axis=1)
    # dense replay: from the initial configuration through every solved point
    chain = [np.asarray(task.initial, dtype=float)]
    at = [-1.0]
    dense, dense_at = [chain[0]], [-1.0]
    for k in np.flatnonzero(ok):
        a, b = chain[-1], qs[k]
        n = max(1, int(math.ceil(float(np.abs(b - a).max()) / max_step)))
        s = np.arange(1, n + 1) / n
        dense.extend(a + si * (b - a) for si in s)
        dense_at.extend(at[-1] + si * (k - at[-1]) for si in s)
        chain.append(b)
        at.append(float(k))
    cert = Certifier(problem, margin, broad_phase=broad_phase).check(
        np.array(dense), at=np.array(dense_at)
    )
    # the task at every scan point, from Pinocchio
    e_pos = np.full(len(qs), np.nan)
    e_ax = np.full(len(qs), np.nan)
    for k in np.flatnonzero(ok):
        nodes = robot.nodes(qs[k])
        e_pos[k] = float(np.linalg.norm(nodes[-1] - targets[k]))
        d = nodes[-1] - nodes[-2]
        cosang = float(d @ axes[k]) / (np.linalg.norm(d) * np.linalg.norm(axes[k]))
        e_ax[k] = math.degrees(math.acos(max(-1.0, min(1.0, cosang))))
    failures = list(cert.failures)
    missed = np.flatnonzero(~ok)
    if len(missed):
        failures.append(f"{len(missed)} scan point(s) not solved (first: point {missed[0]})")
    tol_p, tol_a = task.position_tolerance, task.axis_tolerance_deg
    bad_p = np.flatnonzero(ok & (e_pos > tol_p))
    if len(bad_p):
        failures.append(
            f"tip error {e_pos[bad_p[0]] * 1000:.3f} mm > {tol_p * 1000:.3f} mm at point {bad_p[0]}"
        )
    if task.orientation:
        bad_a = np.flatnonzero(ok & (e_ax > tol_a))
        if len(bad_a):
            failures.append(
                f"camera axis off by {e_ax[bad_a[0]]:.2f} deg > {tol_a:.2f} deg at point {bad_a[0]}"
            )
    # regional limits of eq. (16), from the task's plain fields: lambda theta_hat
    region = np.arange(robot.n_joints) < int(task.confined_joints)
    lam = np.where(region, float(task.lambda_confined), float(task.lambda_work))
    limits = lam * np.asarray(robot.max_bend, dtype=float)
    worst = 0.0
    for k in np.flatnonzero(ok):
        over = robot.bend_angles(qs[k]) - limits
        worst = max(worst, float(over.max()))
    if worst > 1e-6:
        failures.append(f"regional bend limit exceeded by {math.degrees(worst):.3f} deg")
    cert.failures = failures
    cert.passed = not failures
    if cert.status == Status.SUCCESS and failures:
        cert.status = Status.INFEASIBLE
    fin_p, fin_a = e_pos[ok], e_ax[ok]
    cert.extra = {
        "position_error_m": e_pos.tolist(),
        "axis_error_deg": e_ax.tolist(),
        "position_error_max_m": float(fin_p.max()) if len(fin_p) else math.nan,
        "position_error_median_m": float(np.median(fin_p)) if len(fin_p) else math.nan,
        "axis_error_max_deg": float(fin_a.max()) if len(fin_a) else math.nan,
        "axis_error_median_deg": float(np.median(fin_a)) if len(fin_a) else math.nan,
        "unsolved_points": missed.tolist(),
    }
    return cert


def certify_reach(problem, qs, *, max_step: float = 0.01, broad_phase: bool = True) -> Certificate:
    """Certify the configurations of a reach task, one per target, at the task's margin.

    Every solved configuration is checked on its own (clearance >= ``task.margin``,
    bend and joint limits, tip error <= ``task.tolerance``, axis error <=
    ``task.axis_tolerance_deg`` when the targets have axes), and with ``task.sequence``
    the straight joint-space move into it from the previous solved configuration,
    replayed every ``max_step`` [rad]. The move from the start is not checked: the
    start may be in collision, and a reach result is a set of configurations, not a
    motion from the start.

    Parameters
    ----------
    problem : Problem
        A ``kind = "reach"`` problem (its plain fields: ``targets``, ``axes``,
        ``tolerance``, ``axis_tolerance_deg``, ``margin``, ``sequence``).
    qs : (n, nq) array_like
        One configuration per target [rad] (NaN rows: targets not solved).
    max_step : float
        Largest joint change between replayed samples of a move [rad]. Default 0.01.
    broad_phase : bool
        See :class:`Certifier`.

    Returns
    -------
    Certificate
        The smallest clearance over every configuration (and move) with its pair;
        ``clearance_at`` is the target index (``k - 0.5`` for the move into target
        ``k``). ``extra`` holds per-target lists: ``passed`` (bool), ``failure`` (why
        not, ``""`` when passed or not solved), ``position_error_m``,
        ``axis_error_deg``, ``clearance_m``, ``clearance_link``, ``clearance_obstacle``,
        ``move_clearance_m`` (sequence: the move into the target), and
        ``unsolved_targets``.
    """
    t0 = time.perf_counter()
    task = problem.task
    robot = problem.robot
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    targets = np.asarray(task.targets, dtype=float)
    axes = None if task.axes is None else np.asarray(task.axes, dtype=float)
    n = len(targets)
    if len(qs) != n:
        raise BadInputError(f"{len(qs)} configurations for {n} targets", field="qs")
    margin = float(task.margin)
    certifier = Certifier(problem, margin, broad_phase=broad_phase)
    ok = np.all(np.isfinite(qs), axis=1)
    extra = {
        "passed": [False] * n,
        "failure": [""] * n,
        "position_error_m": [math.nan] * n,
        "axis_error_deg": [math.nan] * n,
        "clearance_m": [math.nan] * n,
        "clearance_link": [""] * n,
        "clearance_obstacle": [""] * n,
        "move_clearance_m": [math.nan] * n,
    }
    total = Certificate(passed=True, bend_limit_deg=float(np.degrees(robot.max_bend.min())))
    worst = (math.inf, None, math.nan)  # (clearance, certificate, at)
    previous = None
    for k in np.flatnonzero(ok):
        cert = certifier.check(qs[k][None])
        total.samples += cert.samples
        total.max_bend_deg = max(total.max_bend_deg, cert.max_bend_deg)
        total.limit_violations += [f"{v} (target {k})" for v in cert.limit_violations]
        nodes = robot.nodes(qs[k])
        e_p = float(np.linalg.norm(nodes[-1] - targets[k]))
        extra["position_error_m"][k] = e_p
        extra["clearance_m"][k] = cert.min_clearance_m
        extra["clearance_link"][k] = cert.clearance_link
        extra["clearance_obstacle"][k] = cert.clearance_obstacle
        if cert.min_clearance_m < worst[0]:
            worst = (cert.min_clearance_m, cert, float(k))
        why = []
        if cert.min_clearance_m < margin:
            why.append(
                f"clearance {cert.min_clearance_m * 1000:.2f} mm < margin {margin * 1000:.2f} mm "
                f"({cert.clearance_link} vs '{cert.clearance_obstacle}')"
            )
        if cert.limit_violations:
            why.append(f"limits: {cert.limit_violations[0]}")
        if not e_p <= task.tolerance:
            why.append(f"tip error {e_p * 1000:.3f} mm > {task.tolerance * 1000:.3f} mm")
        if axes is not None:
            d = nodes[-1] - nodes[-2]
            cosang = float(d @ axes[k]) / (np.linalg.norm(d) * np.linalg.norm(axes[k]))
            e_a = math.degrees(math.acos(max(-1.0, min(1.0, cosang))))
            extra["axis_error_deg"][k] = e_a
            if not e_a <= task.axis_tolerance_deg:
                why.append(f"axis off by {e_a:.2f} deg > {task.axis_tolerance_deg:.2f} deg")
        if task.sequence and previous is not None:
            a, b = qs[previous], qs[k]
            steps = max(1, int(math.ceil(float(np.abs(b - a).max()) / max_step)))
            s = np.arange(1, steps) / steps
            if len(s):
                move = certifier.check(a + s[:, None] * (b - a))
                total.samples += move.samples
                extra["move_clearance_m"][k] = move.min_clearance_m
                total.max_bend_deg = max(total.max_bend_deg, move.max_bend_deg)
                if move.min_clearance_m < worst[0]:
                    worst = (move.min_clearance_m, move, k - 0.5)
                if move.min_clearance_m < margin:
                    why.append(
                        f"the move from target {previous}: clearance "
                        f"{move.min_clearance_m * 1000:.2f} mm < margin {margin * 1000:.2f} mm "
                        f"({move.clearance_link} vs '{move.clearance_obstacle}')"
                    )
                if move.limit_violations:
                    why.append(f"the move from target {previous}: {move.limit_violations[0]}")
        extra["failure"][k] = "; ".join(why)
        extra["passed"][k] = not why
        previous = k
    if worst[1] is not None:
        c = worst[1]
        total.min_clearance_m = worst[0]
        total.clearance_link, total.clearance_obstacle = c.clearance_link, c.clearance_obstacle
        total.clearance_points = c.clearance_points
        total.clearance_at = worst[2]
    failures = []
    bad = [k for k in range(n) if ok[k] and not extra["passed"][k]]
    if bad:
        failures.append(f"{len(bad)} target(s) refused (first: target {bad[0]}: "
                        f"{extra['failure'][bad[0]]})")  # fmt: skip
    missed = np.flatnonzero(~ok)
    if len(missed):
        failures.append(f"{len(missed)} target(s) not solved (first: target {missed[0]})")
    extra["unsolved_targets"] = missed.tolist()
    fin = [e for e in extra["position_error_m"] if math.isfinite(e)]
    extra["position_error_max_m"] = max(fin) if fin else math.nan
    total.failures = failures
    total.passed = not failures
    if any("clearance" in extra["failure"][k] for k in bad):
        total.status = Status.COLLISION
    elif failures:
        total.status = Status.INFEASIBLE
    total.extra = extra
    total.time_s = time.perf_counter() - t0
    return total
