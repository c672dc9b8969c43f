r"""Heuristic serpentine inverse kinematics (paper eq. (15)-(16)), FABRIK style.

The arm is a chain of ``N`` rigid links of length ``L`` between the nodes
``P_0 .. P_N`` (``|P_i - P_{i-1}| = L``); ``P_0`` is the fixed base node. One iteration
moves the tip onto the target ``P_T`` and drags the chain after it (forward pass), then
re-attaches the chain to the base (backward pass):

* forward pass: ``P'_N = P_T``; for ``i = N-1 .. 0``:
  ``P'_i = P'_{i+1} + L (P_i - P'_{i+1}) / |P_i - P'_{i+1}|``;
* backward pass: ``P''_0 = P_0``; for ``i = 1 .. N``:
  ``P''_i = P''_{i-1} + L (P'_i - P''_{i-1}) / |P'_i - P''_{i-1}|``;

repeated until ``|P_N - P_T| <= D`` (``SerpentineOptions.tolerance``) or the iteration
cap. If a point of a pass coincides with the node it is pulled toward, the old link
direction (forward pass) or the straight continuation (backward pass) is used.

Regional joint constraints (eq. (16))
-------------------------------------
Joint ``j`` (``j = 1 .. N``) sits at node ``P_{j-1}``. Its bend ``theta_j`` is the angle
between the incoming direction (the fixed base heading ``h`` for ``j = 1``, else
``P_{j-1} - P_{j-2}``) and the outgoing direction ``P_j - P_{j-1}``, and must stay in
``[0, lambda_j theta_hat_j]``; :func:`bend_limits` builds the per-joint limits of a
"confined region" (the first joints, weight ``lambda_confined``) and a "work region"
(the distal joints, weight ``lambda_work``). Twist about the link axis is free (a chain
of points does not see it), so each constraint is a circular cone.

The backward pass enforces them exactly: each new direction ``u`` is projected onto
the cone of half-angle ``limit_j`` about the incoming direction ``a`` - if
``angle(u, a) > limit_j`` it is replaced by ``cos(limit_j) a + sin(limit_j) p`` with
``p = unit(u - (u.a) a)`` the direction of ``u`` perpendicular to ``a``. If ``u`` is
(within ~1e-5 rad of) antiparallel to ``a`` (``|u - (u.a) a| <= 1e-5``), the plane is
undefined and ``p = unit(a x e_k)`` is used, with ``e_k`` the coordinate axis of the
smallest ``|a_k|`` (lowest index on ties) - deterministic, and the 1e-5 threshold
keeps the rounding of ``p`` below ~1e-11. The output of every solve is therefore a
valid configuration: link lengths ``L`` (to rounding), base node untouched, every bend
within its limit (measured excess <= 2e-15 rad).

The per-angle reading (``limit_shape="box"``)
---------------------------------------------
Eq. (16) is printed for ``theta_i, i in {1..16}``: sixteen angles for eight universal
joints, so it may also be read as a bound on each of a joint's two angles. A chain of
points carries no frames, so this reading carries one along it: the base frame is
``(h, p, h x p)`` with ``p`` the deterministic perpendicular of ``h`` (as above); a joint
with incoming frame ``(f1, f2, f3)`` sends its link along
``cos b (cos a f1 + sin a f2) + sin b f3`` (first ``a`` about ``f3``, then ``b`` about
the turned ``f2``), and the next frame is the turned one. The backward pass clips
``a = atan2(u.f2, u.f1)`` and ``b = asin(u.f3)`` of each new direction ``u`` to
``[-limit_j, limit_j]``, so every output satisfies the box exactly. The forward pass
(no frames there) uses the cone that circumscribes the box, half-angle
``acos(cos^2 limit_j)``. A cone of half-angle ``limit_j`` lies inside the box, so the box
admits more configurations; Table III under both readings is in BENCHMARKS.md.

Cone convention of the forward pass (the finding behind the default)
--------------------------------------------------------------------
With ``SerpentineOptions.forward_cones`` the forward pass also projects the direction
``P'_{i+1} -> P'_i`` onto the cone of the joint at ``P'_{i+1}`` about the reversed
next link ``P'_{i+2} -> P'_{i+1}`` (the usual FABRIK convention; the first forward step
has no next link and is free - or, with a tip direction, is constrained about ``-d`` -
and joint 1, whose axis is the base heading, is only seen by the backward pass).
Measured on the Table III protocol (straight start along ``+x``, 2000 reachable targets
per limit from random configurations with every bend uniform in its cone, 8 links,
``D = 1e-6 m``, defaults otherwise; success rate, median iterations of the successes)::

    limit    backward cones only            forward + backward cones
             position      + tip direction  position       + tip direction
    60 deg   94.8 %, 14    47.1 %, 15       99.6 %, 13     99.5 %, 13
    40 deg   89.8 %, 29    43.0 %, 31       100 %, 27      100 %, 25
    20 deg   87.0 %, 102   39.6 %, 112      99.95 %, 107   99.2 %, 94

Constraining both passes is about as fast and far more reliable (backward-only cones
let the forward pass drag the chain into shapes the backward pass cannot straighten
out; with a tip direction they never pre-shape the wrist, which then usually misses
the last joint's cone), so ``forward_cones=True`` is the default. The remaining
failures (~0.5 % at 60 deg) are FABRIK jams: a few proximal joints pinned at their
limit while the tip creeps sublinearly; they are reported as not converged.

Tip direction (orientation variant)
-----------------------------------
With ``tip_direction = d`` (a unit vector; normalised on input) the last link must
point along ``d``. The wrist is fixed: the first ``N-1`` links are solved for
``P_{N-1} = P_T - L d`` and then ``P_N = P_{N-1} + L d``. The bend of the last joint
(between ``P_{N-1} - P_{N-2}`` and ``d``) is a cone constraint of both passes: the
forward pass starts from ``P'_N = P_T``, ``P'_{N-1} = P_T - L d`` and (with
``forward_cones``) constrains ``P'_{N-2}`` by the cone of joint ``N`` about ``-d``; the
backward pass projects the direction of link ``N-1`` onto the intersection of the cone
of joint ``N-1`` (about the incoming direction) and the cone of joint ``N`` (about
``d``) - the nearer projection if it lies in the other cone, else the nearer of the
two points where the cone boundaries meet. If the two cones do not intersect in some
iteration, the link keeps the joint ``N-1`` projection and the last link is set to the
projection of ``d`` onto the cone of joint ``N``: the configuration stays valid but
misses the orientation, and that iteration does not count as converged. Converged
therefore means ``|P_N - P_T| <= D`` *and* the last link exactly along ``d``.

Collision check (``collides``)
------------------------------
The paper assesses each update with the arm's safety envelope; here the caller passes a
predicate ``collides(nodes) -> bool``. After each full iteration the new nodes are
checked; if they collide the step is damped: the iteration is redone from the previous
nodes with the target moved only halfway from the current tip toward the real target
(then a quarter, ... up to 5 halvings). The first collision-free damped step is
accepted (its error is still measured to the real target, and the next iteration
aims at the real target again). If all 5 damped steps collide, the solve stops with
``converged=False`` and the message names the iteration; the returned nodes are the
last collision-free ones. If ``nodes0`` itself collides, nothing is done
(``iterations=0``, ``converged=False``). Damped retries are not counted in
``iterations``.

Termination
-----------
Besides convergence and the iteration cap, a solve stops as *stalled* (not converged)
when the tip error is above ``stall_ratio`` (0.9) times the error ``stall_window`` (20)
iterations earlier - less than 10 % progress in 20 iterations. On the Table III
protocol no solve that converges within the cap ever progresses that slowly at 60 or
40 deg (the slowest 20-iteration ratio seen is ~0.5; ~0.7 at 20 deg); the check
catches unreachable targets (the arm ends stretched toward them, after ~20
iterations) and the jams above early, which is what keeps the batch solver fast.
Cost: at 20 deg with a tip direction ~0.6 % of the targets that would converge within
500 iterations are given up (99.2 % instead of 99.8 %); ``stall_window=0`` restores
the plain "until D or the cap" loop. Unreachable targets never raise and never
produce NaN. With a tip direction, the window restarts whenever the last joint's cone
starts or stops admitting the direction: when the cones of the last two joints come to
overlap, the last link snaps onto the direction and the tip error jumps (from 0.1 to
2.7 mm on ``blade_scan_surround``'s point 4) before it falls again, which is progress
from a new state, not a stall.

:func:`serpentine_ik_batch` runs exactly the same arithmetic, vectorised over the
batch, so it agrees with :func:`serpentine_ik` to rounding (bit for bit in practice,
same iteration counts).

Performance
-----------
Measured on the 2-core development VM (one core busy elsewhere), 8 links, 60 deg,
``D = 1e-6 m``: a single :func:`serpentine_ik` call takes ~0.11 ms median (~0.24 ms
p95) including input checks - the kernel works on plain Python floats, no per-node
numpy calls; :func:`serpentine_ik_batch` does ~25,000-30,000 solves/s for
``B = 2000`` (the tail of the few slow rows dominates: one iteration costs ~0.1 ms of
numpy call overhead however few rows remain). :func:`table_iii` reproduces the
paper's Table III: 3-14 median iterations at 60 deg for ``D`` = 10 mm .. 0.001 mm
(paper: 2-20), but up to ~110 at 20 deg, where FABRIK converges linearly and slowly
toward the nearly straight solutions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.ranges import check_ranges, option
from hrm_opt.result import Status

__all__ = [
    "LIMIT_SHAPES",
    "SerpentineOptions",
    "SerpentineResult",
    "bend_limits",
    "bend_angles",
    "sample_configurations",
    "serpentine_ik",
]

#: slack added to every limit when *accepting* a direction as inside a cone [rad]
_ANGLE_SLACK = 1e-12
#: below this norm the perpendicular component counts as zero (antiparallel case); at
#: 1e-5 the rounding of ``u - (u.a) a`` leaves the projected direction unit and on the
#: cone to ~1e-11
_PERP_EPS = 1e-5
#: absolute tolerance of the link-length check of ``nodes0`` [m]
_LENGTH_TOL = 1e-6
#: number of target halvings tried when an update collides
_MAX_HALVINGS = 5
#: readings of eq. (16) (``SerpentineOptions.limit_shape``)
LIMIT_SHAPES = ("cone", "box")


@dataclass(frozen=True)
class SerpentineOptions:
    """Options of :func:`serpentine_ik` and :func:`serpentine_ik_batch`.

    Parameters
    ----------
    tolerance : float
        Tip tolerance ``D`` [m]: converged when ``|P_N - P_T| <= D``. Default 1e-6; range
        (0, 0.1] m.
    max_iterations : int
        Iteration cap (one iteration = forward + backward pass). Default 500; range
        [1, 1000000].
    forward_cones : bool
        Also apply the joint cones in the forward pass (FABRIK convention). ``True``
        converges faster and more reliably (see the module docstring).
    stall_window : int
        Progress window ``W`` [iterations]: stop (not converged) when the tip error is
        above ``stall_ratio`` times the error ``W`` iterations earlier; ``0`` disables.
        Default 20; range [0, 1000000].
    stall_ratio : float
        Required error reduction factor per window. Default 0.9; range (0, 1].
    limit_shape : str
        How eq. (16) bounds a joint: ``"cone"`` (default), its bend ``theta_j`` within
        the limit; ``"box"``, each of the universal joint's two angles within it (the
        printed ``theta_i, i in {1..16}`` for 8 joints), in a frame carried along the
        chain from the base (see the module docstring). ``"box"`` takes position
        targets only and :func:`serpentine_ik` only. One of: cone, box.
    """

    tolerance: float = option(1e-6, gt=0.0, le=0.1, unit="m")
    max_iterations: int = option(500, ge=1, le=1000000)
    forward_cones: bool = option(True)
    stall_window: int = option(20, ge=0, le=1000000)
    stall_ratio: float = option(0.9, gt=0.0, le=1.0)
    limit_shape: str = option("cone", choices=LIMIT_SHAPES)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass
class SerpentineResult:
    """Outcome of :func:`serpentine_ik`.

    Attributes
    ----------
    nodes : (N+1, 3) ndarray
        Node positions ``P_0 .. P_N`` [m].
    iterations : int
        Accepted iterations (damped retries of a colliding step not counted).
    error : float
        Tip error ``|P_N - P_T|`` [m].
    status : Status
        ``SUCCESS`` when converged: ``error <= tolerance`` (and, with a tip direction,
        the last link along it); ``FAILED`` otherwise (cap, stall, blocked update).
    message : str
        Human-readable reason for stopping.
    """

    nodes: np.ndarray
    iterations: int
    error: float
    status: Status
    message: str = field(default="")

    @property
    def success(self) -> bool:
        """Converged (see :attr:`status`)."""
        return self.status == Status.SUCCESS


# --------------------------------------------------------------------------- helpers


def bend_limits(
    n_joints: int,
    limit: float,
    confined_joints: int,
    lambda_confined: float,
    lambda_work: float,
) -> np.ndarray:
    """Regional bend limits ``lambda_j theta_hat`` (paper eq. (16)).

    Parameters
    ----------
    n_joints : int
        Number of joints ``N`` (one per link).
    limit : float
        Physical bend limit ``theta_hat`` [rad], the same for every joint.
    confined_joints : int
        Number of proximal joints in the confined region (``0 .. n_joints``).
    lambda_confined, lambda_work : float
        Non-negative weights of the confined and work regions.

    Returns
    -------
    (n_joints,) ndarray
        Per-joint limits [rad]: ``limit * lambda_confined`` for the first
        ``confined_joints`` joints, ``limit * lambda_work`` after.
    """
    if int(n_joints) != n_joints or n_joints < 1:
        raise BadInputError(f"must be a positive integer, got {n_joints!r}", field="n_joints")
    if int(confined_joints) != confined_joints or not 0 <= confined_joints <= n_joints:
        raise BadInputError(f"must be an integer in [0, {n_joints}]", field="confined_joints")
    for name, val in (
        ("limit", limit),
        ("lambda_confined", lambda_confined),
        ("lambda_work", lambda_work),
    ):
        if not (math.isfinite(val) and val >= 0.0):
            raise BadInputError(f"must be a non-negative finite float, got {val!r}", field=name)
    out = np.full(int(n_joints), float(limit) * float(lambda_work))
    out[: int(confined_joints)] = float(limit) * float(lambda_confined)
    return out


def bend_angles(nodes: np.ndarray, heading: Sequence[float] = (1.0, 0.0, 0.0)) -> np.ndarray:
    """Bend angles ``theta_1 .. theta_N`` of one or many configurations.

    Parameters
    ----------
    nodes : (..., N+1, 3) array_like
        Node positions [m].
    heading : (3,) array_like
        Base heading (incoming direction of joint 1); normalised.

    Returns
    -------
    (..., N) ndarray
        Bend angles [rad].
    """
    P = np.asarray(nodes, dtype=float)
    h = _unit3(heading, "heading")
    seg = np.diff(P, axis=-2)
    u = seg / np.linalg.norm(seg, axis=-1, keepdims=True)
    prev = np.concatenate([np.broadcast_to(h, u[..., :1, :].shape), u[..., :-1, :]], axis=-2)
    cos = np.clip(np.sum(prev * u, axis=-1), -1.0, 1.0)
    return np.arccos(cos)


def _perp_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing unit ``a`` (..., 3) to an orthonormal frame."""
    k = np.argmin(np.abs(a), axis=-1)
    e = np.zeros_like(a)
    np.put_along_axis(e, k[..., None], 1.0, axis=-1)
    p = np.cross(a, e)
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    return p, np.cross(a, p)


