"""Time-optimal parametrisation of certified paths for the cable drive, with toppra.

A certified result (a traverse's ``q(d_B)`` from the sliding window, or a scan's ``q``
sequence) becomes a geometric path ``q(s)`` in joint space — a cubic spline
(:class:`toppra.SplineInterpolator`) through the samples, ``s`` the base travel ``d_B``
[m] for a traverse and the cumulative joint-space distance ``sum ||dq||`` [rad] for a
scan — and toppra finds the fastest ``s(t)`` under

* joint velocity and acceleration limits of the arm (URDF velocity limits; the
  problem's ``[limits]``), and of the platform (travel speed 0.8 m/s, yaw rate, and their
  accelerations) — toppra's :class:`~toppra.constraint.JointVelocityConstraint` and
  :class:`~toppra.constraint.JointAccelerationConstraint`;
* **cable speed** ``|l_dot_i| = |J_c(q) q'(s)|_i s_dot <= v_c``: a first-order constraint,
  expressed as a path-varying bound on ``x = s_dot^2`` (:class:`CableVelocityConstraint`,
  toppra's ``xbound`` mechanism), not by squaring a second-order constraint;
* **cable acceleration** ``l_ddot = J_c q' s_ddot + (J_c q'' + (dJ_c/ds) q') s_dot^2``, a
  canonical linear second-order constraint (:class:`CableAccelerationConstraint`), with
  ``dJ_c/ds`` by central differences of ``J_c(q(s))``.

Motor limits (rpm, rps^2) become cable limits through the screw lead in
:class:`~hrm_opt.robot.cable.CableDrive`. A minimum-tension margin is out of scope; it would be
one more :class:`toppra.constraint.LinearConstraint` built from the cable model (the
extension point is :func:`path_constraints`).

The spline is re-certified (the certifier replays it at twice the sample density); if it
leaves the certified corridor the traverse is re-sampled four times more densely once,
and a path that still fails is reported, not timed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrm_opt._files import atomic_write
from hrm_opt.exceptions import BadInputError
from hrm_opt.ranges import check_ranges, option
from hrm_opt.result import Status
from hrm_opt.robot.cable import CableDrive, CableModel

__all__ = [
    "adaptive_grid",
    "constant_speed_duration",
    "TimingOptions",
    "TimedTrajectory",
    "CableVelocityConstraint",
    "CableAccelerationConstraint",
    "geometric_path",
    "path_constraints",
    "time_parametrize",
    "utilisation",
    "plot_utilisation",
]


@dataclass(frozen=True)
class TimingOptions:
    """Options of the time parametrisation.

    Attributes
    ----------
    gridpoints : int
        toppra grid size along the path. Default 200; range [10, 100000].
    rate : float
        Control rate of the sampled output [Hz]. Default 100; range (0, 100000] Hz.
    recertify : bool
        Re-certify the spline (default True).
    knot_spacing : float or None
        Spacing of the spline's knots along a traverse [m] (default ``L_D / 4``); range
        [0.001, 10] m. The
        sliding-window ``q(d_B)`` has kinks where link ends pass nodes (infinite joint
        acceleration at any non-zero speed); a not-a-knot cubic spline through the
        certified samples every ``L_D / 4`` rounds them over a few centimetres, and the
        re-certification checks the rounded path (the knots are 4x denser if it fails).
        On paper_cylinders: ``L_D / 8`` keeps the joint centres within 3.9 mm of the
        certified samples but its 200-gridpoint duration is 2.1 % off the 1000-point one;
        ``L_D / 4``: 10 mm, 0.75 %; ``L_D / 2``: 15 mm, 0.3 %.
    """

    gridpoints: int = option(200, ge=10, le=100000)
    rate: float = option(100.0, gt=0.0, le=1e5, unit="Hz")
    recertify: bool = option(True)
    knot_spacing: float | None = option(None, ge=1e-3, le=10.0, unit="m", kind=float)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class TimedTrajectory:
    """A time-parametrised motion sampled at the control rate.

    Attributes
    ----------
    status : Status
        ``SUCCESS``, ``INFEASIBLE`` (no parametrisation meets the limits) or ``FAILED``
        (the input is not a certified result, or the spline leaves the certified
        corridor).
    message : str
        The duration and rate, or why it failed (naming the path position).
    t : (T,) array
        Time [s].
    q, qd : (T, nq) arrays
        Joint positions [m, rad] and rates [m/s, rad/s] (platform first for hrm18).
    cables, cables_d : (T, 24) arrays
        Cable lengths [m] and rates [m/s].
    base : (T, 3) array
        Platform pose ``(x, y, yaw)`` [m, m, rad] (zeros without a platform).
    duration : float
        [s].
    utilisation : dict
        ``limit -> max |value| / limit`` on the sampled output.
    deviation_m : float
        Largest distance of a joint centre on the timed path from the same joint centre
        at the certified samples (same path position, Pinocchio FK) [m].
    stats : dict
        Times (``toppra_s``), grid size, where the parametrisation failed.
    """

    status: Status
    message: str
    t: np.ndarray | None = None
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    cables: np.ndarray | None = None
    cables_d: np.ndarray | None = None
    base: np.ndarray | None = None
    duration: float = math.nan
    utilisation: dict = field(default_factory=dict)
    deviation_m: float = math.nan
    stats: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True when the motion was parametrised within every limit."""
        return self.status == Status.SUCCESS

    def summary(self) -> dict:
        """The figures added to a JSON result."""
        return {
            "status": self.status.value,
            "message": self.message,
            "duration_s": self.duration,
            "rate_hz": self.stats.get("rate_hz"),
            "samples": 0 if self.t is None else int(len(self.t)),
            "peak_utilisation": self.utilisation,
            "toppra_s": self.stats.get("toppra_s"),
            "gridpoints": self.stats.get("gridpoints"),
            "time_scale": self.stats.get("time_scale"),
            "deviation_m": self.deviation_m,
            "joint_deviation_rad": self.stats.get("joint_deviation_rad"),
        }

    def header(self, robot) -> list[str]:
        """Column names with units, in the order of :meth:`table`."""
        names = list(robot.joint_names)
        if robot.has_platform and len(names) == robot.nq - 2:
            names = ["base_travel", "base_yaw", *names]
        units = ["m" if n == "base_travel" else "rad" for n in names]
        cols = ["t[s]", "base_x[m]", "base_y[m]", "base_yaw_world[rad]"]
        cols += [f"{n}[{u}]" for n, u in zip(names, units, strict=True)]
        cols += [f"{n}_rate[{u}/s]" for n, u in zip(names, units, strict=True)]
        n_c = self.cables.shape[1]
        cols += [f"cable{i + 1}[m]" for i in range(n_c)]
        cols += [f"cable{i + 1}_rate[m/s]" for i in range(n_c)]
        return cols

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, self.base, self.q, self.qd, self.cables, self.cables_d])

    def save_csv(self, path, robot) -> None:
        """CSV with a header naming every column with its unit."""
        table, header = self.table(), ",".join(self.header(robot))
        atomic_write(path, lambda fh: np.savetxt(fh, table, delimiter=",", header=header,
                                                 comments="", fmt="%.9g"))  # fmt: skip

    def save_npz(self, path) -> None:
        """Compressed NumPy archive of ``t, q, qd, cables, cables_d, base, duration``
        (written to ``path`` as given, also without an ``.npz`` ending)."""
        arrays = dict(t=self.t, q=self.q, qd=self.qd, cables=self.cables,
                      cables_d=self.cables_d, base=self.base, duration=self.duration)  # fmt: skip
        atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))


