"""The optimisation IK's rows: tip target, camera axis, joint cones, link clearance.

The IK of a fixed-base arm (:mod:`hrm_opt.methods.scan.ik`) works on the joint centres
``P_0 .. P_N`` (rows of a ``(N+1, 3)`` matrix) that forward kinematics gives for ``q``;
the rows below are functions of those nodes (or of a joint's two angles) and are
composed with the CasADi kinematics by the methods:

* :class:`TipTarget`    ``P_N - p = 0`` [m];
* :class:`CameraAxis`   ``cos(tol / 2) <= (P_N - P_{N-1}) . a / L`` [-];
* :class:`JointCone`    ``cos(lambda theta_hat) <= cos(q_a) cos(q_b)`` [-] - the bend of a
  universal joint is ``acos(cos q_a cos q_b)`` (eq. (16)'s regional limit);
* :class:`LinkClearance` ``sd_j(x_k) >= sqrt(c^2 + s^2 / 4)`` at points ``x_k`` along
  the links, ``s`` apart, for an analytic obstacle's signed distance (negative inside,
  so the rows pull a link out of an obstacle); :class:`PlaneClearance` the same for a
  mesh through the tangent plane at its closest point (refreshed by the method).

Clearance between samples
-------------------------
The rows hold at samples, the margin must hold along the whole link axis. For *any*
closed set ``C`` (convex or not: a post, a box, a mesh) the squared distance satisfies
``d(x)^2 = |x|^2 - max_{y in C} (2 x.y - |y|^2)``: the quadratic ``|x|^2`` minus a
maximum of affine functions (convex), so along a segment ``x(t) = (1 - t) a + t b`` of
length ``s``, ``d^2`` lies above its chord less the chord gap of ``|x|^2``:

    d(x(t))^2 >= (1 - t) d(a)^2 + t d(b)^2 - t (1 - t) s^2 >= min(d(a), d(b))^2 - s^2 / 4.

Samples that keep ``sqrt(c^2 + s^2 / 4)`` (:func:`between_samples`) therefore keep ``c``
everywhere between them - equality for a point obstacle midway, so the bound cannot be
tightened without knowing the shape. With ``c = d_w + m = 55 mm`` and the default 5
samples per 128.5 mm link (``s = 32 mm``) the samples keep 2.3 mm more than ``c``; the
Lipschitz bound ``c + s / 2`` (the 3DSE rows' ``rho``) would ask for 16 mm more.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hrm_opt.constraints.base import Arg, Constraint

__all__ = ["TipTarget", "CameraAxis", "JointCone", "LinkClearance", "PlaneClearance",
           "link_points", "between_samples", "sample_bounds"]  # fmt: skip


def between_samples(clearance, spacing):
    """What samples ``spacing`` apart on a segment must keep for every point between them to
    keep ``clearance`` from any closed set: ``sqrt(clearance^2 + spacing^2 / 4)`` [m] (see
    the module docstring)."""
    return math.sqrt(float(clearance) ** 2 + 0.25 * float(spacing) ** 2)


def sample_bounds(link_lengths, samples: int, clearance: float) -> np.ndarray:
    """``(N (samples - 1) + 1,)`` [m]: :func:`between_samples` at every point of
    :func:`link_points` for links of the given lengths ``(N,)`` [m] (a node shared by two
    links keeps the larger of their two bounds)."""
    per_link = [between_samples(float(clearance), float(length) / (samples - 1))
                for length in np.asarray(link_lengths, dtype=float).reshape(-1)]  # fmt: skip
    out = []
    for i, b in enumerate(per_link):
        out.append(b if i == 0 else max(per_link[i - 1], b))
        out += [b] * (samples - 2)
    out.append(per_link[-1])
    return np.array(out)


def link_points(nodes, samples: int):
    """``(N (samples - 1) + 1, 3)`` points along a node chain, ends included (CasADi or
    numpy rows of ``nodes``)."""
    t = np.linspace(0.0, 1.0, samples)[:-1]
    rows = []
    n = nodes.shape[0]
    for i in range(n - 1):
        for s in t:
            rows.append((1 - s) * nodes[i, :] + s * nodes[i + 1, :])
    rows.append(nodes[n - 1, :])
    if isinstance(nodes, np.ndarray):
        return np.vstack(rows)
    return ca.vertcat(*rows)


class TipTarget(Constraint):
    """``P_N - p = 0`` [m] (3 rows); inputs the nodes ``(N+1, 3)`` and the target ``p``."""

    name = "tip"
    equality = True
    units = "m"

    def __init__(self, n_nodes: int):
        self.inputs = (Arg("nodes", (int(n_nodes), 3)), Arg("target", (3, 1)))

    def expression(self, nodes, target):
        return nodes[-1, :].T - target

    def example(self, rng):
        return [rng.normal(size=(self.inputs[0].shape)), rng.normal(size=3)]


class CameraAxis(Constraint):
    """``(P_N - P_{N-1}) . a / L`` within ``[cos(tol / 2), 1.5]`` [-]: the last link (the
    camera) along the unit axis ``a``.

    Parameters
    ----------
    n_nodes : int
    link_length : float
        ``L`` [m].
    tolerance : float
        Camera-axis tolerance [rad].
    """

    name = "axis"
    units = "-"

    def __init__(self, n_nodes: int, link_length: float, tolerance: float):
        self.L = float(link_length)
        self.tol = float(tolerance)
        self.inputs = (Arg("nodes", (int(n_nodes), 3)), Arg("axis", (3, 1), "-"))

    def expression(self, nodes, axis):
        d = (nodes[-1, :] - nodes[-2, :]).T / self.L
        return ca.dot(d, axis)

    def bounds(self):
        return np.array([math.cos(0.5 * self.tol)]), np.array([1.5])

    def example(self, rng):
        return [rng.normal(size=(self.inputs[0].shape)), rng.normal(size=3)]


class JointCone(Constraint):
    """``cos(q_a) cos(q_b)`` within ``[cos(limit), 1.5]`` [-] for one universal joint.

    Parameters
    ----------
    limit : float
        Largest bend ``lambda theta_hat`` [rad].
    """

    name = "cone"
    units = "-"
    inputs = (Arg("q_a", (1, 1), "rad"), Arg("q_b", (1, 1), "rad"))

    def __init__(self, limit: float):
        self.limit = float(limit)

    def expression(self, qa, qb):
        return ca.cos(qa) * ca.cos(qb)

    def bounds(self):
        return np.array([math.cos(self.limit)]), np.array([1.5])

    def example(self, rng):
        return [np.array([rng.uniform(-1, 1)]), np.array([rng.uniform(-1, 1)])]


class LinkClearance(Constraint):
    """``sd(x_k) - sqrt(c^2 + s^2 / 4) >= 0`` [m] at the points ``x_k`` (:func:`link_points`)
    of the links, ``s`` apart on their link, for one analytic obstacle's signed distance
    ``sd`` (negative inside): every point of the links' axes keeps ``c`` from the obstacle
    (module docstring), and inside the obstacle the rows still have the gradient that
    pulls the link out.

    Parameters
    ----------
    obstacle : Obstacle
        An analytic obstacle (:meth:`~hrm_opt.geometry.scene.Obstacle.signed_distance_casadi`).
    n_nodes, samples : int
        Nodes of the chain and points per link (ends included).
    clearance : float
        ``c = d_w + m`` [m]: the link radius and the margin.
    link_lengths : (n_nodes - 1,) array_like
        The links' lengths [m] (the nodes' spacing, which the kinematics keeps): the
        samples' spacing ``s``.
    """

    name = "link_clearance"
    units = "m"

    def __init__(self, obstacle, n_nodes: int, samples: int, clearance: float, *,
                 link_lengths):  # fmt: skip
        self.obstacle = obstacle
        self.samples = int(samples)
        self.clearance = float(clearance)
        self.need = sample_bounds(link_lengths, self.samples, self.clearance)
        self.inputs = (Arg("nodes", (int(n_nodes), 3)),)

    def expression(self, nodes):
        pts = link_points(nodes, self.samples)
        sd = ca.vertcat(
            *[self.obstacle.signed_distance_casadi(pts[i, :].T) for i in range(pts.shape[0])]
        )
        return sd - ca.DM(self.need)

    def example(self, rng):
        n = self.inputs[0].shape[0]
        base = self.obstacle.position + np.array([0.3, 0.0, 0.0])
        return [base + 0.1 * np.arange(n)[:, None] * np.array([1.0, 0.2, 0.1])]


class PlaneClearance(Constraint):
    """``a (n . (x_k - c) - sqrt(c_m^2 + s^2 / 4)) + (1 - a) >= 0`` [m] at the link points
    ``x_k``: a mesh's tangent plane (point ``c``, unit normal ``n``) at its closest point to
    ``x_k``, switched off where the activity ``a`` is 0 (parameters, one per point); the
    bound between samples as for :class:`LinkClearance` (exact once the planes are those
    of the current points).

    Parameters
    ----------
    n_nodes, samples : int
    clearance : float
        ``c_m = d_w + m`` [m].
    link_lengths : (n_nodes - 1,) array_like
        The links' lengths [m] (as for :class:`LinkClearance`).
    """

    name = "plane_clearance"
    units = "m"

    def __init__(self, n_nodes: int, samples: int, clearance: float, *, link_lengths):
        self.samples = int(samples)
        self.clearance = float(clearance)
        self.need = sample_bounds(link_lengths, self.samples, self.clearance)
        k = (int(n_nodes) - 1) * (self.samples - 1) + 1
        self.n_points = k
        self.inputs = (
            Arg("nodes", (int(n_nodes), 3)),
            Arg("c", (3 * k, 1)),
            Arg("n", (3 * k, 1), "-"),
            Arg("active", (k, 1), "-"),
        )

    def expression(self, nodes, C, N, A):
        pts = link_points(nodes, self.samples)
        need = self.need
        rows = []
        for i in range(self.n_points):
            b = 3 * i
            row = ca.dot(N[b : b + 3], pts[i, :].T - C[b : b + 3]) - need[i]
            rows.append(A[i] * row + (1 - A[i]))
        return ca.vertcat(*rows)

    def example(self, rng):
        n = self.inputs[0].shape[0]
        k = self.n_points
        normals = rng.normal(size=(k, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        return [rng.normal(size=(n, 3)), rng.normal(size=3 * k), normals.reshape(-1),
                rng.uniform(0, 1, size=k)]  # fmt: skip