def sample_configurations(
    n: int,
    limits: np.ndarray | float,
    link_length: float,
    *,
    n_links: int | None = None,
    heading: Sequence[float] = (1.0, 0.0, 0.0),
    base: Sequence[float] = (0.0, 0.0, 0.0),
    rng: np.random.Generator | int | None = None,
    keep: Callable[[int, np.ndarray, np.ndarray], np.ndarray] | None = None,
    tries: int = 30,
) -> np.ndarray:
    """Random valid configurations: every bend uniform on its cone (reachable targets).

    Each link direction is drawn uniformly (by area) from the spherical cap of half-angle
    ``limit_j`` about the previous link direction (the heading for joint 1). With
    ``keep``, the chains grow link by link through free space: a link that ``keep``
    rejects is drawn again, up to ``tries`` times, then its chain is dropped.

    Parameters
    ----------
    n : int
        Number of configurations (chains grown, with ``keep``).
    limits : (N,) array_like or float
        Per-joint bend limits [rad] (a float needs ``n_links``).
    link_length : float or (N,) array_like
        Link length ``L`` [m] (or one per link).
    n_links : int, optional
        ``N`` when ``limits`` is a scalar.
    heading, base : (3,) array_like
        Base heading (unit after normalisation) and base node ``P_0`` [m].
    rng : numpy Generator or seed, optional
    keep : callable, optional
        ``keep(j, a, b) -> (m,) bool``: whether link ``j`` from the nodes ``a`` to ``b``
        ``(m, 3)`` [m] may stay (e.g. it keeps a clearance from the obstacles).
    tries : int
        Draws per link with ``keep`` (default 30).

    Returns
    -------
    (n', N+1, 3) ndarray
        Node positions [m]; ``n' = n`` without ``keep``, else the chains that grew to
        the end.
    """
    rng = np.random.default_rng(rng)
    lim = np.asarray(limits, dtype=float)
    if lim.ndim == 0:
        if n_links is None:
            raise BadInputError("is a scalar: n_links is required", field="limits")
        lim = np.full(int(n_links), float(lim))
    h = _unit3(heading, "heading")
    nodes = np.empty((int(n), lim.size + 1, 3))
    nodes[:, 0] = np.asarray(base, dtype=float)
    a = np.broadcast_to(h, (int(n), 3)).copy()
    alive = np.ones(int(n), dtype=bool)
    lengths = np.broadcast_to(np.asarray(link_length, dtype=float), lim.shape)
    for j, lj in enumerate(lim):
        todo = alive.copy()
        for _ in range(tries if keep is not None else 1):
            idx = np.flatnonzero(todo)
            if not len(idx):
                break
            m = len(idx)
            c = rng.uniform(math.cos(min(lj, math.pi)), 1.0, size=m)
            phi = rng.uniform(0.0, 2.0 * math.pi, size=m)
            s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
            e1, e2 = _perp_basis(a[idx])
            u = c[:, None] * a[idx] + (s * np.cos(phi))[:, None] * e1
            u += (s * np.sin(phi))[:, None] * e2
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            end = nodes[idx, j] + lengths[j] * u
            ok = np.ones(m, dtype=bool) if keep is None else np.asarray(keep(j, nodes[idx, j], end))
            acc = idx[ok]
            nodes[acc, j + 1] = end[ok]
            a[acc] = u[ok]
            todo[acc] = False
        alive &= ~todo
    return nodes[alive]


