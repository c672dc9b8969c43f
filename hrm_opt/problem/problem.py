"""Problem files (TOML) parsed into one validated :class:`Problem`.

A problem names the robot, the base pose, the obstacles, the task, method options
and limits. Lengths are in metres; angles only in fields whose name ends in ``_deg``.
Every malformed input raises :class:`~hrm_opt.exceptions.BadInputError` whose
message names the file, the field and what is wrong. The format is documented in
``problems/README.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrm_opt.constants import (
    CONFINED_REACH,
    GOAL_TOLERANCE,
    MAX_COORDINATE,
    MIN_LINK_SIZE,
    PLANNERS,
)
from hrm_opt.exceptions import BadInputError
from hrm_opt.geometry.obstacles import Box, Capsule, Cylinder, Mesh, Obstacle, Sphere
from hrm_opt.geometry.pointcloud import MIN_RESOLUTION, PointCloud, cloud_gap, load_points
from hrm_opt.geometry.scene import Scene
from hrm_opt.problem.shipped import shipped_data_path, shipped_problem_path, shipped_urdf_path
from hrm_opt.ranges import MAX_MARGIN, MAX_TIME_LIMIT, SEED_MAX
from hrm_opt.robot.model import HRM

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "Problem",
    "TraverseTask",
    "ScanTask",
    "ReachTask",
    "ReferenceSpec",
    "Limits",
    "load_problem",
    "parse_problem",
]

_MISSING = object()

#: Largest length, wavelength or amplitude of a sine reference [m]: its samples are
#: ``L_D / 40`` apart, so a longer one only fills memory.
MAX_SINE_LENGTH = 100.0

#: Largest speed or acceleration of ``[limits]`` (SI units: rad/s, m/s, rad/s^2, m/s^2).
MAX_RATE = 1000.0


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (URDF convention), angles [rad]."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class Fields:
    """Typed, validated access to one TOML table, naming the field in every error.

    Parameters
    ----------
    data : dict
        The table.
    source : str
        File name for messages.
    prefix : str
        Dotted path of the table (``""`` at the top).
    """

    def __init__(self, data: dict, source: str, prefix: str = ""):
        if not isinstance(data, dict):
            raise BadInputError("must be a table", source=source, field=prefix or "<root>")
        self.data = data
        self.source = source
        self.prefix = prefix
        self.used: set[str] = set()

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, message: str) -> BadInputError:
        return BadInputError(message, source=self.source, field=self.name(key))

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=_MISSING):
        self.used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise self.error(key, "is required but missing")
            return default
        return self.data[key]

    def table(self, key: str, default=_MISSING) -> Fields | None:
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {type(value).__name__}")
        return Fields(value, self.source, self.name(key))

    def tables(self, key: str) -> list[Fields]:
        value = self.raw(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "must be an array of tables ([[...]])")
        return [Fields(v, self.source, f"{self.name(key)}[{i}]") for i, v in enumerate(value)]

    def string(self, key: str, default=_MISSING, choices=None) -> str:
        value = self.raw(key, default)
        if value is None:
            return value
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"unknown value {value!r}; valid: {', '.join(choices)}")
        return value

    def number(self, key: str, default=_MISSING, *, positive=False, nonneg=False, lo=None, hi=None):
        value = self.raw(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, got {value!r}")
        if nonneg and value < 0:
            raise self.error(key, f"must not be negative, got {value!r}")
        if lo is not None and value < lo:
            raise self.error(key, f"must be >= {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise self.error(key, f"must be <= {hi}, got {value!r}")
        return value

    def integer(self, key: str, default=_MISSING, *, lo=None, hi=None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            raise self.error(key, f"must be >= {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise self.error(key, f"must be <= {hi}, got {value!r}")
        return int(value)

    def boolean(self, key: str, default=_MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def vector(
        self, key: str, n: int = 3, default=_MISSING, *, nonzero=False, limit=MAX_COORDINATE
    ) -> np.ndarray:
        """``n`` finite numbers, each at most ``limit`` in magnitude (default
        :data:`~hrm_opt.constants.MAX_COORDINATE`)."""
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, list | tuple) or len(value) != n:
            raise self.error(key, f"must be a list of {n} numbers, got {value!r}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            raise self.error(key, f"must be a list of {n} numbers, got {value!r}")
        arr = np.array(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.error(key, f"must be finite, got {value!r}")
        if np.abs(arr).max() > limit:
            raise self.error(key, f"each value must be within +-{limit:g}, got {value!r}")
        if nonzero and np.abs(arr).max() < 1e-9:
            raise self.error(key, "must not be the zero vector")
        return arr

    def points(self, key: str, min_count: int = 1) -> np.ndarray:
        value = self.raw(key)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.error(key, f"must be a list of at least {min_count} [x, y, z] points")
        out = []
        for i, p in enumerate(value):
            if (
                not isinstance(p, list)
                or len(p) != 3
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
            ):
                raise self.error(f"{key}[{i}]", f"must be [x, y, z], got {p!r}")
            out.append(p)
        arr = np.array(out, dtype=float)
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
            raise self.error(f"{key}[{bad}]", "must be finite (NaN or inf found)")
        far = np.flatnonzero(np.abs(arr).max(axis=1) > MAX_COORDINATE)
        if len(far):
            raise self.error(
                f"{key}[{far[0]}]",
                f"each coordinate must be within +-{MAX_COORDINATE:g} m, got {out[far[0]]!r}",
            )
        return arr

    def check_unknown(self, allowed=None) -> None:
        """Reject keys that were never read (typos), listing the valid ones."""
        allowed = set(allowed or ()) | self.used
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise self.error(
                unknown[0], f"unknown field; valid fields here: {', '.join(sorted(allowed))}"
            )


# ---------------------------------------------------------------- task types
@dataclass(frozen=True)
class ReferenceSpec:
    """How the rough tip reference of a traverse is obtained.

    Attributes
    ----------
    kind : str
        ``"waypoints"``, ``"sine"`` or ``"planner"``.
    points : (m, 3) array or None
        Waypoints [m] (``waypoints``), starting anywhere; the reference runs from the
        arm's tip at zero configuration through them to the goal.
    amplitude, wavelength, phase_deg, length : float
        Sine parameters (eq. (17)): ``y = A sin(2 pi s / wavelength + phase)`` along the
        base heading from the tip, over ``length`` [m] of heading.
    planner : str
        OMPL planner name for ``planner`` (``rrtconnect``, ``rrtstar``, ``prm``...).
    time_limit : float
        Planning time limit [s].
    seed : int
        Random seed of the planner.
    """

    kind: str
    points: np.ndarray | None = None
    amplitude: float = 0.0
    wavelength: float = 1.0
    phase_deg: float = 0.0
    length: float = 1.0
    planner: str = "rrtconnect"
    time_limit: float = 2.0
    seed: int = 0
    range: float | None = None


@dataclass(frozen=True)
class TraverseTask:
    """Pass through the confined space: bring the tip to ``goal``.

    Attributes
    ----------
    goal : (3,) array
        Goal point of the tip, world [m].
    goal_tolerance : float
        Accepted tip error at the goal [m].
    reference : ReferenceSpec
    """

    goal: np.ndarray
    goal_tolerance: float
    reference: ReferenceSpec
    kind: str = "traverse"


@dataclass(frozen=True)
class ScanTask:
    """Scan a blade with a fixed base: the tip follows a scan path, camera on the surface.

    Attributes
    ----------
    target : str
        Name of the mesh obstacle that is scanned.
    spec : dict
        The ``[task.scan]`` table (mode and spacing parameters, see
        :func:`hrm_opt.problem.scanpath.scan_from_spec`).
    path : ScanPath
        Camera positions [m] and unit axes along the scan.
    initial : (nq,) array
        Configuration before the first scan point [rad] (default: straight arm).
    confined_joints : int
        Number of proximal universal joints in the confined region (from the obstacle
        layout unless given).
    lambda_confined, lambda_work : float
        Regional weights ``lambda`` of eq. (16): each joint's bend is limited to
        ``lambda * theta_hat`` of its region. Defaults 0.5 and 1.0.
    position_tolerance : float
        Accepted tip position error at every scan point [m]. Default 1e-3.
    axis_tolerance_deg : float
        Accepted camera-axis error [deg]. Default 2.
    orientation : bool
        Hold the camera axis (the last link's direction) along the scan path's axis.
        Default True.
    on_failure : str
        ``"continue"`` (default: report the failed point and go on) or ``"stop"``.
    """

    target: str
    spec: dict
    path: Any
    initial: np.ndarray
    confined_joints: int
    lambda_confined: float = 0.5
    lambda_work: float = 1.0
    position_tolerance: float = 1e-3
    axis_tolerance_deg: float = 2.0
    orientation: bool = True
    on_failure: str = "continue"
    kind: str = "scan"

    def bend_limits(self, robot) -> np.ndarray:
        """Per-joint bend limits ``lambda theta_hat`` of eq. (16) [rad]."""
        lam = np.where(
            np.arange(robot.n_joints) < self.confined_joints, self.lambda_confined, self.lambda_work
        )
        return lam * np.asarray(robot.max_bend, dtype=float)


@dataclass(frozen=True)
class ReachTask:
    """Reach a list of tip targets with the base where it is (collision-free IK).

    Each target is solved on its own (``sequence = false``: from ``start``) or in order,
    each from the previous solution with the least joint change (``sequence = true``).
    A robot with a platform keeps it at ``start``.

    Attributes
    ----------
    targets : (n, 3) array
        Tip targets, world frame [m].
    axes : (n, 3) array or None
        Unit camera/tool direction (the last link's direction) per target, or None
        (position only).
    tolerance : float
        Accepted tip error [m]. Default 1e-3.
    axis_tolerance_deg : float
        Accepted axis error [deg]. Default 5.
    margin : float
        Clearance every configuration keeps from every obstacle [m], by the certifier.
        Default 5e-3.
    start : (nq,) array
        Configuration the solves start from [rad] (``"zero"``: the straight arm); it may
        be in collision.
    sequence : bool
        Solve the targets in order, each from the previous solution, and certify the
        straight joint moves between consecutive configurations. Default False.
    infeasible : tuple of str
        Per target, why it cannot be reached whatever the method (inside an obstacle,
        closer to one than ``margin``, beyond the arm's length), ``""`` when nothing
        rules it out; found on loading, before any solve.
    """

    targets: np.ndarray
    axes: np.ndarray | None
    start: np.ndarray
    tolerance: float = 1e-3
    axis_tolerance_deg: float = 5.0
    margin: float = 5e-3
    sequence: bool = False
    infeasible: tuple = ()
    kind: str = "reach"

    @property
    def orientation(self) -> bool:
        """True when the targets carry an axis."""
        return self.axes is not None

    def __len__(self) -> int:
        return len(self.targets)


@dataclass(frozen=True)
class Limits:
    """Limits for time parametrisation (SI units; ``None`` means "from the model").

    Attributes
    ----------
    joint_velocity : float or None
        Arm joint speed [rad/s]; default from the URDF.
    joint_acceleration : float
        Arm joint acceleration [rad/s^2]. Default 2.0.
    platform_speed : float
        Platform top speed [m/s]. Default 0.8 (Table IV).
    platform_acceleration : float
        [m/s^2]. Default 0.5.
    yaw_rate, yaw_acceleration : float
        [rad/s], [rad/s^2]. Defaults 1.0, 1.0.
    """

    joint_velocity: float | None = None
    joint_acceleration: float = 2.0
    platform_speed: float = 0.8
    platform_acceleration: float = 0.5
    yaw_rate: float = 1.0
    yaw_acceleration: float = 1.0


@dataclass
class Problem:
    """A validated planning problem.

    Attributes
    ----------
    name : str
    robot : HRM
        The robot at its base pose.
    scene : Scene
    task : TraverseTask, ScanTask or ReachTask
    methods : dict
        Per-method option tables (``[methods.<name>]``), validated by each method.
    limits : Limits
    drive : dict
        Cable-drive overrides (``[drive]``) for :class:`~hrm_opt.robot.cable.CableDrive`.
    source : str
        The file it was read from (or ``"<string>"``).
    text : str
        The file's content (for hashing and provenance).
    files : dict
        SHA-256 of every referenced file's content: ``"urdf"`` and ``"mesh:<obstacle>"``.
    events : tuple of SceneEvent
        Scene changes a sensor reveals as the base advances (``[[events]]``), by
        ``at_travel``; traverses only. Planners see :attr:`scene` (what is known at the
        start); the certifier checks each part of a motion against the scene valid then
        (:meth:`scene_at`).
    """

    name: str
    robot: HRM
    scene: Scene
    task: Any
    methods: dict = field(default_factory=dict)
    limits: Limits = field(default_factory=Limits)
    drive: dict = field(default_factory=dict)
    source: str = "<string>"
    text: str = ""
    base_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_yaw: float = 0.0
    description: str = ""
    files: dict = field(default_factory=dict)
    events: tuple = ()

    def known_from_start(self) -> Problem:
        """The same problem with its final scene (every event applied) known from the
        start and no events: what a plan with full knowledge solves. Its text (and
        :attr:`content_hash`) says so."""
        if not self.events:
            return self
        return dataclasses.replace(
            self,
            scene=self.scene_at(math.inf),
            events=(),
            text=self.text + "\n# (every [[events]] known from the start)\n",
        )

    def scene_at(self, travel: float) -> Scene:
        """The scene once the base has travelled ``travel`` [m]: :attr:`scene` with every
        event at or before it applied, in order."""
        obstacles = {o.name: o for o in self.scene.obstacles}
        for e in self.events:
            if e.at_travel > travel:
                break
            if e.action == "remove":
                obstacles.pop(e.name)
            else:
                obstacles[e.name] = e.obstacle
        return Scene(list(obstacles.values()))

    @property
    def content_hash(self) -> str:
        """SHA-256 of the problem text and the contents of every file it references
        (URDF, meshes; :attr:`files`), so editing a mesh changes the id while moving the
        repository does not."""
        h = hashlib.sha256(self.text.encode())
        for name in sorted(self.files):
            h.update(f"\n{name}:{self.files[name]}".encode())
        return h.hexdigest()

    @property
    def heading(self) -> np.ndarray:
        """Unit vector of the base heading in the world."""
        return np.array([math.cos(self.base_yaw), math.sin(self.base_yaw), 0.0])

    def method_options(self, method: str) -> dict:
        """The ``[methods.<method>]`` table (empty if absent)."""
        return dict(self.methods.get(method, {}))

    def summary(self) -> dict:
        return {
            "name": self.name,
            "source": self.source,
            "robot": self.robot.source,
            "obstacles": len(self.scene),
            "task": self.task.kind,
        }


# ---------------------------------------------------------------- parsing
def _resolve(path_text: str, base: Path | None, kind: str) -> Path:
    """A file a problem names: relative to the problem file, then to the working folder,
    then among the shipped data (``kind``: ``"urdf"`` - by file name, so ``hrm18`` and
    ``models/urdf/hrm18.urdf`` both find the shipped model - or ``"mesh"``)."""
    p = Path(path_text)
    if p.is_absolute():
        return p
    candidates = ([base / p] if base is not None else []) + [Path.cwd() / p]
    for c in candidates:
        if c.is_file():
            return c
    shipped = shipped_urdf_path(p) if kind == "urdf" else shipped_data_path(p)
    return shipped if shipped is not None else candidates[0]


def _obstacle(f: Fields, index: int, base: Path | None, link_radius: float = math.inf) -> Obstacle:
    kinds = ("cylinder", "box", "sphere", "capsule", "mesh", "points")
    kind = f.string("type", choices=kinds)
    name = f.string("name", f"{kind}_{index}")
    try:
        if kind == "sphere":
            obs = Sphere.make(
                name, f.vector("center"), f.number("radius", positive=True, hi=MAX_COORDINATE)
            )
        elif kind in ("cylinder", "capsule"):
            cls = Cylinder if kind == "cylinder" else Capsule
            obs = cls.make(
                name,
                f.vector("center"),
                f.vector("axis", nonzero=True),
                f.number("radius", positive=True, hi=MAX_COORDINATE),
                f.number("length", positive=True, hi=MAX_COORDINATE),
            )
        elif kind == "box":
            rpy = np.radians(f.vector("rpy_deg", default=[0.0, 0.0, 0.0], limit=360.0))
            size = f.vector("size")
            if np.any(size <= 0):
                raise f.error("size", f"must be positive, got {size.tolist()}")
            obs = Box.make(name, f.vector("center"), size, rpy_matrix(*rpy))
        elif kind == "points":
            obs = _points(f, name, base, link_radius)
        else:
            rpy = np.radians(f.vector("rpy_deg", default=[0.0, 0.0, 0.0], limit=360.0))
            file = _resolve(f.string("file"), base, "mesh")
            if not file.is_file():
                raise f.error("file", f"mesh file not found: {file}")
            obs = Mesh.from_file(
                name,
                file,
                position=f.vector("position", default=[0.0, 0.0, 0.0]),
                rotation=rpy_matrix(*rpy),
                scale=f.number("scale", 1.0, positive=True, hi=1000.0),
                convex=f.boolean("convex", False),
            )
    except BadInputError as exc:
        if exc.source == f.source:  # already names the file and the field
            raise
        field = f"{f.prefix}.{exc.field}" if exc.field else f.prefix
        raise BadInputError(exc.reason, source=f.source, field=field) from None
    f.check_unknown()
    return obs


#: simulated scans made in this process, by mesh content and sensor settings
_SCANS: dict = {}


def _points(f: Fields, name: str, base: Path | None, link_radius: float) -> PointCloud:
    """A ``type = "points"`` obstacle: a cloud from ``file``, or what a simulated sensor
    (``[obstacles.sensor]``) sees of a mesh file; the octree ``resolution`` in
    ``(0, link radius]``."""
    res = f.number("resolution", lo=MIN_RESOLUTION, hi=MAX_COORDINATE)
    if res > link_radius:
        raise f.error(
            "resolution",
            f"must not exceed the link radius {1e3 * link_radius:.1f} mm, got {1e3 * res:.1f} mm",
        )
    rpy = np.radians(f.vector("rpy_deg", default=[0.0, 0.0, 0.0], limit=360.0))
    position = f.vector("position", default=[0.0, 0.0, 0.0])
    sf = f.table("sensor", None)
    if (sf is None) == (not f.has("file")):
        raise f.error("file", "give a point cloud `file` or a `[sensor]` table, not both")
    if sf is None:
        file = _resolve(f.string("file"), base, "mesh")
        pts = load_points(file)
        return PointCloud.make(name, pts, res, f.number("noise", 0.0, nonneg=True, hi=0.1),
                               position, rpy_matrix(*rpy), source=str(file))  # fmt: skip
    from hrm_opt.problem.sensor import sense_surface

    mesh_file = _resolve(sf.string("mesh"), base, "mesh")
    if not mesh_file.is_file():
        raise sf.error("mesh", f"mesh file not found: {mesh_file}")
    try:
        # placed as a mesh obstacle would be; the sensor sees it in the world
        mesh = Mesh.from_file(
            f"{name}_truth",
            mesh_file,
            position=position,
            rotation=rpy_matrix(*rpy),
            scale=sf.number("scale", 1.0, positive=True, hi=1000.0),
        )
    except BadInputError as exc:
        raise sf.error("mesh", exc.reason) from None
    noise = sf.number("noise", 0.0, nonneg=True, hi=0.1)
    settings = {
        "spacing": sf.number("spacing", lo=0.001, hi=1.0),
        "noise": noise,
        "dropout": sf.number("dropout", 0.0, nonneg=True, hi=0.99),
        "viewpoint": sf.vector("viewpoint") if sf.has("viewpoint") else None,
        "max_range": sf.number("max_range", MAX_COORDINATE, positive=True, hi=MAX_COORDINATE),
        "seed": sf.integer("seed", 0, lo=0),
    }
    sf.check_unknown()
    key = (mesh.content_key, tuple((k, None if v is None else np.asarray(v).tobytes())
                                   for k, v in settings.items()))  # fmt: skip
    scan = _SCANS.get(key)
    if scan is None:  # a scan is seconds of ray casting: once per mesh and settings
        try:
            cloud, truth = sense_surface(*mesh.triangles(), **settings)
        except BadInputError as exc:
            raise sf.error(exc.field or "spacing", exc.reason) from None
        cloud.setflags(write=False)
        scan = _SCANS[key] = (cloud, cloud_gap(cloud, truth))
        while len(_SCANS) > 16:
            _SCANS.pop(next(iter(_SCANS)))
    return PointCloud.make(name, scan[0], res, noise, source=str(mesh_file), gap=scan[1])


def _reference(f: Fields) -> ReferenceSpec:
    kind = f.string("kind", choices=("waypoints", "sine", "planner"))
    if kind == "waypoints":
        spec = ReferenceSpec(kind, points=f.points("points"))
    elif kind == "sine":
        spec = ReferenceSpec(
            kind,
            amplitude=f.number("amplitude", lo=-MAX_SINE_LENGTH, hi=MAX_SINE_LENGTH),
            wavelength=f.number("wavelength", positive=True, hi=MAX_SINE_LENGTH),
            phase_deg=f.number("phase_deg", 0.0, lo=-360.0, hi=360.0),
            length=f.number("length", positive=True, hi=MAX_SINE_LENGTH),
        )
    else:
        spec = ReferenceSpec(
            kind,
            planner=f.string("planner", PLANNERS[0], choices=PLANNERS),
            time_limit=f.number("time_limit", 2.0, positive=True, hi=MAX_TIME_LIMIT),
            seed=f.integer("seed", 0, lo=0, hi=SEED_MAX),
            range=f.number("range", None, positive=True, hi=10.0),
        )
    f.check_unknown()
    return spec


def _limits(f: Fields | None) -> Limits:
    if f is None:
        return Limits()
    d = Limits()
    hi = MAX_RATE
    out = Limits(
        joint_velocity=f.number("joint_velocity", None, positive=True, hi=hi),
        joint_acceleration=f.number(
            "joint_acceleration", d.joint_acceleration, positive=True, hi=hi
        ),
        platform_speed=f.number("platform_speed", d.platform_speed, positive=True, hi=hi),
        platform_acceleration=f.number(
            "platform_acceleration", d.platform_acceleration, positive=True, hi=hi
        ),
        yaw_rate=f.number("yaw_rate", d.yaw_rate, positive=True, hi=hi),
        yaw_acceleration=f.number("yaw_acceleration", d.yaw_acceleration, positive=True, hi=hi),
    )
    f.check_unknown()
    return out


def parse_problem(text: str, source: str = "<string>", base_dir: Path | None = None) -> Problem:
    """Parse and validate a problem from TOML text.

    Parameters
    ----------
    text : str
        TOML content.
    source : str
        Name of the file, for messages.
    base_dir : Path, optional
        Folder relative paths are resolved against (besides the repository root).

    Raises
    ------
    BadInputError
        Naming the file, the field and what is wrong.
    """
    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark, as some editors write
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInputError(f"not valid TOML ({exc})", source=source) from None
    top = Fields(data, source)
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")

    # robot
    rf = top.table("robot")
    urdf_text = rf.string("urdf")
    urdf = _resolve(urdf_text, base_dir, "urdf")
    if not urdf.is_file():
        raise rf.error("urdf", f"URDF file not found: {urdf_text}")
    link_radius = rf.number("link_radius", None, positive=True, lo=MIN_LINK_SIZE, hi=1.0)
    max_bend = rf.raw("max_bend_deg", None)
    rf.check_unknown()

    bf = top.table("base", {})
    base_position = bf.vector("position", default=[0.0, 0.0, 0.0])
    base_yaw = math.radians(bf.number("yaw_deg", 0.0, lo=-360.0, hi=360.0))
    bf.check_unknown()

    try:
        robot = HRM.from_urdf(
            urdf, base_position=base_position, base_yaw=base_yaw, link_radius=link_radius
        )
    except BadInputError as exc:
        raise BadInputError(f"{exc}", source=source, field="robot.urdf") from None
    if max_bend is not None:
        if isinstance(max_bend, int | float) and not isinstance(max_bend, bool):
            values = [float(max_bend)] * robot.n_joints
        elif isinstance(max_bend, list) and len(max_bend) == robot.n_joints:
            values = max_bend
        else:
            raise rf.error(
                "max_bend_deg", f"must be a number or a list of {robot.n_joints} numbers"
            )
        if not all(
            isinstance(v, int | float) and not isinstance(v, bool) and 0 < v < 90 for v in values
        ):
            raise rf.error("max_bend_deg", f"values must be in (0, 90) deg, got {max_bend!r}")
        robot = robot.with_max_bend(np.radians(np.array(values, dtype=float)))

    # scene
    obstacle_tables = top.tables("obstacles")
    obstacles = [
        _obstacle(o, i, base_dir, robot.link_radius) for i, o in enumerate(obstacle_tables)
    ]
    try:
        scene = Scene(obstacles)
    except BadInputError as exc:
        raise BadInputError(exc.reason, source=source, field="obstacles") from None

    # task
    tf = top.table("task")
    kind = tf.string("kind", choices=("traverse", "scan", "reach"))
    if kind == "scan":
        task = _scan_task(tf, robot, scene)
    elif kind == "reach":
        task = _reach_task(tf, robot, scene, base_dir)
    else:
        goal = tf.vector("goal")
        tol = tf.number("goal_tolerance", GOAL_TOLERANCE, positive=True, hi=0.5)
        ref = _reference(tf.table("reference"))
        tf.check_unknown()
        task = TraverseTask(goal=goal, goal_tolerance=tol, reference=ref)
        _check_goal(tf, task, robot, scene, base_position, base_yaw)

    methods_f = top.table("methods", {})
    methods = {}
    for key in list(methods_f.data):
        methods[key] = dict(methods_f.table(key).data)

    events = _events(top, obstacle_tables, scene, task, robot, base_dir)
    limits = _limits(top.table("limits", None))
    drive = dict(top.table("drive", {}).data)
    if drive:
        from hrm_opt.robot.cable import CableDrive

        try:
            CableDrive(**drive)
        except TypeError as exc:
            raise BadInputError(f"{exc}", source=source, field="drive") from None
        except BadInputError as exc:
            raise BadInputError(exc.reason, source=source, field=f"drive.{exc.field}") from None
    top.check_unknown()
    referenced = [("urdf", urdf)] + [
        (f"mesh:{o.name}", Path(o.source)) for o in scene.obstacles if getattr(o, "source", None)
    ]
    files = {key: hashlib.sha256(p.read_bytes()).hexdigest() for key, p in referenced}
    return Problem(
        name=name,
        robot=robot,
        scene=scene,
        task=task,
        methods=methods,
        limits=limits,
        drive=drive,
        source=source,
        text=text,
        base_position=base_position,
        base_yaw=base_yaw,
        description=description,
        files=files,
        events=events,
    )


@dataclass(frozen=True)
class SceneEvent:
    """A change of the scene a sensor reveals when the base has travelled ``at_travel``.

    Attributes
    ----------
    at_travel : float
        Base travel ``d_B`` at which it is known [m].
    action : {"add", "move", "remove"}
    name : str
        The obstacle it concerns.
    obstacle : Obstacle or None
        The obstacle from then on (``add``, ``move``: the old one with the fields given
        replaced); None for ``remove``.
    """

    at_travel: float
    action: str
    name: str
    obstacle: Obstacle | None = None


def _events(top: Fields, tables: list, scene: Scene, task, robot: HRM, base) -> tuple:
    """The ``[[events]]`` of a traverse, checked against the scene, in travel order."""
    events = top.tables("events")
    if not events:
        return ()
    if getattr(task, "kind", "") != "traverse":
        raise top.error("events", "scene events need a traverse task (base travel)")
    tip = robot.nodes(robot.neutral())[-1]
    least = float(np.linalg.norm(task.goal - tip))  # the least travel any path needs
    raw = {o.name: tables[k].data for k, o in enumerate(scene.obstacles)}  # by name, as it stands
    out = []
    timed = sorted(
        (
            (ef.number("at_travel", nonneg=True, hi=MAX_COORDINATE), i, ef)
            for i, ef in enumerate(events)
        ),
        key=lambda e: (e[0], e[1]),
    )  # applied in travel order, whatever the file's order
    for d, i, ef in timed:
        if d >= least:
            raise ef.error(
                "at_travel",
                f"{d:.3f} m is past the goal: every path reaches it within "
                f"{least:.3f} m of base travel (the tip's straight distance to the goal)",
            )
        action = ef.string("action", choices=("add", "move", "remove"))
        of = ef.table("obstacle")
        name = of.string("name")
        obstacle = None
        if action == "add":
            if name in raw:
                raise of.error("name", f"an obstacle named {name!r} exists already")
            obstacle = _obstacle(of, len(raw), base, robot.link_radius)
            raw[name] = of.data
        elif name not in raw:
            valid = ", ".join(sorted(raw)) or "none"
            raise of.error("name", f"no obstacle named {name!r} (known then: {valid})")
        elif action == "move":  # the table as it stands with the fields given replaced
            merged = {**raw[name], **of.data}
            obstacle = _obstacle(Fields(merged, of.source, of.prefix), i, base, robot.link_radius)
            raw[name] = merged
        else:
            of.check_unknown(["name"])
            raw.pop(name)
        ef.check_unknown()
        out.append(SceneEvent(d, action, name, obstacle))
    return tuple(out)


def _scan_task(tf: Fields, robot: HRM, scene: Scene) -> ScanTask:
    """The ``kind = "scan"`` task: a scan path over a mesh obstacle (see :class:`ScanTask`)."""
    from hrm_opt.problem.scanpath import scan_from_spec

    target = tf.string("target")
    names = [o.name for o in scene.obstacles]
    if target not in names:
        raise tf.error("target", f"no obstacle named {target!r} (obstacles: {', '.join(names)})")
    mesh = scene.obstacles[names.index(target)]
    sf = tf.table("scan")
    spec = dict(sf.data)
    vertices, faces = mesh.triangles()
    try:
        path = scan_from_spec(spec, vertices, faces)
        path.validate(sf.source)
    except BadInputError as exc:
        key = exc.field if exc.field and exc.field.isidentifier() else ""
        field = f"task.scan.{key}" if key else "task.scan"
        raise BadInputError(exc.reason, source=sf.source, field=field) from None
    except ValueError as exc:
        raise BadInputError(str(exc), source=sf.source, field="task.scan") from None
    if robot.has_platform:
        raise tf.error("kind", "scan problems need a fixed-base model (e.g. hrm16.urdf)")
    if tf.raw("initial", None) is None:
        initial = np.zeros(robot.nq)
    else:
        initial = tf.vector("initial", robot.nq, limit=2 * math.pi)
    lam_c = tf.number("lambda_confined", 0.5, positive=True, hi=1.0)
    lam_w = tf.number("lambda_work", 1.0, positive=True, hi=1.0)
    n_conf = tf.integer("confined_joints", -1, lo=-1, hi=10_000)
    if n_conf > robot.n_joints:
        raise tf.error("confined_joints", f"at most {robot.n_joints}, got {n_conf}")
    if n_conf < 0:
        n_conf = _confined_joints(robot, scene, initial, target)
    task = ScanTask(
        target=target,
        spec=spec,
        path=path,
        initial=initial,
        confined_joints=n_conf,
        lambda_confined=lam_c,
        lambda_work=lam_w,
        position_tolerance=tf.number("position_tolerance", 1e-3, positive=True, hi=0.1),
        axis_tolerance_deg=tf.number("axis_tolerance_deg", 2.0, positive=True, hi=90.0),
        orientation=tf.boolean("orientation", True),
        on_failure=tf.string("on_failure", "continue", choices=("continue", "stop")),
    )
    tf.check_unknown()
    return task


def _reach_task(tf: Fields, robot: HRM, scene: Scene, base: Path | None) -> ReachTask:
    """The ``kind = "reach"`` task (see :class:`ReachTask`)."""
    if tf.has("targets") == tf.has("targets_file"):
        raise tf.error("targets", "give exactly one of targets = [[x, y, z], ...] and targets_file")
    axes = None
    if tf.has("targets"):
        targets = tf.points("targets")
        if tf.has("axes"):
            axes = tf.points("axes")
            if len(axes) != len(targets):
                raise tf.error("axes", f"must hold one axis per target ({len(targets)})")
    else:
        targets, axes = _targets_file(tf, base)
        if tf.has("axes"):
            raise tf.error("axes", "give the axes as columns 4-6 of targets_file")
    if axes is not None:
        norm = np.linalg.norm(axes, axis=1)
        zero = np.flatnonzero(norm < 1e-9)
        if len(zero):
            where = "axes" if tf.has("axes") else "targets_file"
            raise tf.error(f"{where}[{zero[0]}]", "an axis of zero length")
        axes = axes / norm[:, None]
    start_raw = tf.raw("start", "zero")
    if isinstance(start_raw, str):
        if start_raw != "zero":
            raise tf.error("start", f'must be "zero" or a list of {robot.nq} joint values')
        start = robot.neutral()
    else:
        start = tf.vector("start", robot.nq, limit=2 * math.pi)
        bad = robot.limit_violations(start, tol=1e-9)
        if bad:
            raise tf.error("start", f"outside the joint limits: {bad[0]}")
    margin = tf.number("margin", 5e-3, nonneg=True, hi=MAX_MARGIN)
    task = ReachTask(
        targets=targets,
        axes=axes,
        start=start,
        tolerance=tf.number("tolerance", 1e-3, positive=True, hi=0.1),
        axis_tolerance_deg=tf.number("axis_tolerance_deg", 5.0, positive=True, hi=90.0),
        margin=margin,
        sequence=tf.boolean("sequence", False),
        infeasible=screen_targets(robot, scene, targets, margin, start),
    )
    tf.check_unknown()
    return task


def _targets_file(tf: Fields, base: Path | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Targets (and axes) from a CSV file: 3 columns ``x, y, z`` [m] or 6 with the axis;
    ``#`` comments, blank lines and one header line are skipped."""
    name = tf.string("targets_file")
    path = Path(name)
    if not path.is_absolute():
        path = (base / path) if base is not None else Path.cwd() / path
    if not path.is_file():
        raise tf.error("targets_file", f"file not found: {path}")
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise tf.error("targets_file", f"cannot read {path} ({exc})") from None
    rows, header = [], False
    for no, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        try:
            row = [float(c) for c in cells]
        except ValueError:
            if not rows and not header:
                header = True  # one header line before the numbers
                continue
            raise tf.error("targets_file", f"line {no}: not numbers: {text!r}") from None
        if len(row) not in (3, 6):
            raise tf.error("targets_file", f"line {no}: 3 or 6 columns expected, got {len(row)}")
        if rows and len(row) != len(rows[0]):
            raise tf.error(
                "targets_file", f"line {no}: {len(row)} columns, line 1 had {len(rows[0])}"
            )
        if not all(math.isfinite(v) for v in row):
            raise tf.error("targets_file", f"line {no}: must be finite (NaN or inf found)")
        if max(abs(v) for v in row[:3]) > MAX_COORDINATE:
            raise tf.error(
                "targets_file", f"line {no}: each coordinate within +-{MAX_COORDINATE:g} m"
            )
        rows.append(row)
    if not rows:
        raise tf.error("targets_file", f"no targets in {path}")
    arr = np.array(rows, dtype=float)
    return arr[:, :3], (arr[:, 3:] if arr.shape[1] == 6 else None)


def screen_targets(robot: HRM, scene: Scene, targets, margin: float, start=None) -> tuple:
    """Why each tip target is unreachable whatever the method, before any solve.

    A target is ruled out when it lies inside an obstacle, closer to one than ``margin``
    (the tip is on the robot, so its clearance is at most that distance), or farther
    from the first joint than the arm is long.

    Parameters
    ----------
    robot : HRM
    scene : Scene
    targets : (n, 3) array
        [m].
    margin : float
        Required clearance [m].
    start : (nq,) array, optional
        Configuration that places the first joint (default: the straight arm).

    Returns
    -------
    tuple of str
        One reason per target, ``""`` when nothing rules it out.
    """
    targets = np.asarray(targets, dtype=float)
    q = robot.neutral() if start is None else np.asarray(start, dtype=float)
    p0 = robot.nodes(q)[0]
    out = []
    dists = (
        np.array([o.signed_distance(targets) for o in scene.obstacles])
        if len(scene)
        else np.zeros((0, len(targets)))
    )
    for k, p in enumerate(targets):
        reach = float(np.linalg.norm(p - p0))
        reason = ""
        if len(dists):
            j = int(np.argmin(dists[:, k]))
            d, name = float(dists[j, k]), scene.obstacles[j].name
            if d < 0:
                reason = f"inside obstacle '{name}' ({-d * 1000:.1f} mm deep)"
            elif d < margin:
                reason = (
                    f"{d * 1000:.1f} mm from obstacle '{name}', closer than the margin "
                    f"({margin * 1000:.1f} mm)"
                )
        if not reason and reach > robot.arm_length + 1e-9:
            reason = (
                f"out of reach: {reach:.3f} m from the first joint, the arm is "
                f"{robot.arm_length:.3f} m long"
            )
        out.append(reason)
    return tuple(out)


def _confined_joints(
    robot: HRM, scene: Scene, q, target: str, reach: float = CONFINED_REACH
) -> int:
    """Leading joints whose centres lie within ``reach`` [m] of a link-radius-grown obstacle
    other than the scanned one (the confined region of eq. (16), from the obstacle layout)."""
    others = [o for o in scene.obstacles if o.name != target]
    if not others:
        return 0
    nodes = robot.nodes(q)[: robot.n_joints]  # joint j at node P_{j-1}
    d = np.min([o.signed_distance(nodes) for o in others], axis=0) - robot.link_radius
    confined = np.flatnonzero(d < reach)
    return int(confined.max() + 1) if len(confined) else 0


def _check_goal(tf: Fields, task, robot: HRM, scene: Scene, base_position, base_yaw) -> None:
    goal = task.goal
    if len(scene):
        dists = [o.signed_distance(goal[None])[0] for o in scene]
        i = int(np.argmin(dists))
        if dists[i] < 0:
            raise tf.error("goal", f"lies inside obstacle '{scene.obstacles[i].name}'")
        if dists[i] < robot.link_radius:
            raise tf.error(
                "goal",
                f"is {dists[i] * 1000:.1f} mm from obstacle '{scene.obstacles[i].name}', closer "
                f"than the link radius ({robot.link_radius * 1000:.1f} mm): the tip cannot get "
                "there",
            )
    gap, (lo, hi) = _reach_gap(robot, goal, base_position, base_yaw)
    if gap > robot.arm_length + 1e-9:
        raise tf.error(
            "goal",
            f"out of reach: {gap:.3f} m from the nearest base position, the arm is "
            f"{robot.arm_length:.3f} m long (base travel {lo:.2f}..{hi:.2f} m)",
        )
    tip = robot.nodes(robot.neutral())[-1]
    at_tip = float(np.linalg.norm(goal - tip))
    if at_tip <= task.goal_tolerance:
        raise tf.error(
            "goal",
            f"is where the tip starts ({at_tip * 1000:.1f} mm from it, within the goal "
            f"tolerance of {task.goal_tolerance * 1000:.1f} mm): nothing to traverse",
        )
    ref = task.reference
    if ref.kind == "waypoints":
        for i, p in enumerate(ref.points):
            gap, _ = _reach_gap(robot, p, base_position, base_yaw)
            if gap > robot.arm_length + 1e-9:
                raise tf.error(
                    f"reference.points[{i}]",
                    f"out of reach: {gap:.3f} m from the nearest base position, the arm is "
                    f"{robot.arm_length:.3f} m long (base travel {lo:.2f}..{hi:.2f} m)",
                )


def _reach_gap(robot: HRM, point, base_position, base_yaw) -> tuple[float, tuple[float, float]]:
    """Distance of a point from the nearest base position the platform can travel to [m],
    and that travel range ``(lo, hi)`` [m] (``(0, 0)`` for a fixed base)."""
    heading = np.array([math.cos(base_yaw), math.sin(base_yaw), 0.0])
    if robot.has_platform:
        jt = robot.platform_joint_ids[0]
        iq = robot.model.joints[jt].idx_q
        lo, hi = robot.model.lowerPositionLimit[iq], robot.model.upperPositionLimit[iq]
    else:
        lo = hi = 0.0
    rel = np.asarray(point, dtype=float) - base_position
    t = float(np.clip(rel @ heading, lo, hi))
    return float(np.linalg.norm(rel - t * heading)), (float(lo), float(hi))


def load_problem(path: str | Path) -> Problem:
    """Load and validate a problem file, or a shipped problem by name.

    Parameters
    ----------
    path : str or Path
        A TOML file, or the name of a shipped problem (``"paper_cylinders"``; see
        :func:`hrm_opt.problem.shipped.shipped_problems`) when no such file exists.

    Raises
    ------
    BadInputError
        If the file is missing, unreadable or malformed (message names the field).
    """
    path = Path(path)
    if not path.is_file():
        shipped = shipped_problem_path(str(path))
        if shipped is None:
            raise BadInputError(
                "problem file not found (nor a shipped problem's name; `hrm-opt problems` "
                "lists them)",
                source=str(path),
            )
        path = shipped
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInputError(f"cannot read file ({exc})", source=str(path)) from None
    return parse_problem(text, source=str(path), base_dir=path.parent)


def dumps_problem_summary(problem: Problem) -> str:
    """JSON summary of a problem (for logs)."""
    return json.dumps(problem.summary())
