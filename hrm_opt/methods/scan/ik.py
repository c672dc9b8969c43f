"""Optimisation-based inverse kinematics for scanning with a fixed base: ``nlp`` and ``qp``.

Both solve the same task on the same robot model, one scan point at a time, warm-started
from the previous configuration ``q_prev``:

* tip position ``P_N(q) = p`` (the camera position) and, with ``orientation``, the
  camera axis (the last link's direction ``(P_N - P_{N-1}) / L``) along ``a``;
* regional bend limits of eq. (16): ``cos(q_a) cos(q_b) >= cos(lambda_j theta_hat_j)``
  for every universal joint ``j`` (the bend of a universal joint is
  ``acos(cos q_a cos q_b)``), and the axis limits as bounds;
* clearance of every link from every obstacle ``>= margin`` along the whole link: each
  link is sampled at ``link_samples`` points of its capsule's axis, and each sample keeps
  ``sqrt(c^2 + s^2 / 4)``, ``c`` the link radius plus the margin and ``s`` the sample
  spacing, which keeps ``c`` between the samples too
  (:mod:`hrm_opt.constraints.ik_rows`); analytic obstacles contribute their exact signed
  distances (CasADi; negative inside, so a colliding start is pushed out), meshes a
  half-space through the closest point found by coal at the current iterate, refreshed
  between solves (points farther than ``mesh_reach`` from a mesh get no row). A solve
  succeeds only when these rows hold at its result (:attr:`IkResult.clearance`);
* objective ``(q - q_prev)^T W (q - q_prev)``: the smallest weighted joint change, with
  the confined-region joints ``w_confined`` times heavier.

``nlp`` states this as a CasADi NLP solved by IPOPT (built once per problem and reused
for every scan point). ``qp`` is differential IK in the style of pink: at each step a QP
over ``dq`` through qpsolvers (OSQP by default, any installed backend by name) with the
tip task from the node Jacobians, the bend limits linearised, and the same clearance rows
``g_k`` linearised as velocity dampers ``g_k + J_k dq >= (1 - xi) g_k``, iterated to
tolerance; rows violated at the iterate (a colliding start) become elastic (a slack
priced per metre) so the QP stays feasible and pushes the links out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import coal
import numpy as np

from hrm_opt.constants import CLEARANCE_MARGIN
from hrm_opt.constraints.ik_rows import LinkClearance, PlaneClearance, link_points
from hrm_opt.constraints.numeric import Evaluator
from hrm_opt.methods.scan.seeds import SeedSet, solve_with_restarts
from hrm_opt.ranges import MAX_MARGIN, check_ranges, option
from hrm_opt.result import Status

__all__ = ["IkOptions", "IkResult", "IkBase", "link_points", "CLEARANCE_PAD"]

#: Added to the link radius and margin in the clearance rows [m]: covers the solvers'
#: constraint tolerances (IPOPT 1e-7 m) and coal's in the certifier, so a solve whose
#: rows hold keeps the margin by the independent check.
CLEARANCE_PAD = 1e-5


@dataclass(frozen=True)
class IkOptions:
    """Options shared by the optimisation IKs.

    Attributes
    ----------
    margin : float
        Required clearance between links and obstacles [m]. Default 0.003; range
        [0, 1] m.
    link_samples : int
        Points per link for the clearance rows (ends included). Default 5; range [2, 101].
    mesh_reach : float
        Link points farther than this from a mesh get no row for it [m]. Default 0.15;
        range (0, 10] m.
    w_confined : float
        Weight of confined-region joints in ``||q - q_prev||_W^2`` (work region: 1).
        Default 100; range (0, 1e+06].
    position_tolerance : float
        Tip position tolerance [m]. Default 1e-4; range (0, 0.1] m.
    axis_tolerance : float
        Camera-axis tolerance [rad]. Default 0.01; range (0, 3.14159] rad.
    max_iterations : int
        IPOPT iterations / QP steps per scan point. Default 200; range [1, 100000].
    outer_iterations : int
        Mesh-linearisation refreshes per scan point (``nlp``; one solve without meshes).
        Default 3; range [1, 100].
    qp_solver : str
        qpsolvers backend of ``qp``. Default ``"daqp"`` (2.3 times faster than OSQP on
        the rows-of-posts targets, the same outcomes).
    elastic_qp_solver : str
        qpsolvers backend of ``qp``'s elastic QPs (clearance rows violated at the
        iterate, e.g. a colliding start). Default ``"auto"``: the first installed of
        :data:`hrm_opt.methods.traverse.sqp.AUTO_ELASTIC` (PIQP; OSQP fails on many).
    damper_gain : float
        ``xi`` of the velocity damper (``qp``). Default 0.5; range (0, 1].
    step_limit : float
        Largest joint step per QP iteration [rad]. Default 0.2; range (0, 3.14159] rad.
    tip_step : float
        Tip motion asked of one QP step (``qp``) near obstacles [m]: a step asks for at
        most the larger of this and the smallest clearance row (so without obstacles a
        full Gauss-Newton step), halved after a step that leaves the tip farther from
        the target and doubled back after one that does not. Default 0.02; range
        [0.001, 10] m.
    restarts : int
        After a failed solve, up to this many more, each from one of the seed
        configurations (below) whose tips are nearest the target (the joint change still
        measured from the given start). Default 16; range [0, 100].
    seed_first : bool
        Start from the collision-free seed whose tip is nearest the target, then (if it
        fails) from the given start, then the other seeds (default False: the given
        start first). A warm start that skips pushing a colliding start out of the
        obstacles; the joint change is still measured from the given start.
    point_time_limit : float
        Wall time of one point (target) with its restarts [s]: no restart starts after
        it, the QP steps and IPOPT stop at it, and the point fails with the limit named
        in its message. Default 10; range (0, 3600] s.
    seed_samples : int
        Random configurations (uniform in the joint limits, fixed seed) drawn once per
        solver, the first time a restart is needed; those the analytic obstacles'
        clearance rows accept are the seeds. Default 20000; range [1, 1000000].
    """

    margin: float = option(CLEARANCE_MARGIN, ge=0.0, le=MAX_MARGIN, unit="m")
    link_samples: int = option(5, ge=2, le=101)
    mesh_reach: float = option(0.15, gt=0.0, le=10.0, unit="m")
    w_confined: float = option(100.0, gt=0.0, le=1e6)
    position_tolerance: float = option(1e-4, gt=0.0, le=0.1, unit="m")
    axis_tolerance: float = option(0.01, gt=0.0, le=math.pi, unit="rad")
    max_iterations: int = option(200, ge=1, le=100000)
    outer_iterations: int = option(3, ge=1, le=100)
    qp_solver: str = option("daqp")
    elastic_qp_solver: str = option("auto")
    damper_gain: float = option(0.5, gt=0.0, le=1.0)
    step_limit: float = option(0.2, gt=0.0, le=math.pi, unit="rad")
    tip_step: float = option(0.02, ge=1e-3, le=10.0, unit="m")
    restarts: int = option(16, ge=0, le=100)
    seed_first: bool = option(False)
    point_time_limit: float = option(10.0, gt=0.0, le=3600.0, unit="s")
    seed_samples: int = option(20000, ge=1, le=1000000)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class IkResult:
    """Outcome of one IK solve.

    Attributes
    ----------
    q : (nq,) array
        The configuration [rad] (the last iterate when not converged).
    status : Status
        ``SUCCESS`` when the tip (and the camera axis) are within tolerance and the
        clearance rows hold, else ``FAILED``.
    position_error : float
        Tip error [m].
    axis_error : float
        Camera-axis error [rad] (0 without orientation).
    iterations : int
    time_s : float
    message : str
    clearance : float
        The smallest clearance row at ``q`` [m] (:mod:`hrm_opt.constraints.ik_rows`):
        ``>= 0`` keeps the margin along every link; ``inf`` without obstacles.
    """

    q: np.ndarray
    status: Status
    position_error: float
    axis_error: float
    iterations: int
    time_s: float
    message: str = ""
    clearance: float = math.inf

    @property
    def success(self) -> bool:
        """Within tolerance (see :attr:`status`)."""
        return self.status == Status.SUCCESS


class IkBase:
    """What the optimisation IKs share: the task, the weights, the link sample points."""

    def __init__(self, problem, options: IkOptions, *, limits=None, orientation=None,
                 confined_joints=None):  # fmt: skip
        self.problem = problem
        self.options = options
        robot = problem.robot
        self.robot = robot
        self.L = robot.link_length
        self.r = robot.link_radius
        task = problem.task
        self.limits = np.asarray(task.bend_limits(robot) if limits is None else limits, float)
        self.orientation = bool(task.orientation if orientation is None else orientation)
        n_conf = task.confined_joints if confined_joints is None else int(confined_joints)
        w = np.where(np.arange(robot.n_joints) < n_conf, options.w_confined, 1.0)
        self.weights = np.zeros(robot.nq)
        for uj in robot.joints:
            self.weights[list(uj.q_index)] = w[uj.index]
        self.pairs = [tuple(uj.q_index) for uj in robot.joints]
        self.lb = np.asarray(robot.lower_limits, dtype=float)
        self.ub = np.asarray(robot.upper_limits, dtype=float)
        self.meshes = [i for i, o in enumerate(problem.scene.obstacles) if not o.analytic]
        self.analytic = [i for i, o in enumerate(problem.scene.obstacles) if o.analytic]
        q = ca.SX.sym("q", robot.nq)
        nodes = robot.casadi.nodes_fn(q)
        self._q, self._nodes = q, nodes
        pts = link_points(nodes, options.link_samples)
        self._pts = pts
        self.n_pts = pts.shape[0]
        self.points_fn = ca.Function("points", [q], [pts])
        # the clearance rows (>= 0), one definition for both methods and the result check
        n_nodes, k = nodes.shape[0], self.n_pts
        m = len(self.meshes)
        C, N, A = (ca.SX.sym(a, n * m * k) for a, n in (("c", 3), ("n", 3), ("act", 1)))
        clear = self.r + options.margin + CLEARANCE_PAD
        lengths = robot.link_lengths
        rows = []
        for j in self.analytic:
            o = problem.scene.obstacles[j]
            row = LinkClearance(o, n_nodes, options.link_samples, clear, link_lengths=lengths)
            rows.append(row.function(nodes))
        plane = PlaneClearance(n_nodes, options.link_samples, clear, link_lengths=lengths)
        for i in range(m):
            xyz = slice(3 * i * k, 3 * (i + 1) * k)
            rows.append(plane.function(nodes, C[xyz], N[xyz], A[i * k : (i + 1) * k]))
        g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        self._clear_params = (C, N, A)
        self._clear_rows = g
        self.n_clear = int(g.shape[0])
        self._clear_value = None
        self._clear_jacobian = None
        #: collision-free restart seeds (:class:`~hrm_opt.methods.scan.seeds.SeedSet`),
        #: drawn at the first failure: ``seed_samples`` chains keeping the rows' clearance
        #: from the analytic obstacles, the base where the bounds hold it
        self.seed_set = SeedSet(
            robot, [problem.scene.obstacles[i] for i in self.analytic],
            self.r + options.margin + CLEARANCE_PAD, self.limits, self.lb, self.ub,
            samples=options.seed_samples, link_samples=options.link_samples,
        )  # fmt: skip

    def solve(self, target, axis, q_prev) -> IkResult:
        """Reach ``target`` [m] (and the unit camera ``axis``) from ``q_prev`` [rad] with
        the least weighted joint change; after a failure up to ``restarts`` more solves
        from the seeds nearest the target (:attr:`seed_set`,
        :func:`~hrm_opt.methods.scan.seeds.solve_with_restarts`), the joint change still
        measured from ``q_prev``."""
        return solve_with_restarts(
            self.solve_once, self.seed_set, self.options.restarts, target, axis, q_prev,
            time_limit=self.options.point_time_limit, seed_first=self.options.seed_first,
        )  # fmt: skip

    @property
    def seeds_time_s(self) -> float:
        """Time spent drawing the restart seeds [s] (once per solver; build time, not a
        solve's)."""
        return self.seed_set.time_s

    def solve_once(self, target, axis, q_prev, q_start=None) -> IkResult:  # pragma: no cover
        """One solve from ``q_start`` (default ``q_prev``); see the methods."""
        raise NotImplementedError

    def clearance_rows(self, q, planes=None) -> np.ndarray:
        """The clearance rows ``(n_clear,)`` [m] at ``q`` (``>= 0``: the margin is kept),
        mesh planes from :meth:`mesh_planes` at ``q`` unless given."""
        if self.n_clear == 0:
            return np.zeros(0)
        if self._clear_value is None:
            fn = ca.Function("clearance", [self._q, *self._clear_params], [self._clear_rows])
            self._clear_value = Evaluator(fn)
        c, n, act = self.mesh_planes(q) if planes is None else planes
        return self._clear_value(q, c.ravel(), n.ravel(), act.ravel())[0]

    def clearance_jacobian(self, q, planes) -> tuple[np.ndarray, np.ndarray]:
        """The clearance rows ``(n_clear,)`` [m] and their Jacobian ``(n_clear, nq)`` [m/rad]."""
        if self._clear_jacobian is None:
            g = self._clear_rows
            jac = ca.densify(ca.jacobian(g, self._q))
            fn = ca.Function("clearance_jac", [self._q, *self._clear_params], [g, jac])
            self._clear_jacobian = Evaluator(fn)
        c, n, act = planes
        value, jac = self._clear_jacobian(q, c.ravel(), n.ravel(), act.ravel())
        return value, jac.reshape(self.n_clear, self.robot.nq)

    def errors(self, q, target, axis) -> tuple[float, float]:
        nodes = self.robot.nodes(q)
        e_p = float(np.linalg.norm(nodes[-1] - target))
        if not self.orientation:
            return e_p, 0.0
        d = nodes[-1] - nodes[-2]
        d /= np.linalg.norm(d)
        return e_p, float(math.acos(max(-1.0, min(1.0, float(d @ axis)))))

    def result(self, q, target, axis, iterations: int, t0: float, message: str) -> IkResult:
        """The outcome at ``q``: ``SUCCESS`` when the tip (and the camera axis) are within
        tolerance and the clearance rows hold (mesh planes refreshed at ``q``); ``t0`` is
        the solve's start (``time.perf_counter``)."""
        e_p, e_a = self.errors(q, target, axis)
        ok = e_p <= self.options.position_tolerance and (
            not self.orientation or e_a <= self.options.axis_tolerance
        )
        rows = self.clearance_rows(q) if np.all(np.isfinite(q)) else np.array([-math.inf])
        clearance = float(rows.min()) if len(rows) else math.inf
        if ok and clearance < -0.5 * CLEARANCE_PAD:
            ok = False
            message += f"; clearance rows short by {-clearance * 1e3:.3g} mm"
        st = Status.SUCCESS if ok else Status.FAILED
        dt = time.perf_counter() - t0
        return IkResult(q, st, e_p, e_a, int(iterations), dt, message, clearance)

    def mesh_planes(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points ``c``, normals ``n`` and activity of every (point, mesh) pair."""
        pts = np.asarray(self.points_fn(q))
        m = len(self.meshes)
        c = np.zeros((m, self.n_pts, 3))
        n = np.zeros((m, self.n_pts, 3))
        act = np.zeros((m, self.n_pts))
        sphere = coal.Sphere(1e-6)
        req = coal.DistanceRequest()
        for k, j in enumerate(self.meshes):
            o = self.problem.scene.obstacles[j]
            for i, p in enumerate(pts):
                res = coal.DistanceResult()
                d = coal.distance(
                    sphere, coal.Transform3s(np.eye(3), p), o.coal_geometry, o.transform, req, res
                )
                if d > self.options.mesh_reach:
                    continue
                cp = np.array(res.getNearestPoint2())
                v = p - cp
                nv = np.linalg.norm(v)
                if nv < 1e-9:
                    continue
                c[k, i], n[k, i], act[k, i] = cp, v / nv, 1.0
        return c, n, act