# ------------------------------------------------------------ input checking


def _unit3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise BadInputError(f"must be a finite 3-vector, got shape {a.shape}", field=name)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise BadInputError("must be non-zero", field=name)
    return a / n


def _check_link_length(link_length) -> float:
    try:
        L = float(link_length)
    except (TypeError, ValueError):
        raise BadInputError(f"must be a float, got {link_length!r}", field="link_length") from None
    if not (math.isfinite(L) and L > 0.0):
        raise BadInputError(
            f"must be positive and finite, got {link_length!r}", field="link_length"
        )
    return L


def _check_limits(limits, n: int) -> np.ndarray:
    lim = np.asarray(limits, dtype=float)
    if lim.ndim == 0:
        lim = np.full(n, float(lim))
    if lim.shape != (n,):
        raise BadInputError(
            f"must be a float or have shape ({n},), got shape {lim.shape}", field="limits"
        )
    if not np.isfinite(lim).all() or (lim < 0.0).any():
        raise BadInputError("must be finite and non-negative [rad]", field="limits")
    return np.minimum(lim, math.pi)


def _check_chain(P: np.ndarray, L: float, name: str = "nodes0") -> None:
    if not np.isfinite(P).all():
        raise BadInputError("must be finite", field=name)
    seg = P[..., 1:, :] - P[..., :-1, :]
    lens = np.sqrt(np.einsum("...i,...i->...", seg, seg))
    bad = float(np.abs(lens - L).max())
    if bad > _LENGTH_TOL:
        raise BadInputError(
            f"link lengths differ from link_length={L} by up to {bad:.3g} m (> 1e-6 m)",
            field=name,
        )


