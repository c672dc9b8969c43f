"""Peer libraries run on our problems, for ``hrm-opt bench --peer drake|pink``.

Neither peer is a dependency: both come with the ``bench`` extra
(``pip install 'hrm-opt[bench]'``) and are imported only inside these functions, so
:func:`peer_status` tells a caller whether one is installed before it asks for figures.

``drake``
    Drake's ``InverseKinematics`` on a reach problem: the problem's URDF in a
    ``MultibodyPlant`` welded at the problem's base pose, every obstacle registered as
    collision geometry of the world (robot-robot pairs filtered out, as our certifier
    checks robot against obstacles only), a position constraint on the ``tip`` frame
    (a box of half-width ``tolerance / sqrt(3)``, so any point in it is within the
    tolerance), ``AddMinimumDistanceLowerBoundConstraint`` at the margin and the bend
    cone of every universal joint as ``AddAngleBetweenVectorsConstraint`` between
    consecutive link axes (the URDF only carries the per-axis limits). One program is
    built per problem and reused: per target its position bounds and initial guess
    (the task's start, the straight arm by default) change. Every answer is checked by
    our independent certifier at the margin (clearance, joint and bend limits, tip).
``pink``
    pink's differential IK (``FrameTask`` on the tip, position only, DAQP) on the
    Table III targets without obstacles: full steps (``dt = 1 s``, gain 1) from the
    straight arm until the tip is within the tolerance, counted in QP steps.
"""

from __future__ import annotations

import importlib.util
import math
import time

import numpy as np

__all__ = ["PEERS", "INSTALL_HINT", "peer_status", "DrakeReach", "drake_reach", "pink_table_iii"]

PEERS = ("drake", "pink")

INSTALL_HINT = "not installed (pip install 'hrm-opt[bench]')"

_MODULES = {"drake": "pydrake", "pink": "pink"}

#: Drake's minimum-distance bound beyond the margin [m]: IPOPT ends on the bound to its
#: constraint tolerance and our certifier is conservative by coal's tolerance, so an
#: answer exactly on the margin would be refused for 1e-8 m.
DRAKE_MARGIN_SLACK = 1e-4


def peer_status(name: str) -> str:
    """``"installed <version>"`` or :data:`INSTALL_HINT`, without importing the peer."""
    mod = _MODULES[name]
    if importlib.util.find_spec(mod) is None:
        return INSTALL_HINT
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"installed {version('drake' if name == 'drake' else 'pin-pink')}"
    except PackageNotFoundError:
        return "installed"


