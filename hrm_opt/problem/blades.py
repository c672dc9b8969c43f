"""Aero-engine-like blade geometry: cambered, twisted blades on a ring sector.

A blade is lofted through airfoil sections from hub to tip: a circular-arc camber line
with a NACA 4-digit thickness distribution, staggered (rotated in the axial /
circumferential plane) by an angle that grows linearly from hub to tip (twist). Blades
are spaced evenly around the engine axis. The meshes are closed, outward-oriented
triangle surfaces written as binary STL through trimesh.

Frame of a row: the engine axis is the world ``y`` axis through ``axis_point``; the
radial direction of the blade at angle ``psi`` is ``(-cos psi, 0, sin psi)``... see
:func:`blade_frame`. Lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "BladeSpec",
    "BladeRowSpec",
    "blade_mesh",
    "blade_angles",
    "blade_row_meshes",
    "write_blade_row",
]


@dataclass(frozen=True)
class BladeSpec:
    """One blade.

    Attributes
    ----------
    chord : float
        Chord length [m]. Default 0.09.
    thickness : float
        Maximum thickness as a fraction of the chord. Default 0.06.
    camber_deg : float
        Camber angle of the circular-arc camber line [deg]. Default 30.
    stagger_hub_deg, stagger_tip_deg : float
        Stagger at hub and tip [deg] (the twist is their difference). Defaults 25, 40.
    r_hub, r_tip : float
        Radii of the blade's root and tip from the engine axis [m]. Defaults 0.30, 0.55.
    n_chord : int
        Points per airfoil side. Default 24.
    n_span : int
        Number of sections from hub to tip. Default 10.
    """

    chord: float = 0.09
    thickness: float = 0.06
    camber_deg: float = 30.0
    stagger_hub_deg: float = 25.0
    stagger_tip_deg: float = 40.0
    r_hub: float = 0.30
    r_tip: float = 0.55
    n_chord: int = 24
    n_span: int = 10


@dataclass(frozen=True)
class BladeRowSpec:
    """A ring sector of blades.

    Attributes
    ----------
    blade : BladeSpec
    n_blades : int
        Blades on the full ring (sets the pitch). Default 16.
    sector_deg : tuple of float
        Angular range ``(start, stop)`` of the blades kept [deg], measured around the
        engine axis from the direction pointing at the base (``-x``). Default (-50, 50).
    offset_deg : float
        Angle of the first blade relative to the sector centre [deg]; half a pitch
        puts a passage on the centre line. Default 11.25 (= 360/16/2).
    axis_point : (3,) tuple
        A point on the engine axis [m]. Default (1.75, 0, 0).
    """

    blade: BladeSpec = field(default_factory=BladeSpec)
    n_blades: int = 16
    sector_deg: tuple[float, float] = (-50.0, 50.0)
    offset_deg: float = 11.25
    axis_point: tuple[float, float, float] = (1.75, 0.0, 0.0)


def _airfoil(spec: BladeSpec) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower surfaces ``(n, 2)`` in the chord frame (x along the chord)."""
    n = spec.n_chord
    beta = np.linspace(0.0, math.pi, n)
    xc = 0.5 * (1.0 - np.cos(beta))  # cosine spacing, 0..1
    t = spec.thickness
    yt = (
        5
        * t
        * (0.2969 * np.sqrt(xc) - 0.1260 * xc - 0.3516 * xc**2 + 0.2843 * xc**3 - 0.1036 * xc**4)
    )
    yt[-1] = 0.0  # closed trailing edge
    cam = math.radians(spec.camber_deg)
    if cam > 1e-9:
        R = 0.5 / math.sin(cam / 2)  # circular arc through (0,0) and (1,0)
        h = R * math.cos(cam / 2)
        yc = np.sqrt(np.maximum(R**2 - (xc - 0.5) ** 2, 0.0)) - h
        slope = -(xc - 0.5) / np.maximum(np.sqrt(np.maximum(R**2 - (xc - 0.5) ** 2, 1e-12)), 1e-12)
    else:
        yc = np.zeros_like(xc)
        slope = np.zeros_like(xc)
    th = np.arctan(slope)
    upper = np.column_stack([xc - yt * np.sin(th), yc + yt * np.cos(th)])
    lower = np.column_stack([xc + yt * np.sin(th), yc - yt * np.cos(th)])
    return upper * spec.chord, lower * spec.chord


