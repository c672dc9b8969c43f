"""Seeded families of generated confined-space problems.

Three families, each a layout the arm has to thread with gaps only a little wider than
its diameter ``D = 2 d_w`` (the link radius of the robot, 50 mm for the default
``hrm18`` model and for ``hrm16``):

``cylinders``
    Rows of vertical posts (radius 40 mm) across the way to the goal. Each row is
    closed (posts closer than ``D``) except for one gap of width ``gap * D``, surface
    to surface, at a random lateral position; consecutive rows put their gaps at
    different sides, so the arm has to weave.
``plates``
    Thin plates across the way, each with one vertical slot ``gap * D`` wide (and
    ``3 D`` high) at a random lateral and vertical offset.
``events``
    Two rows of ``cylinders`` whose scene changes during the traverse (``[[events]]``,
    revealed at a base travel between 0.25 and 0.50 m, before the tip reaches the second
    row): a post beside the second row's gap moves 15-45 mm into it, or moves 20-60 mm
    along the way, or a small post (radius 15-25 mm) appears at one side of that gap.
    Some of these close the gap for the arm (no path exists in the final scene), the rest
    leave a way that a plan made once on the first scene may or may not keep clear of.
``rows``
    Reach problems (``kind = "reach"``) for the fixed-base ``hrm16``: ``rows`` rows of
    vertical posts (radius 30 mm, 1 m tall) across the arm's way, every gap of a row
    ``gap * D`` wide surface to surface (one factor per row, drawn from the range), each
    row shifted laterally at random and the first with a post in front of the straight
    arm, so the zero start collides. The ``targets`` tip targets lie behind the last row
    and are reachable by construction: each is the tip of a configuration sampled link
    by link in the bend cone whose links keep at least ``margin + 2 mm`` from every post
    by a conservative bound (the distance of the link's axis to the post's axis, minus
    both radii); :func:`rows_member` returns those witnesses with the problem text
    (``tests/problem/test_families.py`` checks them with the independent certifier).

A family is named by a spec string, as the batch runner takes it:
``"cylinders?n=50&gap=1.1..1.6&seed=0"`` — ``n`` problems, gap factors drawn
uniformly from the range (or one value ``gap=1.3``), base seed ``seed``; the ``rows``
family also takes ``rows`` (an integer or a range ``2..4``, drawn per member; default 3,
at most 4) and ``targets`` (per member, default 50, at most 1000), e.g.
``"rows?n=5&rows=2..4&gap=1.2..1.6&targets=50&seed=0"``. Problem ``i``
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
from hrm_opt.problem.shipped import shipped_urdf_path
from hrm_opt.ranges import SEED_MAX

__all__ = [
    "FamilySpec",
    "parse_family",
    "family_problems",
    "cylinders_toml",
    "events_toml",
    "plates_toml",
    "rows_member",
    "RowsMember",
    "FAMILIES",
    "MAX_FAMILY_SIZE",
]

FAMILIES = ("cylinders", "plates", "rows", "events")

#: Largest family ``n``: each member is a parsed problem held in memory (about 10 ms and
#: 100 kB each), so 10 000 members take a couple of minutes and a gigabyte to plan.
MAX_FAMILY_SIZE = 10_000

#: Largest gap factor of a family (arm diameters): wider gaps make no confined space.
MAX_GAP = 5.0

#: arm diameter of the default model (2 x 50 mm link radius), metres
ARM_DIAMETER = 0.10
POST_RADIUS = 0.04

#: ``rows`` family: most rows of posts (the arm, 1.03 m long, reaches behind four rows)
MAX_ROWS = 4
#: ``rows`` family: most targets per member
MAX_TARGETS = 1000
#: ``rows`` family: post radius [m], post length [m], first row and row pitch along x [m]
ROWS_POST_RADIUS = 0.03
ROWS_POST_LENGTH = 1.0
ROWS_FIRST_X = 0.28
ROWS_PITCH = 0.16
#: ``rows`` family: the reach task's tip tolerance and clearance margin [m]
ROWS_TOLERANCE = 1e-3
ROWS_MARGIN = 5e-3
#: ``rows`` family: extra clearance [m] every witness keeps beyond the margin (bound)
ROWS_SLACK = 2e-3
#: ``rows`` family: narrowest gap factor (the arm's diameter, twice margin and slack, 4 %)
ROWS_MIN_GAP = 1.18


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
    rows : tuple of int
        ``rows`` family only: ``(low, high)`` number of rows of posts, drawn per member.
        Default (3, 3); ``1 <= low <= high <= 4``.
    targets : int
        ``rows`` family only: tip targets per member. Default 50; range [1, 1000].
    """

    kind: str
    n: int = 50
    gap: tuple[float, float] = (1.1, 1.6)
    seed: int = 0
    rows: tuple[int, int] = (3, 3)
    targets: int = 50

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
        if self.kind == "rows" and lo < ROWS_MIN_GAP:
            raise BadInputError(
                f"rows: need low >= {ROWS_MIN_GAP:g} arm diameters (the arm passes a gap with "
                f"{ROWS_MARGIN * 1000:g} mm margin on both sides), got {self.gap!r}",
                field="gap",
            )
        r_lo, r_hi = self.rows
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in self.rows) or not (
            1 <= r_lo <= r_hi <= MAX_ROWS
        ):
            raise BadInputError(
                f"need 1 <= low <= high <= {MAX_ROWS} rows, got {self.rows!r}", field="rows"
            )
        t = self.targets
        if isinstance(t, bool) or not isinstance(t, int) or not 1 <= t <= MAX_TARGETS:
            raise BadInputError(
                f"must be in 1 .. {MAX_TARGETS} targets per problem, got {t}", field="targets"
            )

    @property
    def text(self) -> str:
        lo, hi = self.gap
        g = f"{lo:g}" if lo == hi else f"{lo:g}..{hi:g}"
        if self.kind != "rows":
            return f"{self.kind}?n={self.n}&gap={g}&seed={self.seed}"
        r_lo, r_hi = self.rows
        r = f"{r_lo}" if r_lo == r_hi else f"{r_lo}..{r_hi}"
        return f"rows?n={self.n}&rows={r}&gap={g}&targets={self.targets}&seed={self.seed}"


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
    values: dict = {"n": 50, "gap": (1.1, 1.6), "seed": 0}
    if kind == "rows":
        values.update(gap=(1.2, 1.6), rows=(3, 3), targets=50)
    known = ", ".join(values)
    try:
        items = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise BadInputError(
            f"malformed query {query!r}; write key=value&key=value (keys {known})",
            source=src,
            field="family",
        ) from None
    for key, value in items:
        if key not in values:
            raise BadInputError(f"unknown key (known: {known})", source=src, field=key)
        if key == "rows":
            lo, _, hi = value.partition("..")
            if not all(re.fullmatch(r"\s*\d{1,3}\s*", v) for v in (lo, hi or lo)):
                raise BadInputError(
                    f"must be an integer or a range low..high of integers, got {value!r}",
                    source=src,
                    field=key,
                )
            values[key] = (int(lo), int(hi or lo))
            continue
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
    extra = {"rows": values["rows"], "targets": values["targets"]} if kind == "rows" else {}
    try:
        return FamilySpec(
            kind, int(values["n"]), tuple(values["gap"]), int(values["seed"]), **extra
        )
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
    body, _, _, goal = _cylinder_rows(np.random.default_rng(seed), gap, rows)
    head = _header(
        f"cylinders_s{seed}_g{gap:.2f}".replace(".", "p"),
        f"{rows} rows of posts, one gap of {gap:.2f} D per row (seed {seed})",
    )
    return head + body + _task(goal, seed)