def _cone_tables(lim: np.ndarray) -> tuple[list[float], list[float], list[float]]:
    """cos, sin and loose cos (``cos(limit + slack)``) of the limits, as Python lists."""
    C = np.cos(lim)
    S = np.sin(lim)
    CL = np.cos(np.minimum(lim + _ANGLE_SLACK, math.pi))
    return C.tolist(), S.tolist(), CL.tolist()


# ------------------------------------------------------ scalar (single) kernel
# Plain Python floats: for a 9-node chain this is several times faster than numpy.


def _perp(ax: float, ay: float, az: float) -> tuple[float, float, float]:
    """Deterministic unit vector perpendicular to unit ``a``: ``unit(a x e_k)``."""
    bx, by, bz = abs(ax), abs(ay), abs(az)
    if bx <= by and bx <= bz:  # e_x
        px, py, pz = 0.0, az, -ay
    elif by <= bz:  # e_y
        px, py, pz = -az, 0.0, ax
    else:  # e_z
        px, py, pz = ay, -ax, 0.0
    n = math.sqrt(px * px + py * py + pz * pz)
    return px / n, py / n, pz / n


def _cone(ux, uy, uz, ax, ay, az, c, s):
    """Project unit ``u`` (known to be outside) onto the boundary of cone ``(a, acos c)``."""
    k = ux * ax + uy * ay + uz * az
    px = ux - k * ax
    py = uy - k * ay
    pz = uz - k * az
    pn = math.sqrt(px * px + py * py + pz * pz)
    if pn > _PERP_EPS:
        px = px / pn
        py = py / pn
        pz = pz / pn
    else:
        px, py, pz = _perp(ax, ay, az)
    return c * ax + s * px, c * ay + s * py, c * az + s * pz