def blade_frame(psi: float, axis_point) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Radial, circumferential and axial unit vectors of the blade at angle ``psi`` [rad].

    ``psi = 0`` points from the engine axis towards the base (world ``-x``).
    """
    radial = np.array([-math.cos(psi), 0.0, math.sin(psi)])
    axial = np.array([0.0, 1.0, 0.0])
    circ = np.cross(axial, radial)
    return np.asarray(axis_point, dtype=float), radial, circ, axial


def blade_mesh(spec: BladeSpec, psi: float, axis_point) -> tuple[np.ndarray, np.ndarray]:
    """Closed triangle mesh ``(vertices (V, 3), faces (F, 3))`` of one blade at ``psi`` [rad]."""
    upper, lower = _airfoil(spec)
    # one closed loop per section: upper from LE to TE, lower back from TE to LE (no repeats)
    loop = np.vstack([upper, lower[-2:0:-1]])
    centre = np.array([0.5 * spec.chord, 0.0])
    loop = loop - centre
    n_loop = len(loop)
    origin, radial, circ, axial = blade_frame(psi, axis_point)
    radii = np.linspace(spec.r_hub, spec.r_tip, spec.n_span)
    verts = []
    for r in radii:
        frac = (r - spec.r_hub) / (spec.r_tip - spec.r_hub)
        stagger = math.radians(
            spec.stagger_hub_deg + frac * (spec.stagger_tip_deg - spec.stagger_hub_deg)
        )
        c, s = math.cos(stagger), math.sin(stagger)
        # chord direction in the (axial, circumferential) plane, rotated by the stagger
        u = c * loop[:, 0] - s * loop[:, 1]
        v = s * loop[:, 0] + c * loop[:, 1]
        pts = origin + r * radial + np.outer(u, axial) + np.outer(v, circ)
        verts.append(pts)
    V = np.vstack(verts)
    faces = []
    for i in range(spec.n_span - 1):
        a0, b0 = i * n_loop, (i + 1) * n_loop
        for j in range(n_loop):
            j1 = (j + 1) % n_loop
            faces += [[a0 + j, a0 + j1, b0 + j], [a0 + j1, b0 + j1, b0 + j]]
    # caps (fans around the section centroids)
    hub_c = len(V)
    tip_c = hub_c + 1
    V = np.vstack([V, verts[0].mean(axis=0), verts[-1].mean(axis=0)])
    top = (spec.n_span - 1) * n_loop
    for j in range(n_loop):
        j1 = (j + 1) % n_loop
        faces.append([hub_c, j1, j])
        faces.append([tip_c, top + j, top + j1])
    F = np.array(faces, dtype=np.int64)
    # orient outwards (positive signed volume)
    tri = V[F]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    if vol < 0:
        F = F[:, ::-1]
    return V, F


def blade_angles(row: BladeRowSpec) -> np.ndarray:
    """Angles ``psi`` [rad] of the blades kept in the sector."""
    pitch = 360.0 / row.n_blades
    lo, hi = row.sector_deg
    k = np.arange(-row.n_blades, row.n_blades + 1)
    ang = row.offset_deg + k * pitch
    ang = ang[(ang >= lo) & (ang <= hi)]
    return np.radians(np.sort(ang))


def blade_row_meshes(row: BladeRowSpec | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Meshes of every blade in the sector."""
    row = row or BladeRowSpec()
    return [blade_mesh(row.blade, psi, row.axis_point) for psi in blade_angles(row)]


def write_blade_row(
    folder: str | Path, row: BladeRowSpec | None = None, prefix="blade"
) -> list[Path]:
    """Write each blade as a binary STL ``<prefix>_<i>.stl`` (trimesh); return the paths."""
    import trimesh

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, (v, f) in enumerate(blade_row_meshes(row)):
        mesh = trimesh.Trimesh(vertices=v, faces=f, process=False)
        path = folder / f"{prefix}_{i}.stl"
        path.write_bytes(trimesh.exchange.stl.export_stl(mesh))
        paths.append(path)
    return paths