# ---------------------------------------------------------------------- constraints
class CableVelocityConstraint:
    """``|J_c(q(s)) q'(s)|_i s_dot <= v_c`` as a bound on ``x = s_dot^2`` (toppra xbound).

    Parameters
    ----------
    cable : CableModel
    v_max : float
        Cable speed limit [m/s].
    """

    def __new__(cls, cable: CableModel, v_max: float):
        from toppra.constraint import LinearConstraint

        class _Impl(LinearConstraint):
            def __init__(self):
                super().__init__()
                self.cable, self.v_max = cable, float(v_max)
                self.dof = cable.nq
                self._format_string = f"    Cable speed limit: {v_max} m/s\n"

            def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
                J = self.cable.jacobian_batch(path(gridpoints))
                rate = np.abs(np.einsum("gij,gj->gi", J, path(gridpoints, 1))).max(axis=1)
                xb = np.zeros((len(gridpoints), 2))
                xb[:, 1] = np.minimum((self.v_max / np.maximum(rate, 1e-12)) ** 2, 1e8)
                return None, None, None, None, None, None, xb

        return _Impl()


class CableAccelerationConstraint:
    """``|J_c q' s_ddot + (J_c q'' + (dJ_c/ds) q') s_dot^2|_i <= a_c`` (second order).

    Parameters
    ----------
    cable : CableModel
    a_max : float
        Cable acceleration limit [m/s^2].
    """

    def __new__(cls, cable: CableModel, a_max: float):
        from toppra.constraint import DiscretizationType, LinearConstraint
        from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

        class _Impl(LinearConstraint):
            def __init__(self):
                super().__init__()
                self.cable, self.a_max = cable, float(a_max)
                self.dof = cable.nq
                self.identical = True
                self.set_discretization_type(DiscretizationType.Interpolation)
                self._format_string = f"    Cable acceleration limit: {a_max} m/s^2\n"

            def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
                lo, hi = path.path_interval
                h = 1e-6 * max(hi - lo, 1e-9)
                g = np.asarray(gridpoints, dtype=float)
                dqs, ddqs = path(g, 1), path(g, 2)
                m = self.cable.n_cables
                J = self.cable.jacobian_batch(path(g))
                sp_, sm_ = np.minimum(g + h, hi), np.maximum(g - h, lo)
                dJ = self.cable.jacobian_batch(path(sp_)) - self.cable.jacobian_batch(path(sm_))
                dJ /= (sp_ - sm_)[:, None, None]
                a = np.einsum("gij,gj->gi", J, dqs)
                b = np.einsum("gij,gj->gi", J, ddqs) + np.einsum("gij,gj->gi", dJ, dqs)
                F = np.vstack([np.eye(m), -np.eye(m)])
                w = np.full(2 * m, self.a_max)
                c = np.zeros_like(a)
                if self.discretization_type == DiscretizationType.Collocation:
                    return a, b, c, F, w, None, None
                return canlinear_colloc_to_interpolate(
                    a, b, c, F, w, None, None, gridpoints, identical=True
                )

        return _Impl()


