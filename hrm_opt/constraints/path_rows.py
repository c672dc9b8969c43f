"""The path problem's shape rows: link length, bend limit, goal reach (one row each).

The path is the node polyline ``T_0 .. T_k`` whose consecutive nodes must be ``L = L_D``
apart (the follow-the-leader arm lays one link on each segment), bent by at most the
joints' limit at every node, and whose tip - a fraction ``f`` along the last link -
reaches the goal. Each row is scaled to be dimensionless and of order one:

* :class:`LinkLength`  ``|T_i - T_{i-1}|^2 / L^2 - 1 = 0``;
* :class:`Bend`        ``(T_i - T_{i-1}) . (T_{i+1} - T_i) / L^2 - cos(theta_max) >= 0``
  (with both links ``L`` long, the cosine of the deflection at ``T_i`` minus that of
  the limit);
* :class:`GoalReach`   ``(tol^2 - |T_{k-1} + f (T_k - T_{k-1}) - g|^2) / L^2 >= 0``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hrm_opt.constraints.base import Arg, Constraint
from hrm_opt.exceptions import BadInputError

__all__ = ["LinkLength", "Bend", "GoalReach"]


def _positive(x: float, name: str) -> float:
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise BadInputError(f"must be positive and finite, got {x!r}", field=name)
    return x


class LinkLength(Constraint):
    """``|T_i - T_{i-1}|^2 / L^2 - 1 = 0`` [-].

    Parameters
    ----------
    link_length : float
        ``L`` [m].
    """

    name = "link"
    equality = True
    units = "-"
    inputs = (Arg("t_prev", (3, 1)), Arg("t_next", (3, 1)))

    def __init__(self, link_length: float):
        self.L = _positive(link_length, "link_length")

    def expression(self, t_prev, t_next):
        d = t_next - t_prev
        return ca.dot(d, d) / self.L**2 - 1.0

    def example(self, rng):
        p = rng.normal(size=3)
        return [p, p + self.L * (1 + 0.1 * rng.normal()) * _unit(rng.normal(size=3))]


class Bend(Constraint):
    """``(T_i - T_{i-1}) . (T_{i+1} - T_i) / L^2 - cos(theta_max) >= 0`` [-].

    Parameters
    ----------
    link_length : float
        ``L`` [m].
    cos_max : float
        Cosine of the bend limit ``theta_max`` [-].
    """

    name = "bend"
    units = "-"
    inputs = (Arg("t_prev", (3, 1)), Arg("t_corner", (3, 1)), Arg("t_next", (3, 1)))

    def __init__(self, link_length: float, cos_max: float):
        self.L = _positive(link_length, "link_length")
        if not (-1.0 <= float(cos_max) <= 1.0):
            raise BadInputError(f"must be in [-1, 1], got {cos_max!r}", field="cos_max")
        self.cos_max = float(cos_max)

    def expression(self, t_prev, t_corner, t_next):
        d1 = t_corner - t_prev
        d2 = t_next - t_corner
        return ca.dot(d1, d2) / self.L**2 - self.cos_max

    def example(self, rng):
        a = rng.normal(size=3)
        b = a + self.L * _unit(rng.normal(size=3))
        return [a, b, b + self.L * _unit(rng.normal(size=3))]


class GoalReach(Constraint):
    """``(tol^2 - |T_{k-1} + f (T_k - T_{k-1}) - g|^2) / L^2 >= 0`` [-].

    Inputs ``t_prev`` (``T_{k-1}``), ``t_last`` (``T_k``), ``f`` (where on the last link
    the tip stops, [-]), the goal ``g`` [m] and the tip tolerance ``tol`` [m].

    Parameters
    ----------
    link_length : float
        ``L`` [m].
    """

    name = "goal"
    units = "-"
    inputs = (
        Arg("t_prev", (3, 1)),
        Arg("t_last", (3, 1)),
        Arg("f", (1, 1), "-"),
        Arg("goal", (3, 1)),
        Arg("tol", (1, 1)),
    )

    def __init__(self, link_length: float):
        self.L = _positive(link_length, "link_length")

    def expression(self, t_prev, t_last, f, goal, tol):
        tip = t_prev + f * (t_last - t_prev)
        e = tip - goal
        return (tol**2 - ca.dot(e, e)) / self.L**2

    def example(self, rng):
        a = rng.normal(size=3)
        b = a + self.L * _unit(rng.normal(size=3))
        f = np.array([rng.uniform(0.1, 1.0)])
        return [a, b, f, b + 0.01 * rng.normal(size=3), np.array([0.0025])]


def _unit(v):
    return v / np.linalg.norm(v)