def _cylinder_rows(rng, gap: float, rows: int):
    """The posts of a ``cylinders`` member: ``(toml, row x [m], gap centres [m], goal)``."""
    D = ARM_DIAMETER
    width = gap * D
    closed = 0.6 * D  # surface-to-surface spacing of the closed part: impassable
    pitch = 2 * POST_RADIUS + closed
    xs = 1.35 + 0.33 * np.arange(rows) + rng.uniform(-0.03, 0.03, rows)
    side = rng.choice([-1.0, 1.0])
    body, centres = "", []
    for r, x in enumerate(xs):
        centre = side * rng.uniform(0.02, 0.10)  # lateral position of the gap's middle
        centres.append(centre)
        side = -side
        half = width / 2 + POST_RADIUS
        for s in (-1.0, 1.0):
            for j in range(4):
                y = centre + s * (half + j * pitch)
                body += _cylinder(f"post_{r}_{'m' if s < 0 else 'p'}{j}", x, y)
    goal = [xs[-1] + 0.30, float(rng.uniform(-0.05, 0.05)), 0.0]
    return body, xs, centres, goal


def events_toml(seed: int, gap: float) -> str:
    """One member of the ``events`` family as TOML text (see the module docstring).

    Parameters
    ----------
    seed : int
        Seed of this member (the layout of :func:`cylinders_toml` with two rows, then
        the event).
    gap : float
        Gap width, surface to surface, as a multiple of the arm's diameter.
    """
    rng = np.random.default_rng(seed)
    body, xs, centres, goal = _cylinder_rows(rng, gap, 2)
    half = gap * ARM_DIAMETER / 2 + POST_RADIUS
    at = float(rng.uniform(0.25, 0.50))
    kind = ("squeeze", "shift", "debris")[int(rng.integers(3))]
    side = float(rng.choice([-1.0, 1.0]))
    name = f"post_1_{'m' if side < 0 else 'p'}0"  # beside the second row's gap
    if kind == "squeeze":
        shift = float(rng.uniform(0.015, 0.045))
        y = centres[1] + side * (half - shift)
        event = f'action = "move"\n[events.obstacle]\nname = "{name}"\n'
        event += f"center = {_vec([xs[1], y, 0.0])}\n"
        what = f"{name} moves {shift * 1000:.0f} mm into the gap"
    elif kind == "shift":
        dx = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.06))
        y = centres[1] + side * half
        event = f'action = "move"\n[events.obstacle]\nname = "{name}"\n'
        event += f"center = {_vec([xs[1] + dx, y, 0.0])}\n"
        what = f"{name} stands {dx * 1000:+.0f} mm along the way"
    else:
        r = float(rng.uniform(0.015, 0.025))
        y = centres[1] + side * (gap * ARM_DIAMETER / 2 - r - float(rng.uniform(0.0, 0.02)))
        x = xs[1] - float(rng.uniform(0.05, 0.12))
        event = (
            f'action = "add"\n[events.obstacle]\nname = "debris"\ntype = "cylinder"\n'
            f"center = {_vec([x, y, 0.0])}\naxis = [0.0, 0.0, 1.0]\nradius = {r:.4f}\n"
            "length = 0.6\n"
        )
        what = f"a post of radius {r * 1000:.0f} mm appears before the second gap"
    head = _header(
        f"events_s{seed}_g{gap:.2f}".replace(".", "p"),
        f"2 rows of posts, gap {gap:.2f} D; at d_B = {at:.2f} m {what} (seed {seed})",
    )
    return head + body + _task(goal, seed) + f"\n[[events]]\nat_travel = {at:.4f}\n" + event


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