def _limits(problem):
    """Per-DOF velocity and acceleration limits [SI] of the problem's robot."""
    robot, lim = problem.robot, problem.limits
    nq = robot.nq
    v = np.asarray(robot.velocity_limits, dtype=float).copy()
    if lim.joint_velocity is not None:
        v[:] = lim.joint_velocity
    a = np.full(nq, float(lim.joint_acceleration))
    if robot.has_platform:
        v[0], a[0] = lim.platform_speed, lim.platform_acceleration
        v[1], a[1] = lim.yaw_rate, lim.yaw_acceleration
    for name, arr in (("joint velocity", v), ("joint acceleration", a)):
        if not np.all(np.isfinite(arr) & (arr > 0)):
            raise BadInputError(f"limits must be positive and finite, got {arr}", field=name)
    return v, a


def path_constraints(problem, drive: CableDrive | None = None) -> tuple[list, dict]:
    """The toppra constraints of a problem and the limits they use.

    The extension point for further constraints (e.g. a cable tension margin): append a
    :class:`toppra.constraint.LinearConstraint` to the returned list.
    """
    import toppra.constraint as tc

    drive = drive or CableDrive(**problem.drive)
    cable = CableModel(problem.robot, drive)
    v, a = _limits(problem)
    cons = [
        tc.JointVelocityConstraint(np.column_stack([-v, v])),
        tc.JointAccelerationConstraint(np.column_stack([-a, a])),
        CableVelocityConstraint(cable, drive.max_cable_speed),
        CableAccelerationConstraint(cable, drive.max_cable_accel),
    ]
    limits = {
        "velocity": v,
        "acceleration": a,
        "cable_speed": drive.max_cable_speed,
        "cable_acceleration": drive.max_cable_accel,
        "cable": cable,
    }
    return cons, limits


# ---------------------------------------------------------------------- path
def geometric_path(s, qs):
    """A cubic spline ``q(s)`` through the samples (duplicates in ``s`` dropped)."""
    import toppra as ta

    s = np.asarray(s, dtype=float)
    qs = np.asarray(qs, dtype=float)
    keep = np.concatenate([[True], np.diff(s) > 1e-12])
    return ta.SplineInterpolator(s[keep], qs[keep], bc_type="not-a-knot")