class DrakeReach:
    """Drake's ``InverseKinematics`` for one reach problem (built once, one solve per target).

    Parameters
    ----------
    problem : Problem
        A reach problem (``task.kind == "reach"``) with cylinder, sphere, box or capsule
        obstacles.
    solver : str
        ``"ipopt"`` (default) or ``"snopt"``.
    margin_slack : float
        Added to the task's margin for Drake's bound [m] (see :data:`DRAKE_MARGIN_SLACK`).
    bend_cones : bool
        Constrain every universal joint's bend to its cone (default). False: the URDF's
        per-axis limits only, as a user who loads the URDF gets (the certifier then
        refuses the answers that leave a cone).

    Attributes
    ----------
    build_s : float
        Time to build the plant, the scene and the program [s].
    """

    def __init__(
        self,
        problem,
        solver: str = "ipopt",
        margin_slack: float = DRAKE_MARGIN_SLACK,
        bend_cones: bool = True,
    ):
        from pydrake.geometry import Box, Capsule, CollisionFilterDeclaration, Cylinder, Sphere
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
        from pydrake.solvers import IpoptSolver, SnoptSolver
        from pydrake.systems.framework import DiagramBuilder

        t0 = time.perf_counter()
        self.problem = problem
        robot = problem.robot
        if robot.has_platform:
            raise ValueError("DrakeReach: a fixed-base model is needed (e.g. hrm16)")
        task = problem.task
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        (model,) = Parser(plant).AddModels(robot.source)
        base = robot.base_placement(robot.neutral())
        root = plant.get_body(plant.GetBodyIndices(model)[0]).body_frame()
        plant.WeldFrames(
            plant.world_frame(),
            root,
            RigidTransform(RotationMatrix(np.asarray(base.rotation)), np.asarray(base.translation)),
        )
        friction = CoulombFriction(0.9, 0.8)
        for o in problem.scene.obstacles:
            kind = type(o).__name__.lower()
            if kind == "cylinder":
                shape = Cylinder(o.radius, o.length)
            elif kind == "capsule":
                shape = Capsule(o.radius, o.length)
            elif kind == "sphere":
                shape = Sphere(o.radius)
            elif kind == "box":
                shape = Box(*np.asarray(o.size, dtype=float))
            else:
                raise ValueError(f"DrakeReach: obstacle {o.name!r} of kind {kind} not supported")
            pose = RigidTransform(RotationMatrix(np.asarray(o.rotation)), np.asarray(o.position))
            plant.RegisterCollisionGeometry(plant.world_body(), pose, shape, o.name, friction)
        plant.Finalize()
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model)]
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(bodies))
        )
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self.plant = plant
        self._plant_context = plant.GetMyContextFromRoot(self._context)
        # hrm_opt's q order -> Drake's: by joint name
        self.drake_index = np.array(
            [plant.GetJointByName(name).position_start() for name in robot.joint_names]
        )
        if sorted(self.drake_index) != list(range(plant.num_positions())):
            raise ValueError("DrakeReach: the joint names do not map one to one")
        ik = InverseKinematics(plant, self._plant_context)
        self._tip = plant.GetFrameByName(robot.model.frames[robot.tip_frame_id].name)
        self.tolerance = float(task.tolerance)
        self.margin = float(task.margin)
        self._half = self.tolerance / math.sqrt(3.0) * (1 - 1e-6)
        self._position = ik.AddPositionConstraint(
            self._tip, np.zeros(3), plant.world_frame(), -np.ones(3), np.ones(3)
        )
        ik.AddMinimumDistanceLowerBoundConstraint(self.margin + margin_slack, 0.01)
        # the bend cone: the angle between consecutive link axes (x of the link frames)
        ex = np.array([1.0, 0.0, 0.0])
        prev = root
        for uj in robot.joints if bend_cones else ():
            child = plant.GetJointByName(uj.names[1])
            frame = child.child_body().body_frame()
            ik.AddAngleBetweenVectorsConstraint(prev, ex, frame, ex, 0.0, float(uj.max_bend))
            prev = frame
        self._ik = ik
        self._solver = IpoptSolver() if solver == "ipopt" else SnoptSolver()
        self.solver_name = solver
        self.build_s = time.perf_counter() - t0

    def to_hrm(self, q_drake) -> np.ndarray:
        """hrm_opt's ``(nq,)`` configuration from Drake's positions."""
        return np.asarray(q_drake, dtype=float)[self.drake_index]

    def to_drake(self, q) -> np.ndarray:
        out = np.empty(len(self.drake_index))
        out[self.drake_index] = np.asarray(q, dtype=float)
        return out

    def tip(self, q) -> np.ndarray:
        """Drake's tip position [m] at hrm_opt's configuration ``q`` (to compare the FK)."""
        self.plant.SetPositions(self._plant_context, self.to_drake(q))
        pose = self.plant.CalcRelativeTransform(
            self._plant_context, self.plant.world_frame(), self._tip
        )
        return np.asarray(pose.translation())

    def solve(self, target, start) -> tuple[np.ndarray, bool, float]:
        """One target from ``start`` (hrm_opt's order).

        Returns
        -------
        q : (nq,) array
            hrm_opt's order [rad].
        drake_success : bool
            The solver's own verdict.
        time_s : float
            ``Solve`` wall time [s].
        """
        t = np.asarray(target, dtype=float)
        self._position.evaluator().set_bounds(t - self._half, t + self._half)
        prog = self._ik.prog()
        prog.SetInitialGuess(self._ik.q(), self.to_drake(start))
        t0 = time.perf_counter()
        result = self._solver.Solve(prog)
        dt = time.perf_counter() - t0
        return self.to_hrm(result.GetSolution(self._ik.q())), bool(result.is_success()), dt


