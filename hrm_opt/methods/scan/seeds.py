"""Restart seeds of the point solvers: collision-free configurations grown through gaps.

A local IK (differential, IPOPT or the paper's serpentine update) started from the
straight arm stalls against the first obstacle in the way. After such a failure the
point solvers restart from a few collision-free configurations whose tips lie nearest
the target (:func:`solve_with_restarts`). The configurations (:class:`SeedSet`) are node
chains grown link by link from the base
(:func:`~hrm_opt.methods.scan.serpentine.sample_configurations`): each link's direction
uniform in its joint's bend cone, drawn again while the link comes closer than the
clearance to an analytic obstacle (a box test first, then the obstacle's signed distance
at the link's sample points, with the bound between samples of
:func:`~hrm_opt.constraints.ik_rows.between_samples`). Chains grown this way reach
through gaps that configurations drawn uniformly in the joint space almost never do
(on the ``rows`` family: 17,841 of 20,000 chains grow to the end, and the ``qp`` reach
method went from 14-50 to 50 of 50 targets per problem).
"""

from __future__ import annotations

import math
import time

import numpy as np

from hrm_opt.constraints.ik_rows import between_samples

__all__ = ["SeedSet", "solve_with_restarts", "LOOK_AHEAD"]

#: With a start check (``accept``), seeds are looked for among the ``LOOK_AHEAD *
#: restarts`` nearest the target (the heuristic's 3DSE check refuses most seeds that
#: reach behind rows of posts; the point time limit bounds the checks' time).
LOOK_AHEAD = 16


class SeedSet:
    """Collision-free seed configurations of one robot in one scene, drawn on first use.

    Parameters
    ----------
    robot : HRM
    obstacles : sequence of Obstacle
        The analytic obstacles the seeds keep ``clearance`` from (meshes are left out:
        a seed is a start, the solve from it holds every row).
    clearance : float
        Distance every link's axis keeps from the obstacles [m] (link radius + margin).
    limits : (N,) array_like
        Bend limit per joint [rad] (the smaller of it and the joint's own is used).
    lb, ub : (nq,) array_like
        Joint bounds [rad] (platform: [m], [rad]); chains outside are dropped. A
        platform coordinate with ``lb == ub`` is where the seeds' base is, else its
        neutral value (clipped).
    samples : int
        Chains grown (default 20000).
    link_samples : int
        Points per link checked (ends included; default 5).
    rng : int
        Seed of the draw (default 0: the same seeds every run).
    """

    def __init__(self, robot, obstacles, clearance: float, limits, lb, ub, *, samples=20000,
                 link_samples=5, rng=0):  # fmt: skip
        self.robot = robot
        self.obstacles = list(obstacles)
        self.clearance = float(clearance)
        self.limits = np.asarray(limits, dtype=float)
        self.lb, self.ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
        self.samples, self.link_samples, self.rng = int(samples), int(link_samples), rng
        self._drawn = None
        #: time spent drawing [s] (0 until drawn)
        self.time_s = 0.0

    def draw(self) -> tuple[np.ndarray, np.ndarray]:
        """``(tips (S, 3) [m], configurations (S, nq))``, drawn on the first call."""
        if self._drawn is None:
            t0 = time.perf_counter()
            self._drawn = self._draw()
            self.time_s = time.perf_counter() - t0
        return self._drawn

    def nearest(self, target) -> np.ndarray:
        """All seeds ``(S, nq)``, their tips nearest ``target`` [m] first."""
        tips, Q = self.draw()
        return Q[np.argsort(np.linalg.norm(tips - np.asarray(target, float), axis=1))]

    def _draw(self):
        from hrm_opt.methods.scan.serpentine import sample_configurations

        robot = self.robot
        base_q = np.where(self.lb == self.ub, self.lb, np.clip(robot.neutral(), self.lb, self.ub))
        for uj in robot.joints:
            base_q[list(uj.q_index)] = 0.0
        straight = robot.nodes(base_q)
        obstacles = self.obstacles
        o_lo = np.array([o.aabb()[0] for o in obstacles]).reshape(-1, 3)
        o_hi = np.array([o.aabb()[1] for o in obstacles]).reshape(-1, 3)
        t = np.linspace(0.0, 1.0, self.link_samples)
        lengths = robot.link_lengths

        def free(j, a, b):
            need = between_samples(self.clearance, lengths[j] / (len(t) - 1))
            pts = a[:, None] * (1 - t)[None, :, None] + b[:, None] * t[None, :, None]
            lo, hi = np.minimum(a, b) - need, np.maximum(a, b) + need
            ok = np.ones(len(a), dtype=bool)
            # the links whose box meets an obstacle's box get its signed distance
            meets = np.all((lo[:, None] <= o_hi[None]) & (hi[:, None] >= o_lo[None]), axis=2)
            for k in np.flatnonzero(meets.any(axis=0)):
                near = np.flatnonzero(meets[:, k] & ok)
                if len(near):
                    sd = obstacles[k].signed_distance(pts[near].reshape(-1, 3))
                    ok[near] = (sd.reshape(len(near), -1) >= need).all(axis=1)
            return ok

        nodes = sample_configurations(
            self.samples,
            np.minimum(self.limits, [uj.max_bend for uj in robot.joints]),
            lengths, heading=straight[1] - straight[0], base=straight[0], rng=self.rng,
            keep=free if obstacles else None,
        )  # fmt: skip
        if not len(nodes):
            return np.zeros((0, 3)), np.zeros((0, robot.nq))
        yaw = 0.0
        if robot.has_platform:
            yaw = float(base_q[robot.model.joints[robot.platform_joint_ids[1]].idx_q])
        Q = robot.q_from_nodes_batch(nodes, yaw=yaw, tol=1e-6)
        inside = np.all((Q >= self.lb - 1e-12) & (Q <= self.ub + 1e-12), axis=1)
        return nodes[inside, -1].copy(), Q[inside]