def _path_samples(problem, result, knot_spacing=None, step_scale: float = 1.0):
    """``(s, q)`` knots of the geometric path of a certified result (module docstring)."""
    if problem.task.kind == "scan":
        qs = np.vstack([problem.task.initial, np.asarray(result.q, dtype=float)])
        qs = qs[np.all(np.isfinite(qs), axis=1)]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(qs, axis=0), axis=1))])
        return s, qs
    d, q = np.asarray(result.d, dtype=float), np.asarray(result.q, dtype=float)
    spacing = problem.robot.link_length / 4.0 if knot_spacing is None else knot_spacing
    spacing *= step_scale
    n = max(4, int(math.ceil((d[-1] - d[0]) / spacing)) + 1)
    targets = np.linspace(d[0], d[-1], n)
    idx = np.unique(np.searchsorted(d, targets).clip(0, len(d) - 1))
    idx = np.unique(np.concatenate([[0], idx, [len(d) - 1]]))
    return d[idx], q[idx]


def adaptive_grid(path, n: int) -> np.ndarray:
    """``n + 1`` gridpoints equidistributing ``1 + sqrt(|q''(s)| / median |q''|)``.

    The constraints are enforced at the gridpoints only; putting them where the path
    bends (the rounded kinks of a traverse) makes a 200-point grid behave like a much
    finer uniform one.
    """
    lo, hi = path.path_interval
    fine = np.linspace(lo, hi, 20 * n + 1)
    curv = np.abs(path(fine, 2)).max(axis=1)
    w = 1.0 + np.sqrt(curv / max(float(np.median(curv)), 1e-12))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(fine))])
    grid = np.interp(np.linspace(0.0, cdf[-1], n + 1), cdf, fine)
    grid[0], grid[-1] = lo, hi
    return grid


def _recertify(problem, path, s) -> tuple[bool, str]:
    from hrm_opt.certify.certifier import Certifier

    fine = np.linspace(s[0], s[-1], max(8 * len(s), 400))
    cert = Certifier(problem).check(path(fine), at=fine)
    bad = [f for f in cert.failures if f.startswith("collision")]
    return (not bad), (bad[0] if bad else "")


def time_parametrize(
    problem, result, options: TimingOptions | None = None, extra_constraints=()
) -> TimedTrajectory:
    """Fastest motion along a certified result under every limit (module docstring).

    Parameters
    ----------
    problem : Problem
    result : Result
        A certified (``success``) traverse or scan result.
    options : TimingOptions, optional
    extra_constraints : sequence of toppra constraints
        Added to those of :func:`path_constraints` (the extension point, e.g. for a
        cable tension margin).

    Returns
    -------
    TimedTrajectory
        With a failure status and a message (naming the path position where toppra
        failed) instead of raising.
    """
    import toppra.algorithm as algo

    options = options or TimingOptions()
    if result.q is None or not result.success:
        return TimedTrajectory(Status.FAILED, "only certified results can be time-parametrised")
    if problem.task.kind not in ("traverse", "scan"):
        return TimedTrajectory(
            Status.FAILED,
            f"a {problem.task.kind} result is one configuration per target, not a motion to time",
        )
    s, qs = _path_samples(problem, result, options.knot_spacing)
    path = geometric_path(s, qs)
    note = ""
    if options.recertify:
        ok, why = _recertify(problem, path, s)
        if not ok and problem.task.kind == "traverse":
            s, qs = _path_samples(problem, result, options.knot_spacing, step_scale=0.25)
            path = geometric_path(s, qs)
            ok, why = _recertify(problem, path, s)
            note = " (knots 4x denser to stay in the certified corridor)"
        if not ok:
            return TimedTrajectory(
                Status.FAILED, f"the spline leaves the certified corridor: {why}"
            )
    try:
        cons, limits = path_constraints(problem)
    except BadInputError as exc:
        return TimedTrajectory(Status.FAILED, str(exc))
    cons = [*cons, *extra_constraints]
    t0 = time.perf_counter()
    grid = adaptive_grid(path, options.gridpoints)
    instance = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
    traj = instance.compute_trajectory(0.0, 0.0)
    t_toppra = time.perf_counter() - t0
    stats = {"toppra_s": t_toppra, "gridpoints": options.gridpoints, "rate_hz": options.rate}
    if traj is None:
        where = _failure_position(instance, grid)
        return TimedTrajectory(
            Status.INFEASIBLE,
            f"toppra found no feasible parametrisation (fails at s = {where:.4g})",
            stats=stats | {"failed_at_s": where},
        )  # fmt: skip
    out = _sample(problem, traj, path, limits, options, stats, note)
    _deviation(problem, result, path, out)
    return out


