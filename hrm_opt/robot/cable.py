"""The cable drive f2: cable lengths of the universal joints, their Jacobian, inverse.

Each universal joint is actuated by three cables running between two disks, one
fixed to the link before the joint (frame ``{M}``) and one to the link after it
(frame ``{N}``). Both disk centres lie on the link axes at distance ``h`` from the
joint centre; the cable holes sit on a circle of radius ``rho`` at angles ``phi_i``
(0, 120, 240 deg by default). The paper's eq. (3)-(6), derived again:

* ``{M}``: origin at the proximal disk centre, ``z`` along the proximal link, ``y`` the
  first joint axis, ``x = y x z``. The joint centre is at ``(0, 0, h)``.
* ``T_MN(0)`` is a pure translation by ``2h`` along ``z`` (the printed eq. (3) has a
  wrong last row; it must be ``[0 0 0 1]``).
* ``T_MN(tM, tN) = Trans(0,0,h) Ry(tM) Rx(tN) Trans(0,0,h)``, whose translation is
  ``(h SM CN, -h SN, h + h CM CN)`` - eq. (4) as printed.
* ``L_i = |T_MN M_i - M_i|`` with ``M_i = (rho cos phi_i, rho sin phi_i, 0)``; the closed
  form (eq. (6), brackets repaired) is :func:`joint_cable_lengths`.

``tM`` is the first angle of the universal joint; ``tN = sigma * second angle`` with
``sigma = +1`` when the second axis is ``+x`` of ``{M}`` (Table II orders alternate, so
``sigma`` alternates). The closed form is tested against the composition of the
robot's own Pinocchio transforms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.ranges import check_ranges, option

__all__ = ["CableDrive", "CableModel", "joint_cable_lengths", "joint_cable_jacobian"]


@dataclass(frozen=True)
class CableDrive:
    """Geometry and motor limits of the cable drive.

    Attributes
    ----------
    rho : float
        Radius of the circle of cable holes on each disk, [m]. Default 0.035; range
        (0, 1] m.
    h : float
        Distance from the joint centre to each disk centre, [m]. Default 0.02; range
        (0, 1] m.
    cable_angles_deg : tuple of float
        Angular positions ``phi_i`` of the cables on the disk, [deg]. Default (0, 120, 240);
        at least two finite angles.
    screw_lead : float
        Lead of the screw that winds each cable: cable travel per motor revolution,
        [m/rev]. Default 0.002; range (0, 0.1] m/rev.
    motor_max_speed_rpm : float
        Motor speed limit, [rev/min]. Default 1500 (so 0.05 m/s of cable); range
        (0, 100000] rpm.
    motor_max_accel_rps2 : float
        Motor acceleration limit, [rev/s^2]. Default 100 (so 0.2 m/s^2 of cable); range
        (0, 100000] rev/s^2.
    """

    rho: float = option(0.035, gt=0.0, le=1.0, unit="m")
    h: float = option(0.02, gt=0.0, le=1.0, unit="m")
    cable_angles_deg: tuple[float, ...] = field(default=(0.0, 120.0, 240.0))
    screw_lead: float = option(0.002, gt=0.0, le=0.1, unit="m/rev")
    motor_max_speed_rpm: float = option(1500.0, gt=0.0, le=1e5, unit="rpm")
    motor_max_accel_rps2: float = option(100.0, gt=0.0, le=1e5, unit="rev/s^2")

    def __post_init__(self) -> None:
        check_ranges(self)
        angles = self.cable_angles_deg
        if not (
            isinstance(angles, tuple | list)
            and len(angles) >= 2
            and all(
                isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a)
                for a in angles
            )
        ):
            raise BadInputError(
                f"needs a list of at least two finite angles [deg], got {angles!r}",
                field="cable_angles_deg",
            )

    @property
    def phi(self) -> np.ndarray:
        """Cable angles ``phi_i``, [rad]."""
        return np.radians(np.asarray(self.cable_angles_deg, dtype=float))

    @property
    def cables_per_joint(self) -> int:
        """Number of cables per universal joint (3 by default)."""
        return len(self.cable_angles_deg)

    @property
    def max_cable_speed(self) -> float:
        """Cable speed limit from the motor and screw, [m/s]."""
        return self.motor_max_speed_rpm / 60.0 * self.screw_lead

    @property
    def max_cable_accel(self) -> float:
        """Cable acceleration limit from the motor and screw, [m/s^2]."""
        return self.motor_max_accel_rps2 * self.screw_lead

    @property
    def rest_length(self) -> float:
        """Length of every cable at zero angles, ``2h``, [m]."""
        return 2.0 * self.h


def _cable_vector(tm, tn, phi, rho, h):
    """Vector ``N_i - M_i`` in ``{M}`` (shape (..., 3)); broadcasting over inputs."""
    cm, sm, cn, sn = np.cos(tm), np.sin(tm), np.cos(tn), np.sin(tn)
    cp, sp = np.cos(phi), np.sin(phi)
    x = rho * cp * (cm - 1.0) + h * sm * cn + rho * sp * sm * sn
    y = rho * sp * (cn - 1.0) - h * sn
    z = h * (cm * cn + 1.0) - rho * cp * sm + rho * sp * cm * sn
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def joint_cable_lengths(theta_m, theta_n, drive: CableDrive) -> np.ndarray:
    """Closed-form cable lengths of universal joints (eq. (6), repaired).

    Parameters
    ----------
    theta_m, theta_n : array_like, shape (n,)
        Pitch about ``y_M`` and yaw about ``x_M`` of each joint, [rad].
    drive : CableDrive

    Returns
    -------
    (n, m) array
        Length of each of the ``m`` cables of each joint, [m].
    """
    tm = np.asarray(theta_m, dtype=float)[..., None]
    tn = np.asarray(theta_n, dtype=float)[..., None]
    r = _cable_vector(tm, tn, drive.phi, drive.rho, drive.h)
    return np.linalg.norm(r, axis=-1)


def joint_cable_jacobian(theta_m, theta_n, drive: CableDrive) -> np.ndarray:
    """Analytic derivatives of the cable lengths w.r.t. ``(theta_m, theta_n)``.

    Returns
    -------
    (n, m, 2) array
        ``dL_i/dtheta_m`` and ``dL_i/dtheta_n``, [m/rad].
    """
    tm = np.asarray(theta_m, dtype=float)[..., None]
    tn = np.asarray(theta_n, dtype=float)[..., None]
    phi, rho, h = drive.phi, drive.rho, drive.h
    r = _cable_vector(tm, tn, phi, rho, h)
    length = np.linalg.norm(r, axis=-1)
    cm, sm, cn, sn = np.cos(tm), np.sin(tm), np.cos(tn), np.sin(tn)
    cp, sp = np.cos(phi), np.sin(phi)
    dr_dm = np.stack(
        np.broadcast_arrays(
            -rho * cp * sm + h * cm * cn + rho * sp * cm * sn,
            0.0 * tm,
            -h * sm * cn - rho * cp * cm - rho * sp * sm * sn,
        ),
        axis=-1,
    )
    dr_dn = np.stack(
        np.broadcast_arrays(
            -h * sm * sn + rho * sp * sm * cn,
            -rho * sp * sn - h * cn,
            -h * cm * sn + rho * sp * cm * cn,
        ),
        axis=-1,
    )
    dm = np.sum(r * dr_dm, axis=-1) / length
    dn = np.sum(r * dr_dn, axis=-1) / length
    return np.stack([dm, dn], axis=-1)


class CableModel:
    """The cable drive of a whole robot: lengths, Jacobian and inverse for ``q``.

    Parameters
    ----------
    robot : HRM
        The robot whose universal joints the cables actuate.
    drive : CableDrive, optional
        Drive parameters; defaults to :class:`CableDrive()`.

    Attributes
    ----------
    n_cables : int
        ``m N`` (24 for the paper's 8 joints).
    """

    def __init__(self, robot, drive: CableDrive | None = None):
        self.robot = robot
        self.drive = drive or CableDrive()
        self.n_joints = robot.n_joints
        self.nq = robot.nq
        self.idx_m = np.array([uj.q_index[0] for uj in robot.joints])
        self.idx_n = np.array([uj.q_index[1] for uj in robot.joints])
        # sigma: +1 if the second axis is +x_M, x_M = y_M x z_M = axis_first x link_dir
        self.sigma = np.array(
            [
                float(np.sign(uj.axis_second @ np.cross(uj.axis_first, uj.link_direction)))
                for uj in robot.joints
            ]
        )
        self.n_cables = self.n_joints * self.drive.cables_per_joint

    def joint_angles(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(theta_m, theta_n)`` of every joint, each ``(N,)`` [rad]."""
        q = np.asarray(q, dtype=float)
        return q[..., self.idx_m], self.sigma * q[..., self.idx_n]

    def lengths(self, q) -> np.ndarray:
        """Cable lengths ``(m N,)`` for configuration ``q``, [m], joint by joint."""
        tm, tn = self.joint_angles(q)
        return joint_cable_lengths(tm, tn, self.drive).reshape(-1)

    def jacobian(self, q) -> np.ndarray:
        """``(m N, nq)`` Jacobian ``dL/dq`` [m/rad] (zero columns for the platform)."""
        tm, tn = self.joint_angles(q)
        Jj = joint_cable_jacobian(tm, tn, self.drive)  # (N, m, 2)
        m = self.drive.cables_per_joint
        J = np.zeros((self.n_cables, self.nq))
        for k in range(self.n_joints):
            rows = slice(k * m, (k + 1) * m)
            J[rows, self.idx_m[k]] = Jj[k, :, 0]
            J[rows, self.idx_n[k]] = self.sigma[k] * Jj[k, :, 1]
        return J

    def lengths_batch(self, qs) -> np.ndarray:
        """Cable lengths ``(M, m N)`` for many configurations ``(M, nq)`` [m]."""
        tm, tn = self.joint_angles(np.atleast_2d(qs))
        out = joint_cable_lengths(tm, tn, self.drive)
        return out.reshape(out.shape[0], -1)

    def jacobian_batch(self, qs) -> np.ndarray:
        """Jacobians ``(M, m N, nq)`` for many configurations ``(M, nq)`` [m/rad]."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        tm, tn = self.joint_angles(qs)
        Jj = joint_cable_jacobian(tm, tn, self.drive)  # (M, N, m, 2)
        m = self.drive.cables_per_joint
        J = np.zeros((len(qs), self.n_cables, self.nq))
        for k in range(self.n_joints):
            rows = slice(k * m, (k + 1) * m)
            J[:, rows, self.idx_m[k]] = Jj[:, k, :, 0]
            J[:, rows, self.idx_n[k]] = self.sigma[k] * Jj[:, k, :, 1]
        return J

    def inverse(self, lengths, q0=None, *, tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """Joint angles from cable lengths by Gauss-Newton, joint by joint.

        Parameters
        ----------
        lengths : (m N,) array_like
            Cable lengths [m].
        q0 : (nq,) array_like, optional
            Initial guess (also supplies the platform coordinates); default zero.
        tol : float
            Stop when the length residual is below ``tol`` [m].
        max_iter : int
            Iteration cap.

        Returns
        -------
        (nq,) array
            The configuration.

        Raises
        ------
        BadInputError
            If the lengths are not finite or have the wrong size, or no joint angles
            reproduce them within 1e-9 m.
        """
        target = np.asarray(lengths, dtype=float).reshape(-1)
        if target.shape != (self.n_cables,) or not np.all(np.isfinite(target)):
            raise BadInputError(f"cable lengths must be {self.n_cables} finite values")
        q = np.zeros(self.nq) if q0 is None else np.array(q0, dtype=float)
        m = self.drive.cables_per_joint
        tm, tn = self.joint_angles(q)
        x = np.stack([tm, tn], axis=-1)  # (N, 2)
        tgt = target.reshape(self.n_joints, m)
        for _ in range(max_iter):
            res = joint_cable_lengths(x[:, 0], x[:, 1], self.drive) - tgt  # (N, m)
            if np.max(np.abs(res)) < tol:
                break
            J = joint_cable_jacobian(x[:, 0], x[:, 1], self.drive)  # (N, m, 2)
            JtJ = np.einsum("nmi,nmj->nij", J, J) + 1e-12 * np.eye(2)
            Jtr = np.einsum("nmi,nm->ni", J, res)
            x = x - np.linalg.solve(JtJ, Jtr[..., None])[..., 0]
        res = joint_cable_lengths(x[:, 0], x[:, 1], self.drive) - tgt
        if np.max(np.abs(res)) > 1e-9:
            k = int(np.argmax(np.max(np.abs(res), axis=1)))
            raise BadInputError(
                f"no joint angles reproduce the cable lengths of joint {k + 1} "
                f"(residual {np.max(np.abs(res[k])):.3g} m)"
            )
        q[self.idx_m] = x[:, 0]
        q[self.idx_n] = self.sigma * x[:, 1]
        return q
