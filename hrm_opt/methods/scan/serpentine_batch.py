"""The heuristic serpentine IK vectorised over a batch of targets (same arithmetic).

:func:`serpentine_ik_batch` runs exactly the iteration of
:func:`hrm_opt.methods.scan.serpentine.serpentine_ik` (its module docstring holds the
derivation and the conventions) on ``B`` targets at once, so both agree to the last bit;
it is what reaches tens of thousands of solves per second. The scalar kernel stays
separate because a single solve in plain floats is several times faster than numpy on
one row.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.scan.serpentine import (
    _PERP_EPS,
    SerpentineOptions,
    _check_chain,
    _check_limits,
    _check_link_length,
    _cone_tables,
    _unit3,
)

__all__ = ["serpentine_ik_batch"]


# ------------------------------------------------------- vectorised kernel
# Vectors are (3, b) arrays (one column per batch row); every formula is the one of the
# scalar kernel in the same order (a dot product is ``np.add.reduce(u * a, 0)``, which
# sums the three products left to right), so both kernels agree to the last bit.

_dot = np.add.reduce
_min = np.minimum.reduce  # ufunc reductions: less call overhead than ndarray.all/any
_all = np.logical_and.reduce


def _vcross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.empty_like(p)
    out[0] = p[1] * q[2] - p[2] * q[1]
    out[1] = p[2] * q[0] - p[0] * q[2]
    out[2] = p[0] * q[1] - p[1] * q[0]
    return out


def _vperp(a: np.ndarray) -> np.ndarray:
    ax, ay, az = a
    bx, by, bz = np.abs(ax), np.abs(ay), np.abs(az)
    kx = (bx <= by) & (bx <= bz)
    ky = ~kx & (by <= bz)
    zero = np.zeros_like(ax)
    p = np.empty_like(a)
    p[0] = np.where(kx, zero, np.where(ky, -az, ay))
    p[1] = np.where(kx, az, np.where(ky, zero, -ax))
    p[2] = np.where(kx, -ay, np.where(ky, ax, zero))
    return p / np.sqrt(_dot(p * p, 0))


def _vcone_all(u: np.ndarray, a: np.ndarray, c: float, s: float, k=None) -> np.ndarray:
    """Vectorised :func:`_cone` (every column projected); ``k`` = ``u . a`` if known."""
    if k is None:
        k = _dot(u * a, 0)
    p = u - k * a
    pn = np.sqrt(_dot(p * p, 0))
    good = pn > _PERP_EPS
    if _all(good):
        p = p / pn
    else:
        p = np.where(good, p / np.where(good, pn, 1.0), _vperp(a))
    return c * a + s * p


def _vcone(u: np.ndarray, a: np.ndarray, c: float, s: float) -> np.ndarray:
    """Project the columns of ``u`` outside cone ``(a, acos c)``; others unchanged."""
    k = _dot(u * a, 0)
    if _min(k) >= c:
        return u
    out = k < c
    if out.size <= 64:  # few columns: numpy call overhead dominates, project them all
        return np.where(out, _vcone_all(u, a, c, s, k), u)
    j = np.flatnonzero(out)
    u = u.copy()
    u[:, j] = _vcone_all(u[:, j], a[:, j], c, s, k[j])
    return u


def _vcaps_meet(u, a, ca, d, cb):
    g = _dot(a * d, 0)
    den = 1.0 - g * g
    ok = den > 1e-12
    den_s = np.where(ok, den, 1.0)
    c1 = (ca - g * cb) / den_s
    c2 = (cb - g * ca) / den_s
    rad = (1.0 - (c1 * ca + c2 * cb)) / den_s
    ok &= rad >= 0.0
    c3 = np.sqrt(np.where(ok, rad, 0.0))
    n = _vcross(a, d)
    b = c1 * a + c2 * d
    plus = _dot((b + c3 * n) * u, 0)
    minus = _dot((b - c3 * n) * u, 0)
    x = b + np.where(plus >= minus, c3, -c3) * n
    xn = np.sqrt(_dot(x * x, 0))
    return x / np.where(ok, xn, 1.0), ok


def _vcap2(u, a, ca, sa, cla, d, cb, sb, clb):
    pa = _vcone(u, a, ca, sa)
    sel_a = _dot(pa * d, 0) >= clb
    if _all(sel_a):
        return pa
    pb = _vcone(u, d, cb, sb)
    sel_b = ~sel_a & (_dot(pb * a, 0) >= cla)
    x, ok = _vcaps_meet(u, a, ca, d, cb)
    ok &= (_dot(x * a, 0) >= cla) & (_dot(x * d, 0) >= clb)
    sel_x = ~sel_a & ~sel_b & ok
    return np.where(sel_b, pb, np.where(sel_x, x, pa))


def _viterate(P, t, L, C, S, CL, h, d, fwd):
    """Vectorised :func:`_iterate`; ``P`` is (N+1, 3, b), ``t`` and ``d`` are (3, b)."""
    N = P.shape[0] - 1
    tiny = 1e-12 * L
    Q = np.empty_like(P)
    Q[N] = t
    if d is None:
        q = t
        start = N - 1
        has_w = False
        w = None
    else:
        q = t - L * d
        Q[N - 1] = q
        start = N - 2
        has_w = fwd
        w = -d
    for i in range(start, -1, -1):
        v = P[i] - q
        n = np.sqrt(_dot(v * v, 0))
        if _min(n) > tiny:
            u = v / n
        else:
            good = n > tiny
            u = np.where(good, v / np.where(good, n, 1.0), (P[i] - P[i + 1]) / L)
        if has_w:
            u = _vcone(u, w, C[i + 1], S[i + 1])
        q = q + L * u
        Q[i] = q
        w = u
        has_w = fwd
    R = np.empty_like(P)
    r = P[0]
    R[0] = r
    a = np.broadcast_to(np.asarray(h)[:, None], r.shape)
    M = N if d is None else N - 1
    for i in range(1, M + 1):
        v = Q[i] - r
        n = np.sqrt(_dot(v * v, 0))
        if _min(n) > tiny:
            u = v / n
        else:
            good = n > tiny
            u = np.where(good, v / np.where(good, n, 1.0), a)
        if d is not None and i == M:
            u = _vcap2(u, a, C[i - 1], S[i - 1], CL[i - 1], d, C[N - 1], S[N - 1], CL[N - 1])
        else:
            u = _vcone(u, a, C[i - 1], S[i - 1])
        r = r + L * u
        R[i] = r
        a = u
    if d is None:
        ok = np.ones(r.shape[1], dtype=bool)
    else:
        # columns whose last joint would exceed its limit get d projected onto its cone
        ok = _dot(d * a, 0) >= CL[N - 1]
        e = d if _all(ok) else np.where(ok, d, _vcone_all(d, a, C[N - 1], S[N - 1]))
        r = r + L * e
        R[N] = r
    e = r - t
    return R, np.sqrt(_dot(e * e, 0)), ok


def _vstate_ok(P, L, CL, h, d):
    N = P.shape[0] - 1
    ok = np.ones(P.shape[2], dtype=bool)
    a = np.broadcast_to(np.asarray(h)[:, None], P[0].shape)
    for i in range(1, N + 1):
        u = (P[i] - P[i - 1]) / L
        n = np.sqrt(_dot(u * u, 0))
        ok &= _dot(u * a, 0) >= CL[i - 1] * n
        a = u / n
    if d is not None:
        ok &= (np.abs(a - d) <= 1e-12).all(axis=0)
    return ok


def serpentine_ik_batch(
    nodes0: np.ndarray,
    targets: np.ndarray,
    link_length: float,
    limits: np.ndarray | float,
    *,
    heading: Sequence[float] = (1.0, 0.0, 0.0),
    tip_direction: np.ndarray | None = None,
    options: SerpentineOptions = SerpentineOptions(),  # noqa: B008 (frozen, immutable)
) -> dict[str, np.ndarray]:
    """Vectorised :func:`serpentine_ik` over a batch of targets (no collision check).

    The iteration and node loops are Python loops; every operation inside is a numpy
    operation over the still-active rows (converged or stopped rows are removed from
    the working set, so their nodes stop changing). The arithmetic is the same as in
    :func:`serpentine_ik`, so results agree to rounding.

    Parameters
    ----------
    nodes0 : (N+1, 3) or (B, N+1, 3) array_like
        Initial nodes [m] (shared or per target); links ``link_length`` long.
    targets : (B, 3) array_like
        Tip targets [m].
    link_length : float
        Link length ``L`` [m].
    limits : (N,) array_like or float
        Per-joint bend limits [rad].
    heading : (3,) array_like, optional
        Base heading (normalised).
    tip_direction : (3,) or (B, 3) array_like, optional
        Required last-link direction(s) (normalised).
    options : SerpentineOptions, optional

    Returns
    -------
    dict
        ``"nodes"`` (B, N+1, 3) [m], ``"iterations"`` (B,) int, ``"error"`` (B,) [m],
        ``"converged"`` (B,) bool.

    Raises
    ------
    ValueError
        On malformed input (as :func:`serpentine_ik`).
    """
    L = _check_link_length(link_length)
    T = np.asarray(targets, dtype=float)
    if T.ndim != 2 or T.shape[1] != 3:
        raise BadInputError(f"must have shape (B, 3), got {T.shape}", field="targets")
    if not np.isfinite(T).all():
        raise BadInputError("must be finite", field="targets")
    B = T.shape[0]
    P0 = np.asarray(nodes0, dtype=float)
    if P0.ndim == 2:
        P0 = np.broadcast_to(P0, (B, *P0.shape))
    if P0.ndim != 3 or P0.shape[0] != B or P0.shape[2] != 3 or P0.shape[1] < 2:
        raise BadInputError(
            f"must have shape (N+1, 3) or ({B}, N+1, 3), got {P0.shape}", field="nodes0"
        )
    _check_chain(P0, L)
    N = P0.shape[1] - 1
    lim = _check_limits(limits, N)
    h = _unit3(heading, "heading")
    if not isinstance(options, SerpentineOptions):
        raise BadInputError("must be a SerpentineOptions", field="options")
    d = None
    if tip_direction is not None:
        D = np.asarray(tip_direction, dtype=float)
        if D.shape == (3,):
            D = np.broadcast_to(D, (B, 3))
        if D.shape != (B, 3) or not np.isfinite(D).all():
            raise BadInputError(
                f"must have shape (3,) or ({B}, 3) and be finite", field="tip_direction"
            )
        nrm = np.linalg.norm(D, axis=1, keepdims=True)
        if (nrm < 1e-12).any():
            raise BadInputError("must be non-zero", field="tip_direction")
        d = np.ascontiguousarray((D / nrm).T)
    if options.limit_shape != "cone":
        raise BadInputError(
            "the batched solver implements the cone reading only; use serpentine_ik",
            field="limit_shape",
        )
    C, S, CL = _cone_tables(lim)
    tol = options.tolerance
    fwd = bool(options.forward_cones)
    W = int(options.stall_window)
    ratio = options.stall_ratio

    out_nodes = np.array(P0, dtype=float)  # (B, N+1, 3) copy
    out_it = np.zeros(B, dtype=np.int64)
    out_conv = np.zeros(B, dtype=bool)

    P = np.ascontiguousarray(P0.transpose(1, 2, 0))  # (N+1, 3, B)
    t = np.ascontiguousarray(T.T)
    e = P[N] - t
    err = np.sqrt(_dot(e * e, 0))
    out_err = err.copy()
    done = (err <= tol) & _vstate_ok(P, L, CL, h, d)
    out_conv[done] = True
    keep = ~done
    act = np.flatnonzero(keep)
    P, t, err = P[..., keep], t[:, keep], err[keep]
    d = None if d is None else d[:, keep]
    hist = np.empty((max(W, 1), err.size))  # ring buffer of the last W errors
    hist[0] = err
    since = np.zeros(err.size, dtype=np.int64)  # stall window start (tip cone flips)
    prev_ok = np.full(err.size, -1, dtype=np.int8)  # -1: no iteration yet
    for it in range(1, options.max_iterations + 1):
        if act.size == 0:
            break
        P, err, ok = _viterate(P, t, L, C, S, CL, h, d, fwd)
        ok = np.broadcast_to(ok, err.shape)
        since[(prev_ok >= 0) & (ok != (prev_ok == 1))] = it
        prev_ok = ok.astype(np.int8)
        conv = (err <= tol) & ok
        fin = conv
        if W and it >= W:
            fin = fin | ((it - since >= W) & (err > ratio * hist[it % W]))
        if W:
            hist[it % W] = err
        if it == options.max_iterations:
            fin = np.ones_like(conv)
        if fin.any():
            rows = act[fin]
            out_nodes[rows] = P[..., fin].transpose(2, 0, 1)
            out_it[rows] = it
            out_err[rows] = err[fin]
            out_conv[rows] = conv[fin]
            keep = ~fin
            act = act[keep]
            P, t, err, hist = P[..., keep], t[:, keep], err[keep], hist[:, keep]
            since, prev_ok = since[keep], prev_ok[keep]
            if d is not None:
                d = d[:, keep]
    return {"nodes": out_nodes, "iterations": out_it, "error": out_err, "converged": out_conv}
