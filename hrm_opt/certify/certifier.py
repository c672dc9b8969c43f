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
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from hrm_opt.certify.scene import cert_obstacles
from hrm_opt.constants import GOAL_TOLERANCE
from hrm_opt.exceptions import BadInputError
from hrm_opt.result import Status

__all__ = ["Certificate", "Certifier", "certify_trajectory", "certify_scan"]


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


class Certifier:
    """Checks motions of a problem's robot against its obstacles (build once, reuse).

    Parameters
    ----------
    problem : Problem
    margin : float
        Required clearance [m] (default 0: touching is not allowed, any gap is).
    """

    def __init__(self, problem, margin: float = 0.0):
        self.problem = problem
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
        self.obstacles = cert_obstacles(problem.scene)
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
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        results = self.geom_data.distanceResults
        d = np.fromiter((r.min_distance for r in results), float, len(results))
        k = int(np.argmin(d))
        dist = float(d[k])
        if dist <= 1e-9:
            # meshes (BVH) report 0 on contact: confirm with a collision query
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

        best = (math.inf, -1, None, None, float("nan"))
        node_list = []
        for q, a in zip(qs, at, strict=True):
            d, k, p1, p2 = self.clearances(q)
            if d < best[0]:
                best = (d, k, p1, p2, float(a))
            node_list.append(robot.nodes(q))
        nodes = np.array(node_list)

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
        bends = np.array([robot.bend_angles(q) for q in qs])
        cert.max_bend_deg = float(np.degrees(bends.max())) if bends.size else 0.0
        cert.bend_limit_deg = float(np.degrees(robot.max_bend.min()))
        violations = []
        for q, a in zip(qs, at, strict=True):
            for v in robot.limit_violations(q, tol=1e-7):
                violations.append(f"{v} at {a:.4f}")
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
            cert.tip_error_m = float(np.linalg.norm(tips[-1] - np.asarray(goal, dtype=float)))
            tol = goal_tolerance if goal_tolerance is not None else GOAL_TOLERANCE
            if cert.tip_error_m > tol:
                failures.append(
                    f"goal missed: tip is {cert.tip_error_m * 1000:.2f} mm from the goal "
                    f"(tolerance {tol * 1000:.2f} mm)"
                )
        if nodes_poly is not None and len(qs):
            poly = np.asarray(nodes_poly, dtype=float)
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


def certify_trajectory(problem, d, qs, nodes_poly=None, margin: float = 0.0) -> Certificate:
    """Certify a traverse given as sampled ``q(d_B)``; see :meth:`Certifier.check`."""
    task = problem.task
    return Certifier(problem, margin).check(
        qs, at=d, nodes_poly=nodes_poly, goal=task.goal, goal_tolerance=task.goal_tolerance
    )


def certify_scan(problem, qs, *, max_step: float = 0.01, margin: float = 0.0) -> Certificate:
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
    cert = Certifier(problem, margin).check(np.array(dense), at=np.array(dense_at))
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