def _caps_meet(ux, uy, uz, ax, ay, az, ca, dx, dy, dz, cb):
    """Nearer-to-``u`` point where the boundaries of cones ``(a, ca)``, ``(d, cb)`` meet."""
    g = ax * dx + ay * dy + az * dz
    den = 1.0 - g * g
    if not den > 1e-12:
        return None
    c1 = (ca - g * cb) / den
    c2 = (cb - g * ca) / den
    rad = (1.0 - (c1 * ca + c2 * cb)) / den
    if not rad >= 0.0:
        return None
    c3 = math.sqrt(rad)
    nx = ay * dz - az * dy
    ny = az * dx - ax * dz
    nz = ax * dy - ay * dx
    bx = c1 * ax + c2 * dx
    by = c1 * ay + c2 * dy
    bz = c1 * az + c2 * dz
    plus = (bx + c3 * nx) * ux + (by + c3 * ny) * uy + (bz + c3 * nz) * uz
    minus = (bx - c3 * nx) * ux + (by - c3 * ny) * uy + (bz - c3 * nz) * uz
    if plus >= minus:
        xx, xy, xz = bx + c3 * nx, by + c3 * ny, bz + c3 * nz
    else:
        xx, xy, xz = bx - c3 * nx, by - c3 * ny, bz - c3 * nz
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    return xx / n, xy / n, xz / n


def _cap2(ux, uy, uz, ax, ay, az, ca, sa, cla, dx, dy, dz, cb, sb, clb):
    """Project ``u`` onto cone ``(a, ca)`` intersected with cone ``(d, cb)`` (see module doc)."""
    if ux * ax + uy * ay + uz * az < ca:
        pax, pay, paz = _cone(ux, uy, uz, ax, ay, az, ca, sa)
    else:
        pax, pay, paz = ux, uy, uz
    if pax * dx + pay * dy + paz * dz >= clb:
        return pax, pay, paz
    if ux * dx + uy * dy + uz * dz < cb:
        pbx, pby, pbz = _cone(ux, uy, uz, dx, dy, dz, cb, sb)
    else:
        pbx, pby, pbz = ux, uy, uz
    if pbx * ax + pby * ay + pbz * az >= cla:
        return pbx, pby, pbz
    x = _caps_meet(ux, uy, uz, ax, ay, az, ca, dx, dy, dz, cb)
    if x is not None:
        xx, xy, xz = x
        if xx * ax + xy * ay + xz * az >= cla and xx * dx + xy * dy + xz * dz >= clb:
            return xx, xy, xz
    return pax, pay, paz


