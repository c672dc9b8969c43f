"""The problems and robot models shipped inside the package, read as package data.

A wheel carries ``hrm_opt/data/urdf/*.urdf`` and ``hrm_opt/data/problems/*.toml`` (with
their meshes); in a checkout these are links to the repository's ``models/urdf/`` and
``problems/`` folders. Everything here goes through :mod:`importlib.resources`, never
through a path computed from the repository root, so an installed toolbox finds its own
robots and problems wherever it lives:

* :func:`shipped_problems` lists the problems (``hrm-opt problems``);
* :func:`shipped_problem_path` gives a problem's file by name (``hrm-opt solve
  paper_cylinders``);
* :func:`shipped_urdf_path` resolves a robot named in a problem file - ``hrm18``,
  ``hrm18.urdf`` or ``models/urdf/hrm18.urdf`` - when that path does not exist relative
  to the file.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from hrm_opt.exceptions import BadInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ShippedProblem",
    "shipped_problems",
    "shipped_problem_path",
    "shipped_urdf_path",
    "shipped_urdfs",
    "shipped_data_path",
]


def _data_dir(kind: str) -> Path:
    """The folder of shipped ``urdf`` or ``problems`` as a file-system path."""
    root = resources.files("hrm_opt.data") / kind
    path = Path(str(root))
    if not path.is_dir():  # pragma: no cover - a zipped install, which pip never makes
        raise BadInputError(f"shipped {kind} folder not found in the installed package")
    return path


def shipped_data_path(relative: str | Path) -> Path | None:
    """A file of the shipped problems folder (e.g. ``meshes/blade_row_0.stl``), or None."""
    p = _data_dir("problems") / Path(relative)
    return p if p.is_file() else None


@dataclass(frozen=True)
class ShippedProblem:
    """One shipped problem: its name, task kind, one-line description and file."""

    name: str
    kind: str
    description: str
    path: Path


def shipped_problems() -> list[ShippedProblem]:
    """The shipped problems, sorted by name."""
    out = []
    for path in sorted(_data_dir("problems").glob("*.toml")):
        data = tomllib.loads(path.read_text())
        out.append(
            ShippedProblem(
                name=str(data.get("name", path.stem)),
                kind=str(data.get("task", {}).get("kind", "traverse")),
                description=str(data.get("description", "")),
                path=path,
            )
        )
    return out


def shipped_problem_path(name: str) -> Path | None:
    """File of the shipped problem called ``name`` (``paper_cylinders`` or
    ``paper_cylinders.toml``), or None when there is none."""
    stem = Path(str(name)).name
    stem = stem[:-5] if stem.endswith(".toml") else stem
    if Path(str(name)).name != str(name).rstrip("/") and "/" in str(name):
        return None  # a path, not a name
    path = _data_dir("problems") / f"{stem}.toml"
    return path if path.is_file() else None


def shipped_urdfs() -> list[str]:
    """File names of the shipped robot models (``hrm16.urdf``, ``hrm18.urdf``)."""
    return sorted(p.name for p in _data_dir("urdf").glob("*.urdf"))


def shipped_urdf_path(name: str | Path) -> Path | None:
    """The shipped model a problem file names: ``hrm18``, ``hrm18.urdf`` or any path whose
    file name is a shipped model (``models/urdf/hrm18.urdf``); None if there is none."""
    fname = Path(str(name)).name
    if not fname.endswith(".urdf"):
        fname += ".urdf"
    path = _data_dir("urdf") / fname
    return path if path.is_file() else None
