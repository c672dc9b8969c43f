"""Seeded families of generated confined-space problems.

Two families, each a layout the arm has to thread with gaps only a little wider than
its diameter ``D = 2 d_w`` (the link radius of the robot, 50 mm for the default
``hrm18`` model):

``cylinders``
    Rows of vertical posts (radius 40 mm) across the way to the goal. Each row is
    closed (posts closer than ``D``) except for one gap of width ``gap * D``, surface
    to surface, at a random lateral position; consecutive rows put their gaps at
    different sides, so the arm has to weave.
``plates``
    Thin plates across the way, each with one vertical slot ``gap * D`` wide (and
    ``3 D`` high) at a random lateral and vertical offset.

A family is named by a spec string, as the batch runner takes it:
``"cylinders?n=50&gap=1.1..1.6&seed=0"`` — ``n`` problems, gap factors drawn
uniformly from the range (or one value ``gap=1.3``), base seed ``seed``. Problem ``i``
of a family is generated from ``seed + i`` alone, so families are reproducible and
their members independent of ``n``.

Every generated problem is TOML text parsed by :func:`hrm_opt.problem.problem.parse_problem`,
so it is validated like a shipped problem and can be written out and re-read.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from urllib.parse import parse_qsl

import numpy as np

from hrm_opt.constants import GOAL_TOLERANCE
from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.problem import Problem, parse_problem
from hrm_opt.ranges import SEED_MAX

__all__ = [
    "FamilySpec",
    "parse_family",
    "family_problems",
    "cylinders_toml",
    "plates_toml",
    "FAMILIES",
    "MAX_FAMILY_SIZE",
]

FAMILIES = ("cylinders", "plates")

#: Largest family ``n``: each member is a parsed problem held in memory (about 10 ms and
#: 100 kB each), so 10 000 members take a couple of minutes and a gigabyte to plan.
MAX_FAMILY_SIZE = 10_000

#: Largest gap factor of a family (arm diameters): wider gaps make no confined space.
MAX_GAP = 5.0

#: arm diameter of the default model (2 x 50 mm link radius), metres
ARM_DIAMETER = 0.10
POST_RADIUS = 0.04


@dataclass(frozen=True)
class FamilySpec:
    """A generated family: ``kind``, ``n`` members, gap factor range, base seed.

    Attributes
    ----------
    kind : str
        ``"cylinders"`` or ``"plates"``.
    n : int
        Number of problems. Default 50; range [1, 10000] (:data:`MAX_FAMILY_SIZE`).
    gap : tuple of float
        ``(low, high)`` gap width as a multiple of the arm's diameter. Default (1.1, 1.6);
        ``0 < low <= high <= 5``.
    seed : int
        Base seed; member ``i`` uses ``seed + i``. Default 0; range ``0 .. 2**32 - n``
        (every member's seed is a 32-bit seed).
    """

    kind: str
    n: int = 50
    gap: tuple[float, float] = (1.1, 1.6)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAMILIES:
            raise BadInputError(
                f"unknown family {self.kind!r} (known: {', '.join(FAMILIES)})", field="family"
            )
        n, seed = self.n, self.seed
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_FAMILY_SIZE:
            raise BadInputError(f"must be in 1 .. {MAX_FAMILY_SIZE} problems, got {n}", field="n")
        if (
            isinstance(seed, bool)
            or not isinstance(seed, int)
            or not 0 <= seed <= SEED_MAX - (n - 1)
        ):
            raise BadInputError(
                f"must be in 0 .. {SEED_MAX - (n - 1)} (members use seeds seed .. seed + n - 1, "
                f"each at most 2**32 - 1), got {seed}",
                field="seed",
            )
        lo, hi = self.gap
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi <= MAX_GAP):
            raise BadInputError(
                f"need 0 < low <= high <= {MAX_GAP:g} arm diameters, got {self.gap!r}", field="gap"
            )

    @property
    def text(self) -> str:
        lo, hi = self.gap
        g = f"{lo:g}" if lo == hi else f"{lo:g}..{hi:g}"
        return f"{self.kind}?n={self.n}&gap={g}&seed={self.seed}"


def parse_family(spec: str) -> FamilySpec:
    """Parse ``"family:cylinders?n=50&gap=1.1..1.6&seed=0"`` (the ``family:`` is optional).

    Raises
    ------
    BadInputError
        Unknown family, unknown key or a malformed value, naming the spec and the key.
    """
    src = spec
    text = spec[len("family:") :] if spec.startswith("family:") else spec
    kind, _, query = text.partition("?")
    if kind not in FAMILIES:
        raise BadInputError(
            f"unknown family {kind!r} (known: {', '.join(FAMILIES)})", source=src, field="family"
        )
    values = {"n": 50, "gap": (1.1, 1.6), "seed": 0}
    try:
        items = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise BadInputError(
            f"malformed query {query!r}; write key=value&key=value (keys n, gap, seed)",
            source=src,
            field="family",
        ) from None
    for key, value in items:
        if key not in values:
            raise BadInputError("unknown key (known: n, gap, seed)", source=src, field=key)
        if key == "gap":
            lo, _, hi = value.partition("..")
            try:
                pair = (float(lo), float(hi or lo))
            except ValueError:
                pair = (math.nan, math.nan)
            if not (np.all(np.isfinite(pair)) and 0 < pair[0] <= pair[1] <= MAX_GAP):
                raise BadInputError(
                    f"must be a factor or a range low..high with 0 < low <= high <= {MAX_GAP:g} "
                    f"(arm diameters), got {value!r}",
                    source=src,
                    field=key,
                )
            values[key] = pair
            continue
        if not re.fullmatch(r"[+-]?\d{1,30}", value.strip()):
            raise BadInputError(f"must be an integer, got {value!r}", source=src, field=key)
        values[key] = int(value)
    try:
        return FamilySpec(kind, int(values["n"]), tuple(values["gap"]), int(values["seed"]))
    except BadInputError as exc:
        raise BadInputError(exc.reason, source=src, field=exc.field) from None


def _header(name: str, description: str) -> str:
    return (
        f'name = "{name}"\n'
        f'description = "{description}"\n\n'
        '[robot]\nurdf = "models/urdf/hrm18.urdf"\n\n'
        "[base]\nposition = [0.0, 0.0, 0.0]\nyaw_deg = 0.0\n\n"
    )


def _task(goal, seed: int) -> str:
    g = ", ".join(f"{v:.4f}" for v in goal)
    return (
        f'[task]\nkind = "traverse"\ngoal = [{g}]\ngoal_tolerance = {GOAL_TOLERANCE}\n\n'
        '[task.reference]\nkind = "planner"\nplanner = "rrtconnect"\n'
        f"time_limit = 2.0\nseed = {seed}\n"
    )


def _vec(v) -> str:
    return "[" + ", ".join(f"{float(x):.4f}" for x in v) + "]"


def _cylinder(name: str, x: float, y: float) -> str:
    return (
        f'[[obstacles]]\ntype = "cylinder"\nname = "{name}"\ncenter = {_vec([x, y, 0.0])}\n'
        f"axis = [0.0, 0.0, 1.0]\nradius = {POST_RADIUS}\nlength = 0.6\n\n"
    )


def _box(name: str, center, size) -> str:
    return (
        f'[[obstacles]]\ntype = "box"\nname = "{name}"\n'
        f"center = {_vec(center)}\nsize = {_vec(size)}\n\n"
    )


def cylinders_toml(seed: int, gap: float, rows: int = 2) -> str:
    """One member of the ``cylinders`` family as TOML text.

    Parameters
    ----------
    seed : int
        Seed of this member (layout of the gaps, row positions).
    gap : float
        Gap width, surface to surface, as a multiple of the arm's diameter.
    rows : int
        Number of post rows. Default 2.
    """
    rng = np.random.default_rng(seed)
    D = ARM_DIAMETER
    width = gap * D
    closed = 0.6 * D  # surface-to-surface spacing of the closed part: impassable
    pitch = 2 * POST_RADIUS + closed
    xs = 1.35 + 0.33 * np.arange(rows) + rng.uniform(-0.03, 0.03, rows)
    side = rng.choice([-1.0, 1.0])
    body = ""
    for r, x in enumerate(xs):
        centre = side * rng.uniform(0.02, 0.10)  # lateral position of the gap's middle
        side = -side
        half = width / 2 + POST_RADIUS
        for s in (-1.0, 1.0):
            for j in range(4):
                y = centre + s * (half + j * pitch)
                body += _cylinder(f"post_{r}_{'m' if s < 0 else 'p'}{j}", x, y)
    goal = [xs[-1] + 0.30, float(rng.uniform(-0.05, 0.05)), 0.0]
    head = _header(
        f"cylinders_s{seed}_g{gap:.2f}".replace(".", "p"),
        f"{rows} rows of posts, one gap of {gap:.2f} D per row (seed {seed})",
    )
    return head + body + _task(goal, seed)


def plates_toml(seed: int, gap: float, plates: int = 2) -> str:
    """One member of the ``plates`` family as TOML text.

    Parameters
    ----------
    seed : int
        Seed of this member (slot positions, plate positions).
    gap : float
        Slot width as a multiple of the arm's diameter.
    plates : int
        Number of plates. Default 2.
    """
    rng = np.random.default_rng(seed)
    D = ARM_DIAMETER
    width, height, t = gap * D, 3.0 * D, 0.02
    span_y, span_z = 0.9, 0.8
    xs = 1.35 + 0.33 * np.arange(plates) + rng.uniform(-0.03, 0.03, plates)
    side = rng.choice([-1.0, 1.0])
    body = ""
    for r, x in enumerate(xs):
        yc = side * rng.uniform(0.02, 0.09)
        zc = rng.uniform(-0.05, 0.05)
        side = -side
        lo_y, hi_y = yc - width / 2, yc + width / 2
        lo_z, hi_z = zc - height / 2, zc + height / 2
        ym = (-span_y / 2, lo_y)
        yp = (hi_y, span_y / 2)
        body += _box(f"plate_{r}_ym", [x, sum(ym) / 2, 0.0], [t, ym[1] - ym[0], span_z])
        body += _box(f"plate_{r}_yp", [x, sum(yp) / 2, 0.0], [t, yp[1] - yp[0], span_z])
        zm = (-span_z / 2, lo_z)
        zp = (hi_z, span_z / 2)
        body += _box(f"plate_{r}_zm", [x, yc, sum(zm) / 2], [t, width, zm[1] - zm[0]])
        body += _box(f"plate_{r}_zp", [x, yc, sum(zp) / 2], [t, width, zp[1] - zp[0]])
    goal = [xs[-1] + 0.30, float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.03, 0.03))]
    head = _header(
        f"plates_s{seed}_g{gap:.2f}".replace(".", "p"),
        f"{plates} plates with a slot of {gap:.2f} D each (seed {seed})",
    )
    return head + body + _task(goal, seed)


_MAKERS = {"cylinders": cylinders_toml, "plates": plates_toml}


def family_texts(spec: FamilySpec | str) -> list[tuple[str, str]]:
    """``(source, toml_text)`` of every member of a family, in order."""
    if isinstance(spec, str):
        spec = parse_family(spec)
    out = []
    for i in range(spec.n):
        s = spec.seed + i
        lo, hi = spec.gap
        gap = lo if lo == hi else float(np.random.default_rng([s, 7]).uniform(lo, hi))
        out.append((f"family:{spec.kind}#{s}", _MAKERS[spec.kind](s, gap)))
    return out


def family_problems(
    spec: FamilySpec | str, progress: Callable[[int, int], None] | None = None
) -> list[Problem]:
    """The validated :class:`Problem` objects of a family (see the module docstring).

    Parameters
    ----------
    spec : FamilySpec or str
    progress : callable, optional
        ``progress(done, total)``, called after every member is parsed (the caller
        decides what to show; see ``hrm-opt batch``).
    """
    texts = family_texts(spec)
    out = []
    for src, text in texts:
        out.append(parse_problem(text, source=src))
        if progress is not None:
            progress(len(out), len(texts))
    return out