def _box_frame(h):
    """The base frame ``(f1, f2, f3)`` of the per-angle reading: ``(h, p, h x p)``."""
    ax, ay, az = h
    px, py, pz = _perp(ax, ay, az)
    return (ax, ay, az), (px, py, pz), (ay * pz - az * py, az * px - ax * pz, ax * py - ay * px)


def _box_step(ux, uy, uz, f1, f2, f3, lim):
    """Clip the joint angles of direction ``u`` in frame ``(f1, f2, f3)`` to ``lim``;
    returns the clipped direction and the next frame."""
    x = ux * f1[0] + uy * f1[1] + uz * f1[2]
    y = ux * f2[0] + uy * f2[1] + uz * f2[2]
    z = ux * f3[0] + uy * f3[1] + uz * f3[2]
    a = min(max(math.atan2(y, x), -lim), lim)
    b = min(max(math.asin(min(max(z, -1.0), 1.0)), -lim), lim)
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    g = (ca * f1[0] + sa * f2[0], ca * f1[1] + sa * f2[1], ca * f1[2] + sa * f2[2])
    n2 = (-sa * f1[0] + ca * f2[0], -sa * f1[1] + ca * f2[1], -sa * f1[2] + ca * f2[2])
    n1 = (cb * g[0] + sb * f3[0], cb * g[1] + sb * f3[1], cb * g[2] + sb * f3[2])
    n3 = (-sb * g[0] + cb * f3[0], -sb * g[1] + cb * f3[1], -sb * g[2] + cb * f3[2])
    return n1, (n1, n2, n3)


def box_angles(nodes: np.ndarray, heading: Sequence[float] = (1.0, 0.0, 0.0)) -> np.ndarray:
    """The two angles ``(a_j, b_j)`` of every joint under the per-angle reading of eq. (16)
    (frames carried from the base, see the module docstring), ``(N, 2)`` [rad]."""
    P = np.asarray(nodes, dtype=float)
    f1, f2, f3 = _box_frame(tuple(_unit3(heading, "heading").tolist()))
    out = np.empty((len(P) - 1, 2))
    for i in range(1, len(P)):
        u = P[i] - P[i - 1]
        ux, uy, uz = (u / np.linalg.norm(u)).tolist()
        x = ux * f1[0] + uy * f1[1] + uz * f1[2]
        y = ux * f2[0] + uy * f2[1] + uz * f2[2]
        z = ux * f3[0] + uy * f3[1] + uz * f3[2]
        out[i - 1] = math.atan2(y, x), math.asin(min(max(z, -1.0), 1.0))
        _, (f1, f2, f3) = _box_step(ux, uy, uz, f1, f2, f3, math.pi)
    return out


