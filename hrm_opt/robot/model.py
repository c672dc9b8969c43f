"""The hyper-redundant manipulator: a Pinocchio model whose structure is discovered.

:class:`HRM` loads any URDF that is a serial chain of universal joints (optionally on
a 2-DOF mobile platform) and discovers from the model itself how many universal
joints it has, their link lengths, the link radius, the joint limits and the bend
limits. Nothing assumes the paper's 8-joint default: a 6- or 12-joint arm loads the
same way. URDFs that are not such a chain raise :class:`UnsupportedModelError` with
one line naming what is wrong.

Vocabulary
----------
node
    A joint centre ``P_k`` of universal joint ``k`` (``P_0`` at the base); the last node
    ``P_N`` is the tip frame. Nodes are what the paper's geometric methods work with.
bend
    The deflection angle of a universal joint: the angle between the directions of
    the two links it connects, ``arccos(cos a cos b)`` for joint angles ``(a, b)``.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from hrm_opt.exceptions import BadInputError, UnsupportedModelError

__all__ = ["HRM", "UniversalJoint", "JointLimitError", "LimitViolation", "rotation_about"]

log = logging.getLogger(__name__)

_TOL = 1e-9

_REVOLUTE = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}
_PRISMATIC = {"JointModelPX": (1, 0, 0), "JointModelPY": (0, 1, 0), "JointModelPZ": (0, 0, 1)}


def _joint_axis(jmodel) -> tuple[str, np.ndarray] | None:
    """Return ``("revolute"|"prismatic", unit axis in the joint frame)`` or None."""
    name = jmodel.shortname()
    if name in _REVOLUTE:
        return "revolute", np.array(_REVOLUTE[name], dtype=float)
    if name in _PRISMATIC:
        return "prismatic", np.array(_PRISMATIC[name], dtype=float)
    if name == "JointModelRevoluteUnaligned":
        return "revolute", np.array(jmodel.axis, dtype=float).reshape(3)
    if name == "JointModelPrismaticUnaligned":
        return "prismatic", np.array(jmodel.axis, dtype=float).reshape(3)
    return None


class _NativeStderr:
    """Capture what native libraries (urdfdom) write to file descriptor 2."""

    def __enter__(self):
        self.text = ""
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
        except (OSError, ValueError):
            self._saved = None
            return self
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        os.dup2(self._tmp.fileno(), 2)
        return self

    def __exit__(self, *exc):
        if self._saved is None:
            return False
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode("utf-8", "replace")
        self._tmp.close()
        return False


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``(M, 3, 3)`` rotations about one unit ``axis`` by ``angles`` (M,) [rad]."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angles)[:, None, None]
    c = np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    return pin.exp3(np.asarray(axis, dtype=float) * float(angle))


@dataclass(frozen=True)
class UniversalJoint:
    """One universal joint discovered in the model.

    Attributes
    ----------
    index : int
        0-based index of the universal joint along the chain.
    q_index : tuple of int
        Indices of its two revolute axes in the configuration vector.
    joint_ids : tuple of int
        Pinocchio joint ids of the two axes.
    names : tuple of str
        Joint names of the two axes.
    axis_first, axis_second : (3,) array
        Unit axes. ``axis_first`` in the first joint's frame, ``axis_second`` expressed
        in the first joint's frame too (after the fixed placement between them).
    link_direction : (3,) array
        Unit direction of the outgoing link at zero angles, in the first joint's frame.
    link_length : float
        Distance to the next joint centre (or the tip), [m].
    lower, upper : (2,) array
        Position limits of the two axes, [rad].
    max_bend : float
        Bend limit, [rad]: the cone inscribed in the box of axis limits,
        ``min(|lower|, |upper|)`` over both axes, unless overridden.
    """

    index: int
    q_index: tuple[int, int]
    joint_ids: tuple[int, int]
    names: tuple[str, str]
    axis_first: np.ndarray
    axis_second: np.ndarray
    link_direction: np.ndarray
    link_length: float
    lower: np.ndarray
    upper: np.ndarray
    max_bend: float

    @property
    def orientation_sign(self) -> float:
        """``+1`` if ``(axis_second, link_direction, axis_first)`` is right-handed, else -1."""
        return float(np.sign(np.cross(self.axis_second, self.link_direction) @ self.axis_first))


@dataclass(frozen=True)
class LimitViolation:
    """A joint whose angle or bend exceeds its limit.

    Attributes
    ----------
    joint : str
        Name of the joint (or of the universal joint for a bend, e.g. ``"u3"``).
    kind : str
        ``"position"`` for an axis limit, ``"bend"`` for the bend cone.
    value, limit : float
        The angle and the limit it exceeds, [rad] (or [m] for a prismatic joint).
    """

    joint: str
    kind: str
    value: float
    limit: float

    def __str__(self) -> str:
        if self.kind == "bend" or self.joint.startswith(("u", "base_yaw")):
            return (
                f"{self.joint} {self.kind} {math.degrees(self.value):.2f} deg exceeds "
                f"{math.degrees(self.limit):.2f} deg"
            )
        return f"{self.joint} {self.kind} {self.value:.4g} exceeds {self.limit:.4g}"


class JointLimitError(BadInputError):
    """A node chain or configuration violates joint or bend limits.

    Attributes
    ----------
    violations : list of LimitViolation
    q : (nq,) array
        The unclipped configuration that was computed.
    """

    def __init__(self, violations: list[LimitViolation], q: np.ndarray):
        self.violations = violations
        self.q = q
        shown = "; ".join(str(v) for v in violations[:4])
        more = f" (and {len(violations) - 4} more)" if len(violations) > 4 else ""
        super().__init__(f"node chain violates joint limits: {shown}{more}")


class HRM:
    """A hyper-redundant manipulator loaded from a URDF through Pinocchio.

    Parameters
    ----------
    model : pinocchio.Model
        The kinematic model (a serial chain of universal joints, optionally preceded by
        a prismatic ``base_travel`` and a revolute ``base_yaw`` joint).
    collision_model : pinocchio.GeometryModel, optional
        The URDF's collision geometry; used for the link radius and by the certifier.
    tip_frame : str
        Name of the tip frame. Default ``"tip"``.
    link_radius : float, optional
        Link radius ``d_w`` [m]; discovered from the collision cylinders if omitted.
    source : str, optional
        Where the model came from (for messages).

    Raises
    ------
    UnsupportedModelError
        If the model is not a chain of universal joints.
    """

    def __init__(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel | None = None,
        *,
        tip_frame: str = "tip",
        link_radius: float | None = None,
        source: str | None = None,
    ):
        self.model = model
        self.data = model.createData()
        self.collision_model = collision_model
        self.source = source or model.name
        self.tip_frame = tip_frame
        self._discover(tip_frame)
        self.link_radius = (
            float(link_radius) if link_radius is not None else self._discover_radius()
        )
        if not (math.isfinite(self.link_radius) and self.link_radius > 0):
            raise UnsupportedModelError(
                f"link radius must be positive, got {self.link_radius}", source=self.source
            )

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        base_position=(0.0, 0.0, 0.0),
        base_yaw: float = 0.0,
        tip_frame: str = "tip",
        link_radius: float | None = None,
    ) -> HRM:
        """Load a URDF file.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        base_position : (3,) array_like
            World position of the arm's base (the platform origin when there is one), [m].
        base_yaw : float
            World yaw of the base about ``z``, [rad].
        tip_frame : str
            Name of the tip frame.
        link_radius : float, optional
            Override of the link radius, [m].

        Raises
        ------
        BadInputError
            If the file is missing or is not valid URDF.
        UnsupportedModelError
            If the URDF is not a chain of universal joints.
        """
        path = Path(path)
        if not path.is_file():
            raise BadInputError("URDF file not found", source=str(path))
        with _NativeStderr() as native:
            try:
                model = pin.buildModelFromUrdf(str(path))
                collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION)
                error = None
            except (RuntimeError, ValueError) as exc:
                error = exc
        if error is not None:
            detail = native.text.strip().splitlines()[:1] or str(error).strip().splitlines()[:1]
            why = detail[0].strip() if detail else type(error).__name__
            raise BadInputError(f"not a valid URDF ({why})", source=str(path)) from None
        base = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, float(base_yaw)), np.asarray(base_position))
        if model.njoints > 1:
            model.jointPlacements[1] = base * model.jointPlacements[1]
        for i in range(len(model.frames)):
            frame = model.frames[i]
            if frame.parentJoint == 0 and frame.name != "universe":
                frame.placement = base * frame.placement
                model.frames[i] = frame
        objects = collision.geometryObjects
        for i in range(len(objects)):
            geom = objects[i]
            if geom.parentJoint == 0:
                geom.placement = base * geom.placement
        robot = cls(
            model, collision, tip_frame=tip_frame, link_radius=link_radius, source=str(path)
        )
        if link_radius is not None:
            robot._set_collision_radius(float(link_radius))
        return robot

    def _set_collision_radius(self, radius: float) -> None:
        """Give the arm's cylinder and sphere collision shapes the radius ``radius`` [m]."""
        import coal

        arm_joints = {jid for uj in self.joints for jid in uj.joint_ids}
        objects = self.collision_model.geometryObjects
        for i in range(len(objects)):
            geom = objects[i]  # indexing returns a reference
            if geom.parentJoint not in arm_joints:
                continue
            shape = geom.geometry
            if isinstance(shape, coal.Cylinder):
                geom.geometry = coal.Cylinder(radius, 2.0 * shape.halfLength)
            elif isinstance(shape, coal.Sphere):
                geom.geometry = coal.Sphere(radius)

    def _fail(self, message: str) -> UnsupportedModelError:
        return UnsupportedModelError(
            f"not a chain of universal joints: {message}", source=self.source
        )

    def _discover(self, tip_frame: str) -> None:
        model = self.model
        joints = []
        for jid in range(1, model.njoints):
            kind = _joint_axis(model.joints[jid])
            name = model.names[jid]
            if kind is None:
                raise self._fail(
                    f"joint '{name}' is of type {model.joints[jid].shortname()}; "
                    "only revolute and prismatic joints are supported"
                )
            if model.parents[jid] != jid - 1:
                raise self._fail(f"joint '{name}' branches off the chain")
            if model.joints[jid].nq != 1:
                raise self._fail(f"joint '{name}' has {model.joints[jid].nq} coordinates")
            joints.append((jid, name, *kind))
        if not joints:
            raise self._fail("the model has no joints")

        # optional platform: prismatic travel then revolute yaw about the vertical
        self.has_platform = joints[0][2] == "prismatic"
        start = 0
        if self.has_platform:
            if len(joints) < 2 or joints[1][2] != "revolute":
                raise self._fail("a prismatic base joint must be followed by a revolute yaw joint")
            yaw_axis = model.jointPlacements[joints[1][0]].rotation @ joints[1][3]
            if abs(abs(yaw_axis[2]) - 1.0) > 1e-9:
                raise self._fail(f"platform joint '{joints[1][1]}' does not turn about z")
            start = 2
        arm = joints[start:]
        if any(j[2] != "revolute" for j in arm):
            bad = next(j for j in arm if j[2] != "revolute")
            raise self._fail(f"joint '{bad[1]}' of the arm is not revolute")
        if len(arm) % 2 != 0 or not arm:
            raise self._fail(
                f"the arm has {len(arm)} revolute joints; a chain of universal joints has an "
                "even number"
            )
        if not model.existFrame(tip_frame):
            raise self._fail(f"no tip frame named '{tip_frame}'")
        tip_id = model.getFrameId(tip_frame)
        if model.frames[tip_id].parentJoint != arm[-1][0]:
            raise self._fail(f"tip frame '{tip_frame}' is not attached to the last joint")

        ujs = []
        lower = model.lowerPositionLimit
        upper = model.upperPositionLimit
        for k in range(len(arm) // 2):
            (j1, n1, _, a1), (j2, n2, _, a2) = arm[2 * k], arm[2 * k + 1]
            pl2 = model.jointPlacements[j2]
            if np.linalg.norm(pl2.translation) > 1e-9:
                raise self._fail(
                    f"joints '{n1}' and '{n2}' do not form a universal joint: their axes are "
                    f"{np.linalg.norm(pl2.translation):.4g} m apart"
                )
            b = pl2.rotation @ a2
            if abs(a1 @ b) > 1e-9:
                raise self._fail(
                    f"joints '{n1}' and '{n2}' do not form a universal joint: axes are not "
                    "perpendicular"
                )
            if k + 1 < len(arm) // 2:
                nxt = model.jointPlacements[arm[2 * k + 2][0]]
            else:
                nxt = model.frames[tip_id].placement
            e = pl2.rotation @ nxt.translation
            length = float(np.linalg.norm(e))
            if length < 1e-6:
                raise self._fail(f"link after joint '{n2}' has zero length")
            e = e / length
            if abs(e @ a1) > 1e-9 or abs(e @ b) > 1e-9:
                raise self._fail(
                    f"link after joint '{n2}' is not perpendicular to both axes of the "
                    "universal joint"
                )
            iq1, iq2 = model.joints[j1].idx_q, model.joints[j2].idx_q
            lo = np.array([lower[iq1], lower[iq2]])
            hi = np.array([upper[iq1], upper[iq2]])
            if not (
                np.all(np.isfinite(lo))
                and np.all(np.isfinite(hi))
                and np.all(lo < 0)
                and np.all(hi > 0)
            ):
                raise self._fail(
                    f"universal joint {k + 1} ('{n1}', '{n2}') needs finite limits around zero"
                )
            ujs.append(
                UniversalJoint(
                    index=k,
                    q_index=(iq1, iq2),
                    joint_ids=(j1, j2),
                    names=(n1, n2),
                    axis_first=a1,
                    axis_second=b,
                    link_direction=e,
                    link_length=length,
                    lower=lo,
                    upper=hi,
                    max_bend=float(min(np.min(np.abs(lo)), np.min(np.abs(hi)))),
                )
            )
        self.joints: tuple[UniversalJoint, ...] = tuple(ujs)
        self.tip_frame_id = tip_id
        self.platform_joint_ids = (joints[0][0], joints[1][0]) if self.has_platform else ()
        self.arm_q_indices = np.array([i for uj in ujs for i in uj.q_index], dtype=int)
        self.node_joint_ids = [uj.joint_ids[0] for uj in ujs]

    def _discover_radius(self) -> float:
        radii = []
        if self.collision_model is not None:
            arm_joints = {jid for uj in self.joints for jid in uj.joint_ids}
            for geom in self.collision_model.geometryObjects:
                shape = geom.geometry
                if geom.parentJoint in arm_joints and hasattr(shape, "radius"):
                    radii.append(float(shape.radius))
        if not radii:
            raise self._fail(
                "no cylinder/sphere collision geometry on the arm links to read the link "
                "radius from (give link_radius explicitly)"
            )
        if max(radii) - min(radii) > 1e-9:
            log.info(
                "links of %s have radii %s; using the largest", self.source, sorted(set(radii))
            )
        return max(radii)

    # --------------------------------------------------------------- structure
    @property
    def n_joints(self) -> int:
        """Number of universal joints ``N``."""
        return len(self.joints)

    @property
    def nq(self) -> int:
        """Size of the configuration vector (``2N``, plus 2 with the platform)."""
        return self.model.nq

    @property
    def link_lengths(self) -> np.ndarray:
        """``(N,)`` distances between consecutive nodes, [m]."""
        return np.array([uj.link_length for uj in self.joints])

    @property
    def link_length(self) -> float:
        """The common link length ``L_D`` [m] (raises if the links differ)."""
        lengths = self.link_lengths
        if np.ptp(lengths) > 1e-9:
            raise UnsupportedModelError(
                "links have different lengths; use link_lengths", source=self.source
            )
        return float(lengths[0])

    @property
    def arm_length(self) -> float:
        """Sum of the link lengths, [m]."""
        return float(self.link_lengths.sum())

    @property
    def max_bend(self) -> np.ndarray:
        """``(N,)`` bend limits of the universal joints, [rad]."""
        return np.array([uj.max_bend for uj in self.joints])

    @property
    def lower_limits(self) -> np.ndarray:
        """``(nq,)`` lower position limits ([rad], [m] for the travel)."""
        return self.model.lowerPositionLimit.copy()

    @property
    def upper_limits(self) -> np.ndarray:
        """``(nq,)`` upper position limits ([rad], [m] for the travel)."""
        return self.model.upperPositionLimit.copy()

    @property
    def velocity_limits(self) -> np.ndarray:
        """``(nq,)`` velocity limits ([rad/s], [m/s] for the travel)."""
        return self.model.velocityLimit.copy()

    @property
    def joint_names(self) -> list[str]:
        """Names of the configuration coordinates, in ``q`` order."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def with_max_bend(self, max_bend) -> HRM:
        """Copy of the robot with other bend limits.

        Parameters
        ----------
        max_bend : float or (N,) array_like
            Bend limits [rad]; must not exceed what the axis limits allow.
        """
        values = np.broadcast_to(np.asarray(max_bend, dtype=float), (self.n_joints,))
        other = HRM.__new__(HRM)
        other.__dict__.update(self.__dict__)
        other.data = self.model.createData()
        joints = []
        for uj, mb in zip(self.joints, values, strict=True):
            if not (math.isfinite(mb) and 0 < mb < math.pi / 2):
                raise BadInputError(f"max bend must be in (0, 90) deg, got {math.degrees(mb):.3g}")
            joints.append(
                UniversalJoint(**{**uj.__dict__, "max_bend": float(min(mb, uj.max_bend))})
            )
        other.joints = tuple(joints)
        other.__dict__.pop("casadi", None)
        other.__dict__.pop("poe", None)
        return other

    # --------------------------------------------------------------- configurations
    def neutral(self) -> np.ndarray:
        """The zero configuration (straight arm, base at its origin)."""
        return pin.neutral(self.model)

    def random_configuration(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """A random configuration with arm angles uniform in ``scale`` times the limits.

        The universal-joint angles are drawn inside the bend cone, so the result is
        within limits. The platform coordinates are uniform in their limits.
        """
        q = np.zeros(self.nq)
        if self.has_platform:
            for jid in self.platform_joint_ids:
                iq = self.model.joints[jid].idx_q
                lo, hi = self.model.lowerPositionLimit[iq], self.model.upperPositionLimit[iq]
                q[iq] = rng.uniform(lo, hi)
        for uj in self.joints:
            lim = scale * uj.max_bend / math.sqrt(2.0)
            q[list(uj.q_index)] = rng.uniform(-lim, lim, size=2)
        return q

    def check_configuration(self, q) -> np.ndarray:
        """Validate shape and finiteness of ``q``; return it as a float array."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise BadInputError(f"configuration must have shape ({self.nq},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise BadInputError("configuration contains NaN or inf")
        return q

    def bend_angles(self, q) -> np.ndarray:
        """``(N,)`` bend angle of every universal joint for configuration ``q``, [rad]."""
        q = np.asarray(q, dtype=float)
        out = np.empty(self.n_joints)
        for uj in self.joints:
            a, b = q[uj.q_index[0]], q[uj.q_index[1]]
            out[uj.index] = math.acos(max(-1.0, min(1.0, math.cos(a) * math.cos(b))))
        return out

    def limit_violations(self, q, tol: float = 1e-9) -> list[LimitViolation]:
        """Every axis-limit and bend-limit violation of configuration ``q``."""
        q = np.asarray(q, dtype=float)
        out: list[LimitViolation] = []
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        for j, name in enumerate(self.joint_names):
            if q[j] < lo[j] - tol:
                out.append(LimitViolation(name, "position", float(q[j]), float(lo[j])))
            elif q[j] > hi[j] + tol:
                out.append(LimitViolation(name, "position", float(q[j]), float(hi[j])))
        for uj, bend in zip(self.joints, self.bend_angles(q), strict=True):
            if bend > uj.max_bend + tol:
                out.append(LimitViolation(f"u{uj.index + 1}", "bend", float(bend), uj.max_bend))
        return out

    # --------------------------------------------------------------- kinematics
    def forward(self, q) -> pin.Data:
        """Run Pinocchio's forward kinematics (joints and frames); return the data."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self.data

    def nodes(self, q) -> np.ndarray:
        """Joint centres ``P_0 .. P_N`` for configuration ``q``.

        Parameters
        ----------
        q : (nq,) array_like
            Configuration ([rad]; [m] for the platform travel).

        Returns
        -------
        (N+1, 3) array
            World positions of the universal-joint centres and the tip, [m].
        """
        data = self.forward(q)
        out = np.empty((self.n_joints + 1, 3))
        for k, jid in enumerate(self.node_joint_ids):
            out[k] = data.oMi[jid].translation
        out[-1] = data.oMf[self.tip_frame_id].translation
        return out

    def tip_pose(self, q) -> pin.SE3:
        """World pose of the tip frame (a copy)."""
        return pin.SE3(self.forward(q).oMf[self.tip_frame_id])

    def frame_jacobian(self, q, frame: str | None = None) -> np.ndarray:
        """``(6, nq)`` Pinocchio frame Jacobian in ``LOCAL_WORLD_ALIGNED`` (linear; angular)."""
        q = np.asarray(q, dtype=float)
        fid = self.tip_frame_id if frame is None else self.model.getFrameId(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)

    def base_placement(self, q=None) -> pin.SE3:
        """World placement of the first universal joint's parent frame (arm base)."""
        q = self.neutral() if q is None else np.asarray(q, dtype=float)
        data = self.forward(q)
        jid = self.joints[0].joint_ids[0]
        return pin.SE3(data.oMi[self.model.parents[jid]] * self.model.jointPlacements[jid])

    @cached_property
    def poe(self):
        """The product-of-exponentials kinematics (numpy) of this model."""
        from hrm_opt.robot.kinematics import POEKinematics

        return POEKinematics(self.model, self.tip_frame)

    @cached_property
    def casadi(self):
        """The CasADi symbolic kinematics of this model (built once, cached)."""
        from hrm_opt.robot.kinematics import CasadiKinematics

        return CasadiKinematics(self)

    # --------------------------------------------------------------- inverse
    def q_from_nodes(self, nodes, *, yaw: float = 0.0, strict: bool = True, tol: float = 1e-6):
        """Configuration whose joint centres are the given nodes.

        Each link direction expressed in the frame of the previous link gives the two
        angles of its universal joint (closed form). With the platform, the travel is
        the distance of ``P_0`` along the base heading; the yaw cannot be recovered from
        the nodes (it turns about the same vertical line as the first universal joint's
        ``z`` axis), so it is an input.

        Parameters
        ----------
        nodes : (N+1, 3) array_like
            Joint centres ``P_0 .. P_N`` in the world, [m].
        yaw : float
            Platform yaw [rad] (ignored without a platform).
        strict : bool
            If True, raise :class:`JointLimitError` when an angle or a bend exceeds its
            limit; otherwise return the unclipped configuration.
        tol : float
            Tolerance on link lengths and on ``P_0`` [m].

        Returns
        -------
        (nq,) array
            The configuration, never clipped.

        Raises
        ------
        BadInputError
            If a link length does not match the model or ``P_0`` is off the base.
        JointLimitError
            If ``strict`` and a limit is exceeded.
        """
        P = np.asarray(nodes, dtype=float)
        if P.shape != (self.n_joints + 1, 3):
            raise BadInputError(f"nodes must have shape ({self.n_joints + 1}, 3), got {P.shape}")
        q = self.q_from_nodes_batch(P[None], yaw=yaw, tol=tol)[0]
        if strict:
            violations = self.limit_violations(q)
            if violations:
                raise JointLimitError(violations, q)
        return q

    def q_from_nodes_batch(self, nodes, *, yaw: float = 0.0, tol: float = 1e-6) -> np.ndarray:
        """Vectorised :meth:`q_from_nodes` for many node chains (never clipped, no limit check).

        Parameters
        ----------
        nodes : (M, N+1, 3) array_like
            ``M`` node chains, world [m].
        yaw : float
            Platform yaw [rad], the same for all chains.
        tol : float
            Tolerance on link lengths and on ``P_0`` [m].

        Returns
        -------
        (M, nq) array
        """
        P = np.asarray(nodes, dtype=float)
        if P.ndim != 3 or P.shape[1:] != (self.n_joints + 1, 3):
            raise BadInputError(f"nodes must have shape (M, {self.n_joints + 1}, 3), got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise BadInputError("nodes contain NaN or inf")
        M = len(P)
        model = self.model
        q = np.tile(self.neutral(), (M, 1))
        if self.has_platform:
            jt, jy = self.platform_joint_ids
            origin = model.jointPlacements[jt]
            _, axis = _joint_axis(model.joints[jt])
            heading = origin.rotation @ axis
            rel = P[:, 0] - (
                origin.translation + origin.rotation @ model.jointPlacements[jy].translation
            )
            travel = rel @ heading
            off = np.linalg.norm(rel - travel[:, None] * heading, axis=1)
            if np.any(off > tol):
                raise BadInputError(
                    f"node P_0 is {off.max():.3g} m off the platform's line of travel"
                )
            q[:, model.joints[jt].idx_q] = travel
            q[:, model.joints[jy].idx_q] = yaw
        base = self.base_placement(q[0])
        if self.has_platform:
            base_pos = base.translation + (travel - travel[0])[:, None] * heading
        else:
            base_pos = np.tile(base.translation, (M, 1))
        gap = np.linalg.norm(base_pos - P[:, 0], axis=1)
        if np.any(gap > tol):
            raise BadInputError(f"node P_0 is {gap.max():.3g} m from the arm base")
        R = np.tile(base.rotation, (M, 1, 1))
        for uj in self.joints:
            d = P[:, uj.index + 1] - P[:, uj.index]
            length = np.linalg.norm(d, axis=1)
            bad = np.abs(length - uj.link_length) > tol
            if np.any(bad):
                raise BadInputError(
                    f"link {uj.index + 1} is {length[bad][0]:.6g} m long, the model says "
                    f"{uj.link_length:.6g} m"
                )
            dl = np.einsum("mji,mj->mi", R, d / length[:, None])  # R^T d
            A, E = uj.axis_first, uj.link_direction
            along = dl @ A
            perp = dl - along[:, None] * A
            theta2 = np.arctan2(uj.orientation_sign * along, np.linalg.norm(perp, axis=1))
            theta1 = np.arctan2(dl @ np.cross(A, E), dl @ E)
            q[:, uj.q_index[0]] = theta1
            q[:, uj.q_index[1]] = theta2
            R = R @ _rotations(A, theta1) @ _rotations(uj.axis_second, theta2)
            R = R @ model.jointPlacements[uj.joint_ids[1]].rotation
            if uj.index + 1 < self.n_joints:
                nxt = self.joints[uj.index + 1]
                R = R @ model.jointPlacements[nxt.joint_ids[0]].rotation
        return q

    # --------------------------------------------------------------- summary
    def info(self) -> dict:
        """A JSON-ready summary: DOF, link length/radius, limits, tip at zero."""
        lengths = self.link_lengths
        return {
            "source": self.source,
            "name": self.model.name,
            "dof": self.nq,
            "universal_joints": self.n_joints,
            "platform": self.has_platform,
            "link_length_m": float(lengths[0]) if np.ptp(lengths) < 1e-9 else lengths.tolist(),
            "link_radius_m": self.link_radius,
            "arm_length_m": self.arm_length,
            "max_bend_deg": [round(math.degrees(b), 6) for b in self.max_bend],
            "joint_limits": {
                name: [float(lo), float(hi)]
                for name, lo, hi in zip(
                    self.joint_names, self.lower_limits, self.upper_limits, strict=True
                )
            },
            "tip_at_zero_m": self.tip_pose(self.neutral()).translation.tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"HRM({self.model.name!r}, joints={self.n_joints}, nq={self.nq}, "
            f"L_D={self.link_lengths.mean():.4g} m, d_w={self.link_radius:.4g} m, "
            f"platform={self.has_platform})"
        )