def _deviation(problem, result, path, out: TimedTrajectory) -> None:
    """How far the timed motion's path is from the certified samples: joint space [rad]
    and joint centres [m] (Pinocchio FK), at the certified samples' path positions."""
    if problem.task.kind == "scan":
        s, qs = _path_samples(problem, result)
    else:
        s, qs = np.asarray(result.d, dtype=float), np.asarray(result.q, dtype=float)
    dq = np.abs(path(s) - qs).max()
    pick = np.unique(np.linspace(0, len(s) - 1, min(len(s), 200)).astype(int))
    robot = problem.robot
    dn = max(
        float(np.linalg.norm(robot.nodes(path(s[i])) - robot.nodes(qs[i]), axis=1).max())
        for i in pick
    )
    out.stats["joint_deviation_rad"] = float(dq)
    out.deviation_m = dn


def _failure_position(instance, grid) -> float:
    try:
        K = instance.compute_controllable_sets(0.0, 0.0)
        bad = np.flatnonzero(~np.all(np.isfinite(K), axis=1) | (K[:, 1] < K[:, 0]))
        return float(grid[bad.max()]) if len(bad) else float(grid[0])
    except Exception:  # toppra internals: the position is a diagnostic only
        return float("nan")


def _sample(problem, traj, path, limits, options, stats, note) -> TimedTrajectory:
    """Sample at the control rate; if the sampled motion exceeds a limit (toppra enforces
    them at its gridpoints only), slow the whole motion down uniformly by the smallest
    factor ``k`` that restores every limit (rates scale by ``1/k``, accelerations by
    ``1/k^2``) and report ``k``."""
    robot = problem.robot
    k = 1.0
    for _ in range(3):
        out = _at_rate(problem, traj, limits, options, k)
        u = out.utilisation
        worst = max(
            u["joint_velocity"],
            u["cable_speed"],
            math.sqrt(u["joint_acceleration"]),
            math.sqrt(u["cable_acceleration"]),
        )
        if worst <= 1.0:
            break
        k *= worst * 1.0005
    stats = stats | {"time_scale": k, "toppra_duration_s": float(traj.duration)}
    out.stats = stats
    out.message = f"{out.duration:.3f} s at {options.rate:g} Hz{note}" + (
        f" (slowed by {k:.3f} to hold every limit between gridpoints)" if k > 1.0 else ""
    )
    s_t = _path_position(out.q, path)
    out.stats["timed_vs_path_rad"] = float(np.abs(out.q - path(s_t)).max())
    del robot
    return out


def _at_rate(problem, traj, limits, options, k: float) -> TimedTrajectory:
    robot = problem.robot
    duration = float(traj.duration) * k
    n = max(2, int(math.floor(duration * options.rate)) + 1)
    t = np.arange(n) / options.rate
    if t[-1] < duration - 1e-9:
        t = np.append(t, duration)
    q = np.asarray(traj(t / k))
    qd = np.asarray(traj(t / k, 1)) / k
    cable = limits["cable"]
    cables = cable.lengths_batch(q)
    cables_d = np.einsum("tij,tj->ti", cable.jacobian_batch(q), qd)
    base = np.zeros((len(t), 3))
    if robot.has_platform:
        h = problem.heading
        base[:, :2] = problem.base_position[:2] + q[:, [0]] * h[:2]
        base[:, 2] = problem.base_yaw + q[:, 1]
    out = TimedTrajectory(Status.SUCCESS, "", t, q, qd, cables, cables_d, base, duration)
    out.utilisation = utilisation(out, limits)
    return out