def _iterate(X, Y, Z, tx, ty, tz, L, C, S, CL, h, d, fwd, box=None):
    """One forward + backward pass on node lists; returns new lists, tip error, dir ok.

    ``box``: the per-angle limits [rad] (then ``C``, ``S`` are the circumscribing cones
    of the forward pass and the backward pass clips the joint angles)."""
    N = len(X) - 1
    tiny = 1e-12 * L
    QX = [0.0] * (N + 1)
    QY = [0.0] * (N + 1)
    QZ = [0.0] * (N + 1)
    QX[N] = tx
    QY[N] = ty
    QZ[N] = tz
    if d is None:
        qx, qy, qz = tx, ty, tz
        start = N - 1
        has_w = False
        wx = wy = wz = 0.0
    else:
        dx, dy, dz = d
        qx = tx - L * dx
        qy = ty - L * dy
        qz = tz - L * dz
        QX[N - 1] = qx
        QY[N - 1] = qy
        QZ[N - 1] = qz
        start = N - 2
        has_w = fwd
        wx, wy, wz = -dx, -dy, -dz
    # forward pass (tip -> base)
    for i in range(start, -1, -1):
        vx = X[i] - qx
        vy = Y[i] - qy
        vz = Z[i] - qz
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        if n > tiny:
            ux = vx / n
            uy = vy / n
            uz = vz / n
        else:
            ux = (X[i] - X[i + 1]) / L
            uy = (Y[i] - Y[i + 1]) / L
            uz = (Z[i] - Z[i + 1]) / L
        if has_w:
            c = C[i + 1]
            if ux * wx + uy * wy + uz * wz < c:
                ux, uy, uz = _cone(ux, uy, uz, wx, wy, wz, c, S[i + 1])
        qx = qx + L * ux
        qy = qy + L * uy
        qz = qz + L * uz
        QX[i] = qx
        QY[i] = qy
        QZ[i] = qz
        wx, wy, wz = ux, uy, uz
        has_w = fwd
    # backward pass (base -> tip)
    rx, ry, rz = X[0], Y[0], Z[0]
    NX = [rx] + [0.0] * N
    NY = [ry] + [0.0] * N
    NZ = [rz] + [0.0] * N
    ax, ay, az = h
    M = N if d is None else N - 1
    frame = _box_frame(h) if box is not None else None  # the per-angle reading
    for i in range(1, M + 1):
        vx = QX[i] - rx
        vy = QY[i] - ry
        vz = QZ[i] - rz
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        if n > tiny:
            ux = vx / n
            uy = vy / n
            uz = vz / n
        else:
            ux, uy, uz = ax, ay, az
        if frame is not None:  # position targets only: d is None, M = N
            (ux, uy, uz), frame = _box_step(ux, uy, uz, *frame, box[i - 1])
        elif d is not None and i == M:
            ux, uy, uz = _cap2(
                ux, uy, uz, ax, ay, az, C[i - 1], S[i - 1], CL[i - 1],
                dx, dy, dz, C[N - 1], S[N - 1], CL[N - 1],
            )  # fmt: skip
        else:
            c = C[i - 1]
            if ux * ax + uy * ay + uz * az < c:
                ux, uy, uz = _cone(ux, uy, uz, ax, ay, az, c, S[i - 1])
        rx = rx + L * ux
        ry = ry + L * uy
        rz = rz + L * uz
        NX[i] = rx
        NY[i] = ry
        NZ[i] = rz
        ax, ay, az = ux, uy, uz
    ok = True
    if d is not None:
        if dx * ax + dy * ay + dz * az >= CL[N - 1]:
            ex, ey, ez = dx, dy, dz
        else:
            ok = False
            ex, ey, ez = _cone(dx, dy, dz, ax, ay, az, C[N - 1], S[N - 1])
        rx = rx + L * ex
        ry = ry + L * ey
        rz = rz + L * ez
        NX[N] = rx
        NY[N] = ry
        NZ[N] = rz
    ex = rx - tx
    ey = ry - ty
    ez = rz - tz
    return NX, NY, NZ, math.sqrt(ex * ex + ey * ey + ez * ez), ok


def _state_ok(X, Y, Z, L, CL, h, d) -> bool:
    """Whether a node list already satisfies every cone (and the tip direction)."""
    ax, ay, az = h
    for i in range(1, len(X)):
        ux = (X[i] - X[i - 1]) / L
        uy = (Y[i] - Y[i - 1]) / L
        uz = (Z[i] - Z[i - 1]) / L
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        if ux * ax + uy * ay + uz * az < CL[i - 1] * n:
            return False
        ax, ay, az = ux / n, uy / n, uz / n
    if d is not None:
        dx, dy, dz = d
        if abs(ax - dx) > 1e-12 or abs(ay - dy) > 1e-12 or abs(az - dz) > 1e-12:
            return False
    return True


def _reach_note(X, Y, Z, tx, ty, tz, L) -> str:
    N = len(X) - 1
    dist = math.sqrt((tx - X[0]) ** 2 + (ty - Y[0]) ** 2 + (tz - Z[0]) ** 2)
    if dist > N * L:
        return f"; target is {dist:.6g} m from the base, beyond the reach N*L = {N * L:.6g} m"
    return "; target may be unreachable under the bend limits"


