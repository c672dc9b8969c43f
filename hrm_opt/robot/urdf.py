"""URDF generator for hyper-redundant manipulators made of universal joints.

Each universal joint is two revolute joints with perpendicular axes that intersect
at the joint centre, ordered as in Table II of the source paper: ``(z, y)`` at the
base, then ``(y, z)`` at ``L_D``, ``(z, y)`` at ``2 L_D`` and so on. Consecutive joint
centres are ``L_D`` apart along the link's local ``x`` axis; the tip frame ``tip`` sits
``L_D`` beyond the last joint centre, i.e. at ``N L_D`` at the zero configuration.

Each link's collision geometry is a cylinder of radius ``d_w`` between the two joint
centres plus a sphere of radius ``d_w`` at its distal joint centre (the first link
also carries one at the base), so the chain of links is a chain of capsules - the
shape the 3DSE of the paper sweeps. URDF has no capsule element, hence the pair.

With ``platform`` the arm sits on a 2-DOF mobile platform: ``base_travel`` (prismatic
along the platform's initial heading, ``x``) followed by ``base_yaw`` (revolute about
the vertical axis through the arm's base joint centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from hrm_opt._files import atomic_write_text
from hrm_opt.constants import MAX_LINK_SIZE, MIN_LINK_SIZE
from hrm_opt.ranges import check_ranges, option

__all__ = [
    "HRMSpec",
    "PlatformSpec",
    "hrm_urdf",
    "DEFAULT_MODELS",
    "write_default_models",
]

_AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


@dataclass(frozen=True)
class PlatformSpec:
    """The 2-DOF mobile platform carrying the arm.

    Attributes
    ----------
    travel_min, travel_max : float
        Range of ``base_travel`` along the initial heading, [m]. Default 0 .. 3 m.
    travel_speed : float
        Top speed of the platform, [m/s]. Default 0.8 (Table IV of the paper).
    yaw_limit : float
        Yaw range is ``[-yaw_limit, yaw_limit]``, [rad]. Default pi.
    yaw_rate : float
        Top yaw rate, [rad/s]. Default 1.0.
    size : tuple of float
        Platform body (length, width, height), [m]. Default (0.726, 0.617, 0.273).
    front_gap : float
        Gap between the arm's base joint centre and the platform's front face, [m].
    """

    travel_min: float = 0.0
    travel_max: float = 3.0
    travel_speed: float = 0.8
    yaw_limit: float = math.pi
    yaw_rate: float = 1.0
    size: tuple[float, float, float] = (0.726, 0.617, 0.273)
    front_gap: float = 0.06


@dataclass(frozen=True)
class HRMSpec:
    """Parameters of a generated hyper-redundant manipulator.

    Attributes
    ----------
    name : str
        Robot name written into the URDF.
    n_joints : int
        Number of universal joints ``N`` (2 DOF each). Default 8 (the paper's prototype);
        range [1, 200].
    link_length : float
        Distance ``L_D`` between consecutive joint centres, [m]. Default 0.1285; range
        [0.0001, 10] m.
    link_radius : float
        Link radius ``d_w``, [m]. Default 0.05 (the arm is 100 mm in diameter); range
        [0.0001, 10] m.
    joint_limit_deg : float
        Symmetric limit of every revolute axis, [deg]. Default 60; range (0, 90) deg.
    joint_velocity : float
        Velocity limit of every revolute axis, [rad/s]. Default 1.0; range (0, 1000] rad/s.
    joint_effort : float
        Effort limit of every revolute axis, [N m]. Default 10; range (0, 1e+06] N m.
    link_mass : float
        Mass of one link, [kg]. Default 0.6; range (0, 10000] kg.
    platform : PlatformSpec or None
        The mobile platform; ``None`` for a fixed-base arm.
    """

    name: str = option("hrm16")
    n_joints: int = option(8, ge=1, le=200)
    link_length: float = option(0.1285, ge=MIN_LINK_SIZE, le=MAX_LINK_SIZE, unit="m")
    link_radius: float = option(0.05, ge=MIN_LINK_SIZE, le=MAX_LINK_SIZE, unit="m")
    joint_limit_deg: float = option(60.0, gt=0.0, lt=90.0, unit="deg")
    joint_velocity: float = option(1.0, gt=0.0, le=1000.0, unit="rad/s")
    joint_effort: float = option(10.0, gt=0.0, le=1e6, unit="N m")
    link_mass: float = option(0.6, gt=0.0, le=1e4, unit="kg")
    platform: PlatformSpec | None = field(default=None)

    def __post_init__(self) -> None:
        check_ranges(self)


def _f(x: float) -> str:
    """Format a float reproducibly for the URDF."""
    return f"{x:.10g}"


def _origin(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> str:
    return (
        f'<origin xyz="{_f(xyz[0])} {_f(xyz[1])} {_f(xyz[2])}" '
        f'rpy="{_f(rpy[0])} {_f(rpy[1])} {_f(rpy[2])}"/>'
    )


def _cylinder_inertia(mass: float, radius: float, length: float) -> str:
    # solid cylinder along x, centred at length/2
    ixx = 0.5 * mass * radius**2
    iyy = mass * (3 * radius**2 + length**2) / 12.0
    return (
        f"<inertial>{_origin((length / 2, 0, 0))}<mass value={quoteattr(_f(mass))}/>"
        f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(iyy)}"/>'
        "</inertial>"
    )


def _geometry_pair(tag: str, length: float, radius: float, spheres: list[float]) -> list[str]:
    out = [
        f"    <{tag}>{_origin((length / 2, 0, 0), (0, math.pi / 2, 0))}"
        f'<geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry></{tag}>'
    ]
    for x in spheres:
        out.append(
            f"    <{tag}>{_origin((x, 0, 0))}"
            f'<geometry><sphere radius="{_f(radius)}"/></geometry></{tag}>'
        )
    return out


def hrm_urdf(spec: HRMSpec | None = None) -> str:
    """Generate the URDF text of a hyper-redundant manipulator.

    Parameters
    ----------
    spec : HRMSpec, optional
        Robot parameters; defaults to the paper's 16-DOF prototype.

    Returns
    -------
    str
        The URDF document. Deterministic for a given ``spec``.
    """
    s = spec or HRMSpec()
    L, r = s.link_length, s.link_radius
    lim = math.radians(s.joint_limit_deg)
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by hrm_opt.robot.urdf.hrm_urdf; do not edit by hand. -->",
        "<!-- Chain of universal joints, axes ordered as Table II of the source paper. -->",
        f"<robot name={quoteattr(s.name)}>",
    ]
    if s.platform is not None:
        p = s.platform
        length, width, height = p.size
        lines += [
            '  <link name="world"/>',
            '  <link name="platform_carriage"/>',
            '  <joint name="base_travel" type="prismatic">',
            '    <parent link="world"/><child link="platform_carriage"/>',
            f'    {_origin()}<axis xyz="1 0 0"/>',
            f'    <limit lower="{_f(p.travel_min)}" upper="{_f(p.travel_max)}" '
            f'effort="200" velocity="{_f(p.travel_speed)}"/>',
            "  </joint>",
            '  <link name="base_link">',
            f'    <inertial>{_origin()}<mass value="60"/>'
            '<inertia ixx="2" ixy="0" ixz="0" iyy="3" iyz="0" izz="4"/></inertial>',
        ]
        box_c = (-(p.front_gap + length / 2), 0.0, -(r + 0.01 + height / 2))
        for tag in ("visual", "collision"):
            lines.append(
                f"    <{tag}>{_origin(box_c)}<geometry>"
                f'<box size="{_f(length)} {_f(width)} {_f(height)}"/></geometry></{tag}>'
            )
        lines += [
            "  </link>",
            '  <joint name="base_yaw" type="revolute">',
            '    <parent link="platform_carriage"/><child link="base_link"/>',
            f'    {_origin()}<axis xyz="0 0 1"/>',
            f'    <limit lower="{_f(-p.yaw_limit)}" upper="{_f(p.yaw_limit)}" '
            f'effort="200" velocity="{_f(p.yaw_rate)}"/>',
            "  </joint>",
        ]
    else:
        lines.append('  <link name="base_link"/>')

    parent = "base_link"
    for k in range(1, s.n_joints + 1):
        first, second = ("z", "y") if k % 2 == 1 else ("y", "z")
        offset = (0.0, 0.0, 0.0) if k == 1 else (L, 0.0, 0.0)
        cross = f"u{k}_cross"
        link = f"link_{k}"
        spheres = [0.0, L] if k == 1 else [L]
        lines += [
            f'  <link name="{cross}"/>',
            f'  <joint name="u{k}_{first}" type="revolute">',
            f'    <parent link="{parent}"/><child link="{cross}"/>',
            f'    {_origin(offset)}<axis xyz="{_AXES[first]}"/>',
            f'    <limit lower="{_f(-lim)}" upper="{_f(lim)}" effort="{_f(s.joint_effort)}" '
            f'velocity="{_f(s.joint_velocity)}"/>',
            "  </joint>",
            f'  <link name="{link}">',
            "    " + _cylinder_inertia(s.link_mass, r, L),
            *_geometry_pair("visual", L, r, spheres),
            *_geometry_pair("collision", L, r, spheres),
            "  </link>",
            f'  <joint name="u{k}_{second}" type="revolute">',
            f'    <parent link="{cross}"/><child link="{link}"/>',
            f'    {_origin()}<axis xyz="{_AXES[second]}"/>',
            f'    <limit lower="{_f(-lim)}" upper="{_f(lim)}" effort="{_f(s.joint_effort)}" '
            f'velocity="{_f(s.joint_velocity)}"/>',
            "  </joint>",
        ]
        parent = link
    lines += [
        '  <link name="tip"/>',
        '  <joint name="tip_joint" type="fixed">',
        f'    <parent link="{parent}"/><child link="tip"/>',
        f"    {_origin((L, 0.0, 0.0))}",
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)


#: The models committed in ``models/urdf/``: file name -> spec.
DEFAULT_MODELS: dict[str, HRMSpec] = {
    "hrm16.urdf": HRMSpec(name="hrm16"),
    "hrm18.urdf": HRMSpec(name="hrm18", platform=PlatformSpec()),
}


def write_default_models(folder: str | Path) -> list[Path]:
    """Write every model of :data:`DEFAULT_MODELS` into ``folder``; return the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, spec in DEFAULT_MODELS.items():
        path = folder / fname
        atomic_write_text(path, hrm_urdf(spec))
        paths.append(path)
    return paths