def _path_position(q, path):
    """Path position of each timed sample, by nearest projection on a fine grid of s."""
    lo, hi = path.path_interval
    grid = np.linspace(lo, hi, 4001)
    P = path(grid)
    idx = np.array([int(np.argmin(np.linalg.norm(P - x, axis=1))) for x in q])
    return grid[idx]


def utilisation(traj: TimedTrajectory, limits: dict) -> dict:
    """``max |value| / limit`` of every limit on the sampled trajectory (finite differences
    of the sampled rates for the accelerations)."""
    dt = np.diff(traj.t)
    qdd = np.diff(traj.qd, axis=0) / dt[:, None]
    cdd = np.diff(traj.cables_d, axis=0) / dt[:, None]
    v, a = limits["velocity"], limits["acceleration"]
    util = {
        "joint_velocity": float((np.abs(traj.qd) / v).max()),
        "joint_acceleration": float((np.abs(qdd) / a).max()) if len(qdd) else 0.0,
        "cable_speed": float(np.abs(traj.cables_d).max() / limits["cable_speed"]),
        "cable_acceleration": float(np.abs(cdd).max() / limits["cable_acceleration"])
        if len(cdd)
        else 0.0,
    }
    return util


def utilisation_profiles(traj: TimedTrajectory, limits: dict) -> dict:
    """Per-sample utilisation (``max`` over the DOFs / cables) of every limit vs time."""
    dt = np.diff(traj.t)
    qdd = np.diff(traj.qd, axis=0) / dt[:, None]
    cdd = np.diff(traj.cables_d, axis=0) / dt[:, None]
    return {
        "joint_velocity": (traj.t, (np.abs(traj.qd) / limits["velocity"]).max(axis=1)),
        "joint_acceleration": (traj.t[1:], (np.abs(qdd) / limits["acceleration"]).max(axis=1)),
        "cable_speed": (traj.t, np.abs(traj.cables_d).max(axis=1) / limits["cable_speed"]),
        "cable_acceleration": (
            traj.t[1:],
            np.abs(cdd).max(axis=1) / limits["cable_acceleration"],
        ),
    }


def plot_utilisation(traj: TimedTrajectory, limits: dict, path=None):
    """Plot the utilisation of each limit vs time (which constraint is active where)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name, (t, u) in utilisation_profiles(traj, limits).items():
        ax.plot(t, u, label=name.replace("_", " "))
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("utilisation  |value| / limit")
    ax.set_ylim(0, 1.1)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    if path is not None:
        fmt = Path(path).suffix[1:].lower() or "png"
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=120))
        plt.close(fig)
    return fig


def constant_speed_duration(problem, result, options: TimingOptions | None = None) -> float:
    """Duration [s] of the best constant-speed parametrisation ``s_dot = c`` of the same
    geometric path: the largest ``c`` that respects every velocity limit and every
    acceleration limit (``q'' c^2``, cable terms likewise) everywhere on a fine grid.
    (The instantaneous start and stop are ignored, which only favours it.)"""
    options = options or TimingOptions()
    s, qs = _path_samples(problem, result, options.knot_spacing)
    path = geometric_path(s, qs)
    _, lim = path_constraints(problem)
    lo, hi = path.path_interval
    g = np.linspace(lo, hi, 20 * options.gridpoints + 1)
    q, dq, ddq = path(g), path(g, 1), path(g, 2)
    J = lim["cable"].jacobian_batch(q)
    h = 1e-6 * (hi - lo)
    dJ = (lim["cable"].jacobian_batch(path(np.minimum(g + h, hi)))
          - lim["cable"].jacobian_batch(path(np.maximum(g - h, lo)))) / (2 * h)  # fmt: skip
    ldot = np.abs(np.einsum("gij,gj->gi", J, dq))
    lddot = np.abs(np.einsum("gij,gj->gi", J, ddq) + np.einsum("gij,gj->gi", dJ, dq))
    eps = 1e-12
    c = min(
        float(np.min(lim["velocity"] / np.maximum(np.abs(dq), eps))),
        float(np.min(np.sqrt(lim["acceleration"] / np.maximum(np.abs(ddq), eps)))),
        float(np.min(lim["cable_speed"] / np.maximum(ldot, eps))),
        float(np.min(np.sqrt(lim["cable_acceleration"] / np.maximum(lddot, eps)))),
    )
    return (hi - lo) / c