@dataclass(frozen=True)
class RowsMember:
    """One member of the ``rows`` family: its problem text and the proof of reachability.

    Attributes
    ----------
    text : str
        The reach problem as TOML (``[task] kind = "reach"``).
    targets : (T, 3) array, [m]
        Tip targets, world frame.
    witness : (T, nq) array, [rad]
        A configuration of ``hrm16`` per target whose tip is at the target (to 1e-9 m)
        and whose links keep ``margin + slack`` from every post by the conservative bound.
    bound : (T,) array, [m]
        That bound of the clearance per witness (the certifier's exact clearance is at
        least as large).
    gaps : (rows,) array
        Gap factor of each row (arm diameters, surface to surface).
    row_x : (rows,) array, [m]
        Position of each row along x.
    posts : (P, 2) array, [m]
        ``(x, y)`` of every post's axis.
    """

    text: str
    targets: np.ndarray
    witness: np.ndarray
    bound: np.ndarray
    gaps: np.ndarray
    row_x: np.ndarray
    posts: np.ndarray


def _segment_axis_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``(M, P)`` distances of segments ``a``-``b`` ``(M, 3)`` to vertical lines through
    ``c`` ``(P, 2)`` — in the horizontal plane, a lower bound of the 3D distance to the
    finite post [m]."""
    a2, ab = a[:, :2], (b - a)[:, :2]
    rel = c[None] - a2[:, None]
    t = np.einsum("mi,mpi->mp", ab, rel) / np.maximum(np.einsum("mi,mi->m", ab, ab), 1e-18)[:, None]
    near = a2[:, None] + np.clip(t, 0.0, 1.0)[..., None] * ab[:, None]
    return np.linalg.norm(near - c[None], axis=2)


def _rows_chains(rng, posts, lengths, max_bend, need, z_max, batch=2000, tries=30):
    """Node chains ``(M, N+1, 3)`` grown link by link from the base along +x.

    Each link's direction is drawn in the cone of ``max_bend`` around the previous one
    (the first around +x), keeps a non-negative x component and its far node within
    ``|z| <= z_max``; a draw whose link comes closer than ``need`` to a post axis is
    drawn again (``tries`` times, then the chain is dropped).
    """
    n = len(lengths)
    P = np.zeros((batch, n + 1, 3))
    d = np.tile([1.0, 0.0, 0.0], (batch, 1))
    alive = np.ones(batch, dtype=bool)
    up = np.array([0.0, 0.0, 1.0])
    for k in range(n):
        todo = alive.copy()
        new = d.copy()
        for _ in range(tries):
            idx = np.flatnonzero(todo)
            if not len(idx):
                break
            dk = d[idx]
            e1 = np.cross(up, dk)
            e1 /= np.linalg.norm(e1, axis=1)[:, None]
            e2 = np.cross(dk, e1)
            bend = max_bend[k] * np.sqrt(rng.uniform(size=len(idx)))
            phi = rng.uniform(0.0, 2 * np.pi, len(idx))
            side = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
            nd = np.cos(bend)[:, None] * dk + np.sin(bend)[:, None] * side
            end = P[idx, k] + lengths[k] * nd
            ok = (np.abs(end[:, 2]) <= z_max) & (nd[:, 0] >= 0.0)
            ok &= _segment_axis_distance(P[idx, k], end, posts).min(axis=1) >= need
            acc = idx[ok]
            new[acc], P[acc, k + 1] = nd[ok], end[ok]
            todo[acc] = False
        alive &= ~todo
        d = new
    return P[alive]


def _reach_task(targets: np.ndarray) -> str:
    rows = ",\n".join(f"    [{t[0]:.6f}, {t[1]:.6f}, {t[2]:.6f}]" for t in targets)
    return (
        f'[task]\nkind = "reach"\ntolerance = {ROWS_TOLERANCE}\nmargin = {ROWS_MARGIN}\n'
        f'start = "zero"\ntargets = [\n{rows},\n]\n'
    )


def rows_member(
    seed: int,
    gap: tuple[float, float] = (1.2, 1.6),
    rows: tuple[int, int] | int = 3,
    targets: int = 50,
) -> RowsMember:
    """One member of the ``rows`` family (a reach problem), with its witnesses.

    Parameters
    ----------
    seed : int
        Seed of this member (row count, gaps, lateral shifts, targets).
    gap : (low, high)
        Range of the gap factor, drawn per row (arm diameters, surface to surface).
    rows : int or (low, high)
        Number of rows of posts (drawn in the range), 1..4.
    targets : int
        Tip targets, 1..1000.

    Returns
    -------
    RowsMember

    Raises
    ------
    BadInputError
        When the layout leaves fewer reachable places than targets (does not happen for
        gap factors of 1.2 and more).
    """
    from hrm_opt.robot.model import HRM

    rng = np.random.default_rng([seed, 15])
    r_lo, r_hi = (rows, rows) if isinstance(rows, int) else rows
    n_rows = int(rng.integers(r_lo, r_hi + 1))
    lo, hi = gap
    gaps = rng.uniform(lo, hi, n_rows) if lo < hi else np.full(n_rows, float(lo))
    robot = HRM.from_urdf(shipped_urdf_path("hrm16.urdf"))
    rl, rp = robot.link_radius, ROWS_POST_RADIUS
    D = 2 * rl
    row_x = ROWS_FIRST_X + ROWS_PITCH * np.arange(n_rows)
    need = rl + rp + ROWS_MARGIN + ROWS_SLACK
    behind = row_x[-1] + rp + rl + ROWS_MARGIN  # the tip's ball wholly past the last row
    lengths = robot.link_lengths
    max_bend = 0.95 * robot.max_bend
    found = 0
    for _layout in range(20):
        # lateral shifts of the rows; drawn again when they leave too few ways through
        posts = []
        for r, x in enumerate(row_x):
            pitch = 2 * rp + gaps[r] * D
            # the first row puts a post in front of the straight arm (the zero start collides)
            shift = rng.uniform(-rp / 2, rp / 2) if r == 0 else rng.uniform(0.0, pitch)
            k = np.arange(-int(0.7 / pitch) - 1, int(0.7 / pitch) + 2)
            posts += [(x, y) for y in shift + k * pitch if abs(y) <= 0.65]
        posts = np.array(posts)
        chosen: list[np.ndarray] = []
        for _ in range(10):
            P = _rows_chains(rng, posts, lengths, max_bend, need, z_max=0.25)
            tip = P[:, -1]
            keep = (tip[:, 0] >= behind) & (np.abs(tip[:, 1]) <= 0.4) & (np.abs(tip[:, 2]) <= 0.2)
            chosen += list(P[keep])
            if len(chosen) >= targets or not len(chosen):
                break
        found = max(found, len(chosen))
        if len(chosen) >= targets:
            break
    if len(chosen) < targets:
        raise BadInputError(
            f"rows member {seed}: at most {found} reachable targets found, {targets} asked",
            field="targets",
        )
    P = np.array(chosen[:targets])
    q = robot.q_from_nodes_batch(P)
    back = np.array([robot.nodes(qi) for qi in q])
    if not np.allclose(back, P, atol=1e-9) or any(robot.limit_violations(qi) for qi in q):
        raise RuntimeError("rows family: a sampled chain is not a configuration in limits")
    bound = np.array([_segment_axis_distance(c[:-1], c[1:], posts).min() - rl - rp for c in P])
    head = (
        f'name = "rows_s{seed}"\n'
        f'description = "{n_rows} rows of posts, gaps '
        + ", ".join(f"{g:.2f}" for g in gaps)
        + f' D; {targets} reachable targets behind them (seed {seed})"\n\n'
        "# Generated by hrm_opt.problem.families.rows_member; its witnesses (one\n"
        "# configuration per target) show every target reachable at the margin.\n"
        '[robot]\nurdf = "models/urdf/hrm16.urdf"\n\n'
        "[base]\nposition = [0.0, 0.0, 0.0]\nyaw_deg = 0.0\n\n"
    )
    body = ""
    for i, (x, y) in enumerate(posts):
        body += (
            f'[[obstacles]]\ntype = "cylinder"\nname = "post_{i}"\ncenter = {_vec([x, y, 0.0])}\n'
            f"axis = [0.0, 0.0, 1.0]\nradius = {rp}\nlength = {ROWS_POST_LENGTH}\n\n"
        )
    return RowsMember(
        text=head + body + _reach_task(P[:, -1]),
        targets=P[:, -1].copy(),
        witness=q,
        bound=bound,
        gaps=gaps,
        row_x=row_x,
        posts=posts,
    )


_MAKERS = {"cylinders": cylinders_toml, "plates": plates_toml, "events": events_toml}


def family_texts(spec: FamilySpec | str) -> list[tuple[str, str]]:
    """``(source, toml_text)`` of every member of a family, in order."""
    if isinstance(spec, str):
        spec = parse_family(spec)
    out = []
    for i in range(spec.n):
        s = spec.seed + i
        if spec.kind == "rows":
            text = rows_member(s, spec.gap, spec.rows, spec.targets).text
            out.append((f"family:rows#{s}", text))
            continue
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