def solve_with_restarts(solve_once, seeds: SeedSet, restarts: int, target, axis, q_prev,
                        accept=None, time_limit: float = math.inf,
                        seed_first: bool = False):  # fmt: skip
    """``solve_once(target, axis, q_prev, q_start)`` from ``q_prev``, then, after a
    failure, from up to ``restarts`` seeds nearest the target (with ``accept(q) ->
    bool``, only accepted ones, looked for among the ``LOOK_AHEAD restarts`` nearest) until one
    succeeds; no restart (nor acceptance check) starts once ``time_limit`` [s] has
    passed since the start (drawing the seeds not counted). With ``seed_first``, the
    nearest accepted seed is tried before ``q_prev`` (a warm start; the joint change is
    still measured from ``q_prev``).

    Returns
    -------
    IkResult
        The first success, else the last attempt's outcome; its message names the
        restart and the first attempt's message; iterations and time are those of all
        attempts (drawing the seeds, once per solver, is :attr:`SeedSet.time_s`).
    """
    t0 = time.perf_counter()
    ordered, spent = None, 0  # spent: iterations of a failed seed-first attempt
    if seed_first and restarts:
        drawn = seeds.time_s
        ordered = seeds.nearest(target)
        t0 += seeds.time_s - drawn
        for i, q_seed in enumerate(ordered[: LOOK_AHEAD * restarts]):
            if accept is None or accept(q_seed):
                r = solve_once(target, axis, q_prev, q_seed)
                if r.success:
                    r.message += " (from the nearest seed)"
                    r.time_s = time.perf_counter() - t0
                    return r
                ordered, spent = np.delete(ordered, i, axis=0), r.iterations
                break
    r = solve_once(target, axis, q_prev, None)
    r.iterations += spent
    if r.success or not restarts:
        r.time_s = time.perf_counter() - t0
        return r
    first, iterations = r.message, r.iterations
    if ordered is None:
        drawn = seeds.time_s
        ordered = seeds.nearest(target)
        t0 += seeds.time_s - drawn
    tried, note = 0, ""
    for q_start in ordered[: LOOK_AHEAD * restarts]:
        if time.perf_counter() - t0 >= time_limit:
            note = f" (point time limit {time_limit:g} s reached after {tried} restart(s))"
            break
        if accept is not None and not accept(q_start):
            continue
        tried += 1
        r = solve_once(target, axis, q_prev, q_start)
        iterations += r.iterations
        if r.success or tried == restarts:
            break
    if tried:
        r.message += f" (restart {tried} from a seed; first: {first})"
    elif accept is not None and not note:
        r.message += " (no seed near the target passed the start check)"
    r.message += note
    r.iterations = iterations
    r.time_s = time.perf_counter() - t0
    return r