def drake_reach(problem, solver: str = "ipopt", certifier=None, bend_cones: bool = True) -> dict:
    """Drake on every target of a reach problem, certified by hrm_opt's certifier.

    Returns
    -------
    dict
        ``success`` (per target: certified at the margin, limits and tip tolerance),
        ``drake_success`` (the solver's verdict), ``clearance_m``, ``time_s`` (per
        target), ``q`` ``(T, nq)``, ``fk_mismatch_m`` (largest tip difference between
        Drake's and Pinocchio's FK over the answers), ``build_s``, ``solver``.
    """
    from hrm_opt.certify import Certifier

    peer = DrakeReach(problem, solver, bend_cones=bend_cones)
    task = problem.task
    cert = certifier or Certifier(problem, margin=task.margin)
    out = {k: [] for k in ("success", "drake_success", "clearance_m", "time_s", "q")}
    fk = 0.0
    for target in task.targets:
        q, ok, dt = peer.solve(target, task.start)
        c = cert.check(q[None], goal=target, goal_tolerance=task.tolerance)
        fk = max(fk, float(np.abs(peer.tip(q) - problem.robot.nodes(q)[-1]).max()))
        for key, v in zip(out, (c.passed, ok, c.min_clearance_m, dt, q), strict=True):
            out[key].append(v)
    out = {k: np.array(v) for k, v in out.items()}
    out.update(fk_mismatch_m=fk, build_s=peer.build_s, solver=solver)
    return out


def pink_table_iii(
    n_targets: int = 200,
    tolerances=(1e-3, 1e-6),
    limit_deg: float = 60.0,
    seed: int = 0,
    max_steps: int = 300,
) -> list[dict]:
    """pink (DAQP) on the Table III targets of :func:`hrm_opt.methods.scan.table_iii.table_iii`.

    The same targets (the first limit's, seeded as Table III), position only, no
    obstacles, from the straight ``hrm16``; per step ``solve_ik`` with the model's joint
    position limits and ``dt = 1 s`` (full Gauss-Newton steps), until the tip is within
    the tolerance or ``max_steps``.

    Returns
    -------
    list of dict
        One row per tolerance: ``tolerance_m``, ``limit_deg``, ``success_rate`` (within
        the tolerance in ``max_steps``), ``bend_ok_rate`` (of those, every bend within
        the cone: pink only knows the per-axis limits), ``iterations_median`` and
        ``iterations_p95`` (QP steps), ``time_median_ms``, ``time_p95_ms`` (per solve).
    """
    import pink
    from pink.tasks import FrameTask

    from hrm_opt.methods.scan.serpentine import sample_configurations
    from hrm_opt.problem.shipped import shipped_urdf_path
    from hrm_opt.robot.model import HRM

    robot = HRM.from_urdf(shipped_urdf_path("hrm16"))
    model = robot.model.copy()
    lim = math.radians(limit_deg)
    model.lowerPositionLimit[:] = np.maximum(model.lowerPositionLimit, -lim)
    model.upperPositionLimit[:] = np.minimum(model.upperPositionLimit, lim)
    data = model.createData()
    tip = model.frames[robot.tip_frame_id].name
    cones = np.full(robot.n_joints, lim)
    targets = sample_configurations(n_targets, cones, robot.link_length, rng=seed)[:, -1]
    q0 = np.zeros(model.nq)
    rows = []
    import pinocchio as pin

    for tol in tolerances:
        steps, times, ok, bend_ok = [], [], [], []
        for t in targets:
            task = FrameTask(tip, position_cost=1.0, orientation_cost=0.0)
            task.set_target(pin.SE3(np.eye(3), np.asarray(t, dtype=float)))
            t0 = time.perf_counter()
            conf = pink.Configuration(model, data, q0.copy())
            n, reached = 0, False
            while n < max_steps:
                err = np.linalg.norm(conf.get_transform_frame_to_world(tip).translation - t)
                if err <= tol:
                    reached = True
                    break
                v = pink.solve_ik(conf, [task], 1.0, solver="daqp")
                conf.integrate_inplace(v, 1.0)
                n += 1
            times.append(time.perf_counter() - t0)
            steps.append(n)
            ok.append(reached)
            bend_ok.append(reached and float(np.max(robot.bend_angles(conf.q) - cones)) <= 1e-6)
        ok, bend_ok = np.array(ok), np.array(bend_ok)
        rows.append(
            {
                "tolerance_m": float(tol),
                "limit_deg": float(limit_deg),
                "success_rate": float(ok.mean()),
                "bend_ok_rate": float(bend_ok.mean()),
                "iterations_median": float(np.median(steps)),
                "iterations_p95": float(np.percentile(steps, 95)),
                "time_median_ms": float(np.median(times) * 1e3),
                "time_p95_ms": float(np.percentile(times, 95) * 1e3),
            }
        )
    return rows