def serpentine_ik(
    nodes0: np.ndarray,
    target: Sequence[float],
    link_length: float,
    limits: np.ndarray | float,
    *,
    heading: Sequence[float] = (1.0, 0.0, 0.0),
    tip_direction: Sequence[float] | None = None,
    options: SerpentineOptions = SerpentineOptions(),  # noqa: B008 (frozen, immutable)
    collides: Callable[[np.ndarray], bool] | None = None,
) -> SerpentineResult:
    """Heuristic serpentine IK with regional bend limits (paper eq. (15)-(16)).

    Parameters
    ----------
    nodes0 : (N+1, 3) array_like
        Initial nodes ``P_0 .. P_N`` [m]; consecutive nodes ``link_length`` apart (to
        1e-6 m). ``P_0`` is the fixed base node.
    target : (3,) array_like
        Tip target ``P_T`` [m].
    link_length : float
        Link length ``L`` [m], positive.
    limits : (N,) array_like or float
        Bend limit of each joint ``lambda_j theta_hat_j`` [rad], non-negative (values
        above pi are clipped); see :func:`bend_limits`.
    heading : (3,) array_like, optional
        Base heading ``h``: incoming direction of joint 1 (normalised).
    tip_direction : (3,) array_like, optional
        Required direction of the last link (normalised); see the module docstring.
    options : SerpentineOptions, optional
        Tolerance ``D`` [m], iteration cap, cone convention, stall check.
    collides : callable, optional
        ``collides(nodes (N+1, 3)) -> bool``; colliding updates are damped (module
        docstring).

    Returns
    -------
    SerpentineResult
        Nodes [m], iterations, tip error [m], convergence flag and message. Never raises
        for unreachable targets.

    Raises
    ------
    ValueError
        On malformed input (shapes, NaN/inf, non-positive ``link_length``, link lengths
        of ``nodes0`` not equal to ``link_length``, negative limits, zero vectors).
    """
    L = _check_link_length(link_length)
    P = np.asarray(nodes0, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise BadInputError(f"must have shape (N+1, 3) with N >= 1, got {P.shape}", field="nodes0")
    _check_chain(P, L)
    N = P.shape[0] - 1
    T = np.asarray(target, dtype=float)
    if T.shape != (3,) or not np.isfinite(T).all():
        raise BadInputError(f"must be a finite 3-vector, got {target!r}", field="target")
    lim = _check_limits(limits, N)
    h = tuple(_unit3(heading, "heading").tolist())
    d = None if tip_direction is None else tuple(_unit3(tip_direction, "tip_direction").tolist())
    if not isinstance(options, SerpentineOptions):
        raise BadInputError("must be a SerpentineOptions", field="options")
    if collides is not None and not callable(collides):
        raise BadInputError("must be callable or None", field="collides")
    box = None
    if options.limit_shape == "box":
        if d is not None:
            raise BadInputError(
                "the per-angle reading (limit_shape='box') takes position targets only",
                field="tip_direction",
            )
        box = np.minimum(lim, math.pi).tolist()
        # the forward pass: the cones circumscribing the boxes, cos = cos(limit)^2
        outer = np.where(lim < math.pi / 2, np.arccos(np.cos(np.minimum(lim, math.pi)) ** 2),
                         math.pi)  # fmt: skip
        C, S, CL = _cone_tables(outer)
    else:
        C, S, CL = _cone_tables(lim)
    tol = options.tolerance
    fwd = bool(options.forward_cones)
    W = int(options.stall_window)
    ratio = options.stall_ratio
    tx, ty, tz = T.tolist()
    X, Y, Z = P.T.tolist()

    def result(X, Y, Z, it, err, conv, msg):
        status = Status.SUCCESS if conv else Status.FAILED
        return SerpentineResult(np.array([X, Y, Z]).T.copy(), it, float(err), status, msg)

    def tip_err(X, Y, Z):
        return math.sqrt((X[N] - tx) ** 2 + (Y[N] - ty) ** 2 + (Z[N] - tz) ** 2)

    err = tip_err(X, Y, Z)
    if collides is not None and collides(P.copy()):
        return result(X, Y, Z, 0, err, False, "initial configuration nodes0 collides")
    if err <= tol and (
        _state_ok(X, Y, Z, L, CL, h, d)
        if box is None
        else bool(np.all(np.abs(box_angles(P, h)) <= np.array(box)[:, None] + _ANGLE_SLACK))
    ):
        return result(X, Y, Z, 0, err, True, "nodes0 already at the target")
    history = [err]
    since, prev_ok = 0, None  # the stall window restarts when the tip cone's state flips
    for it in range(1, options.max_iterations + 1):
        NX, NY, NZ, new_err, ok = _iterate(X, Y, Z, tx, ty, tz, L, C, S, CL, h, d, fwd, box)
        if prev_ok is not None and ok != prev_ok:
            since = it
        prev_ok = ok
        if collides is not None and collides(np.array([NX, NY, NZ]).T):
            cx, cy, cz = X[N], Y[N], Z[N]
            f = 1.0
            for _ in range(_MAX_HALVINGS):
                f *= 0.5
                NX, NY, NZ, _e, ok = _iterate(
                    X, Y, Z, cx + f * (tx - cx), cy + f * (ty - cy), cz + f * (tz - cz),
                    L, C, S, CL, h, d, fwd, box,
                )  # fmt: skip
                if not collides(np.array([NX, NY, NZ]).T):
                    break
            else:
                return result(
                    X, Y, Z, it - 1, err, False,
                    f"iteration {it}: the update and all {_MAX_HALVINGS} damped updates collide;"
                    f" stopped at error {err:.3g} m",
                )  # fmt: skip
            new_err = tip_err(NX, NY, NZ)
        X, Y, Z = NX, NY, NZ
        if new_err <= tol and ok:
            msg = f"converged in {it} iteration{'s' * (it != 1)}"
            return result(X, Y, Z, it, new_err, True, msg)
        err = new_err
        history.append(err)
        if W and it - since >= W and err > ratio * history[it - W]:
            msg = f"stalled after {it} iterations at error {err:.6g} m (> tolerance {tol:g} m)"
            if not ok:
                msg += "; tip direction not reachable under the last joint limit"
            return result(X, Y, Z, it, err, False, msg + _reach_note(X, Y, Z, tx, ty, tz, L))
    msg = f"iteration cap {options.max_iterations} reached at error {err:.6g} m"
    if not ok:
        msg += "; tip direction not reached"
    msg += _reach_note(X, Y, Z, tx, ty, tz, L)
    return result(X, Y, Z, options.max_iterations, err, False, msg)
