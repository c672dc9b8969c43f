"""Exact planar geometry of one corner in its corner-plane frame (slide parameter ``u``).

:class:`_Corner2D` holds the closed forms of the link family sliding through a corner of
deflection ``alpha`` - envelope, link ends, curvature, the exact minimisation of the
line family and the distance to the swept centreline region ``S`` - and the exact
boundary of ``Omega = S (+) disk(d_w)`` as pieces (lines, arcs, the offset curve). The
derivation is in :mod:`hrm_opt.geometry.envelope`, which builds the public 3DSE on it.
"""

from __future__ import annotations

import math

import numpy as np

# sigma = sin(alpha/2) below which planar queries use the straight-segment formulas
_SIGMA_ZERO = 1e-12
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(64)


def _seg_dist(qx, qy, ax, ay, bx, by):
    """Distance of points to the segment a-b (vectorised over q)."""
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    px, py = qx - ax, qy - ay
    if ll == 0.0:
        return np.hypot(px, py)
    t = np.clip((px * dx + py * dy) / ll, 0.0, 1.0)
    return np.hypot(px - t * dx, py - t * dy)


class _Corner2D:
    """Exact planar queries for one corner (deflection ``alpha``, link length ``L``)."""

    def __init__(self, alpha: float, L: float):
        self.alpha = float(alpha)
        self.L = float(L)
        self.sigma = math.sin(0.5 * alpha)
        self.kappa = math.cos(0.5 * alpha)
        self.s2 = self.sigma * self.sigma
        self.sin_a = math.sin(alpha)
        self.cos_a = math.cos(alpha)
        self.h = L * self.sigma / (2.0 * self.kappa)
        self.straight = self.sigma < _SIGMA_ZERO
        self.wide = alpha > 0.5 * math.pi
        self.u_max = self.kappa / self.sigma if self.wide else 1.0
        self.a_max = L / self.sin_a if self.wide else L
        self.beta0 = max(0.0, alpha - 0.5 * math.pi)
        self.p1 = np.array([-self.a_max, 0.0])
        self.p2 = self.a_max * np.array([self.cos_a, self.sin_a])

    # -- frames -------------------------------------------------------------------------
    def to_bis(self, x, y):
        return self.kappa * x + self.sigma * y, -self.sigma * x + self.kappa * y

    def from_bis(self, xb, yb):
        return self.kappa * xb - self.sigma * yb, self.sigma * xb + self.kappa * yb

    # -- closed forms -------------------------------------------------------------------
    def w(self, u):
        return np.sqrt(np.maximum(1.0 - self.s2 * u * u, 0.0))

    def env(self, u):
        u = np.asarray(u, dtype=float)
        w = self.w(u)
        xb = self.L / (2.0 * self.kappa) * u * (2.0 - self.s2 * (1.0 + u * u))
        yb = self.h * (1.0 + u * u) * w
        x, y = self.from_bis(xb, yb)
        return np.stack([x, y], axis=-1)

    def sin_cos_beta(self, u):
        w = self.w(u)
        return self.sigma * (w + self.kappa * u), self.kappa * w - self.s2 * u

    def normal(self, u):
        sb, cb = self.sin_cos_beta(np.asarray(u, dtype=float))
        return np.stack([-sb, cb], axis=-1)

    def direction(self, u):
        sb, cb = self.sin_cos_beta(np.asarray(u, dtype=float))
        return np.stack([cb, sb], axis=-1)

    def rear_front(self, u):
        w = self.w(u)
        return (
            self.L * (w - self.kappa * u) / (2.0 * self.kappa),
            self.L * (w + self.kappa * u) / (2.0 * self.kappa),
        )

    def rho_sigma(self, u):
        """``rho(u) * sigma`` (regular at alpha = 0), [m]."""
        return self.L * (2.0 - self.s2 - 3.0 * self.s2 * u * u) / (2.0 * self.kappa)

    def offset(self, u, r):
        return self.env(u) + r * self.normal(u)

    def offset_deriv(self, u, r):
        """``dQ/du`` of the offset ``Q = X + r n``, [m]."""
        u = np.asarray(u, dtype=float)
        fac = (self.rho_sigma(u) - r * self.sigma) / self.w(u)
        return fac[..., None] * self.direction(u)

    # -- minimisation of the line family ------------------------------------------------
    def _f(self, xb, yb, u):
        return -xb * self.sigma * u + yb * self.w(u) - self.h * (1.0 - u * u)

    def candidates(self, xb, yb, lo: float, hi: float) -> np.ndarray:
        """All local minimisers of ``f(u; x', y')`` over ``[lo, hi]``, shape (3, m).

        ``f''(u) = 2h - y' sigma^2 / w^3`` decreases with ``|u|`` for ``y' > 0``, so ``f``
        is convex on ``|u| < u_c`` and concave outside: the local minima are ``lo``,
        ``hi`` and the minimum of the convex part (safeguarded Newton on ``f'``). Since
        ``d|p - X(u)|^2/du = 2 rho(u) f'(u)`` with ``rho > 0``, they are also the local
        minima of the distance to the envelope.
        """
        xb = np.asarray(xb, dtype=float)
        yb = np.asarray(yb, dtype=float)
        m = xb.shape[0]
        s, L = self.sigma, self.L
        gamma = yb * s * self.kappa / L
        uc = np.full(m, np.inf)
        pos = gamma > 0.0
        uc[gamma >= 1.0] = -np.inf
        mid = pos & (gamma < 1.0)
        uc[mid] = np.sqrt(np.maximum(1.0 - np.cbrt(gamma[mid]) ** 2, 0.0)) / s
        j0 = np.maximum(lo, -uc)
        j1 = np.minimum(hi, uc)
        has = j0 < j1
        uj = np.full(m, float(lo))
        if np.any(has):
            idx = np.nonzero(has)[0]
            uj[idx] = self._convex_min(xb[idx], yb[idx], j0[idx], j1[idx])
        return np.stack([np.full(m, float(lo)), np.full(m, float(hi)), uj])

    def min_f(self, xb, yb, lo: float, hi: float) -> np.ndarray:
        """Global minimum of ``f(u; x', y')`` over ``[lo, hi]``, shape (m,)."""
        xb = np.asarray(xb, dtype=float)
        yb = np.asarray(yb, dtype=float)
        if self.straight:
            return yb.copy()
        cu = self.candidates(xb, yb, lo, hi)
        return np.min(self._f(xb[None, :], yb[None, :], cu), axis=0)

    def _fprime(self, xb, yb, u):
        w = np.sqrt(1.0 - self.s2 * u * u)
        return -xb * self.sigma - yb * self.s2 * u / w + 2.0 * self.h * u

    def _convex_min(self, xb, yb, a, b):
        s, s2, h = self.sigma, self.s2, self.h
        fa, fb = self._fprime(xb, yb, a), self._fprime(xb, yb, b)
        out = np.where(fa >= 0.0, a, b)
        act = np.nonzero((fa < 0.0) & (fb > 0.0))[0]
        if act.size == 0:
            return out
        xb_, yb_ = xb[act], yb[act]
        lo, hi = a[act].copy(), b[act].copy()
        # small-alpha estimate of the stationary point, then safeguarded Newton
        u = np.clip(xb_ / (self.L / self.kappa - yb_ * s), lo, hi)
        u = np.where((u > lo) & (u < hi), u, 0.5 * (lo + hi))
        res = np.empty(act.size)
        live = np.arange(act.size)
        for _ in range(100):
            w = np.sqrt(1.0 - s2 * u * u)
            g = -xb_ * s - yb_ * s2 * u / w + 2.0 * h * u
            gp = 2.0 * h - yb_ * s2 / (w * w * w)
            lo = np.where(g < 0.0, u, lo)
            hi = np.where(g > 0.0, u, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                un = u - g / gp
            bad = ~((un > lo) & (un < hi))
            un = np.where(bad, 0.5 * (lo + hi), un)
            done = (np.abs(un - u) <= 1e-15) | (hi - lo <= 1e-15) | (g == 0.0)
            u = un
            if np.any(done):
                res[live[done]] = u[done]
                keep = ~done
                live, u, lo, hi = live[keep], u[keep], lo[keep], hi[keep]
                xb_, yb_ = xb_[keep], yb_[keep]
                if live.size == 0:
                    break
        if live.size:
            res[live] = u
        out[act] = res
        return out

    # -- membership and distance to the centreline region S ------------------------------
    def in_wedge(self, x, y):
        return (y >= 0.0) & (-self.sin_a * x + self.cos_a * y >= 0.0)

    def dist_polyline(self, x, y):
        """Distance to ``A u B = [P1, O] u [O, P2]`` (A on the x axis)."""
        am = self.a_max
        ex = x - np.clip(x, -am, 0.0)
        s = self.cos_a * x + self.sin_a * y
        t = self.cos_a * y - self.sin_a * x
        es = s - np.clip(s, 0.0, am)
        return np.sqrt(np.minimum(ex * ex + y * y, es * es + t * t))

    def _env_queries(self, x, y, xb, yb):
        """For points of the wedge: (in S, distance to the envelope E)."""
        cu = self.candidates(xb, yb, -self.u_max, self.u_max)
        if self.wide:
            cs = self.candidates(xb, yb, -1.0, 1.0)
        else:
            cs = cu
        fs = np.min(self._f(xb[None, :], yb[None, :], cs), axis=0)
        tol = 1e-13 * self.L
        in_t = (yb <= self.a_max * self.sigma + tol) & (np.abs(xb) <= self.a_max * self.kappa + tol)
        ins = in_t & (fs <= 0.0)
        pts = self.env(cu)  # (3, m, 2)
        de = np.min(np.hypot(x[None, :] - pts[..., 0], y[None, :] - pts[..., 1]), axis=0)
        return ins, de

    def dist_S(self, x, y):
        """Exact in-plane distance of points to the swept centreline region ``S``.

        Outside the wedge ``W`` the nearest point of ``S`` lies on the polyline
        (``S`` lies in the quadrant at each end joint); inside it is the polyline or
        the envelope ``E``, whose local minimisers :meth:`candidates` enumerates.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        d = self.dist_polyline(x, y)
        if self.straight:
            return d
        inw = np.nonzero(self.in_wedge(x, y))[0]
        if inw.size == 0:
            return d
        xi, yi = x[inw], y[inw]
        xb, yb = self.to_bis(xi, yi)
        ins, de = self._env_queries(xi, yi, xb, yb)
        d[inw] = np.where(ins, 0.0, np.minimum(d[inw], de))
        return d

    def contains(self, x, y, r):
        """In-plane membership ``dist(q, S) <= r`` (vectorised, with quick tests)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        out = np.zeros(x.shape, dtype=bool)
        xmin = min(self.p1[0], self.p2[0]) - r
        xmax = max(0.0, self.p2[0]) + r
        ymax = self.p2[1] + r
        idx = np.nonzero((x >= xmin) & (x <= xmax) & (y >= -r) & (y <= ymax))[0]
        if idx.size == 0:
            return out
        xc, yc = x[idx], y[idx]
        xb, yb = self.to_bis(xc, yc)
        inw = self.in_wedge(xc, yc)
        # W below y' = h lies under the envelope's lowest point: inside S
        acc = inw & (yb <= self.h)
        left = np.nonzero(~acc)[0]
        near = self.dist_polyline(xc[left], yc[left]) <= r
        acc[left[near]] = True
        if not self.straight:
            rest = left[~near]
            rest = rest[inw[rest] & (yb[rest] <= self.a_max * self.sigma + r)]
            if rest.size:
                ins, de = self._env_queries(xc[rest], yc[rest], xb[rest], yb[rest])
                acc[rest] = ins | (de <= r)
        out[idx] = acc
        return out

    # -- boundary of Omega = S (+) disk(r) ----------------------------------------------
    def boundary(self, r: float) -> list[_Piece]:
        """Exact boundary of ``Omega`` as CCW pieces (lines, arcs, offset curve)."""
        a = self.alpha
        p1, p2 = self.p1, self.p2
        nout = np.array([self.sin_a, -self.cos_a])  # outward normal of the outgoing side
        pieces: list[_Piece] = [
            _Line(np.array([p1[0], -r]), np.array([0.0, -r])),
        ]
        if a > 0.0:
            pieces.append(_Arc(np.zeros(2), r, -0.5 * math.pi, a - 0.5 * math.pi))
        pieces.append(_Line(r * nout, p2 + r * nout))
        us, th1 = self.junction(r)
        th2 = math.pi + a - th1  # mirror image of the rear junction angle
        pieces.append(_Arc(p2, r, a - 0.5 * math.pi, th2))
        if us is not None and us > 0.0:
            pieces.append(_Offset(self, r, us, -us))
        pieces.append(_Arc(p1, r, th1, 1.5 * math.pi))
        return pieces

    def swallowtail(self, r: float) -> bool:
        """True when the end curvature radius is below ``r`` (offset needs trimming)."""
        return bool(self.rho_sigma(self.u_max) < r * self.sigma)

    def junction(self, r: float) -> tuple[float | None, float]:
        """Valid offset range ``[-u_s, u_s]`` and the rear end-circle junction angle.

        Returns ``(u_s, theta1)``: ``u_s = None`` when the offset curve is entirely
        inside ``Omega`` (the two end circles then meet on the bisector).
        """
        um = self.u_max
        if not self.swallowtail(r):
            return um, 0.5 * math.pi + self.beta0
        from scipy.optimize import brentq

        def F(u):  # inside (< 0) / outside (> 0) the rear joint's circle
            q = self.offset(np.array([u]), r)[0]
            return float(np.sum((q - self.p1) ** 2) - r * r)

        grid = np.linspace(-um, 0.0, 4001)
        q = self.offset(grid, r)
        fv = np.sum((q - self.p1) ** 2, axis=1) - r * r
        pos = np.nonzero(fv[1:] > 0.0)[0]
        if pos.size == 0:
            # whole offset inside: end circles meet on the bisector (x' = 0)
            yb = self.a_max * self.sigma + math.sqrt(max(r * r - (self.a_max * self.kappa) ** 2, 0))
            mx, my = self.from_bis(0.0, yb)
            th = math.atan2(my - self.p1[1], mx - self.p1[0])
            return None, th % (2.0 * math.pi)
        i = pos[0] + 1
        u_lo, u_hi = grid[i - 1], grid[i]
        us = brentq(F, u_lo, u_hi, xtol=1e-15, rtol=1e-15) if fv[i - 1] < 0.0 else u_lo
        m = self.offset(np.array([us]), r)[0]
        th = math.atan2(m[1] - self.p1[1], m[0] - self.p1[0]) % (2.0 * math.pi)
        return -us, th


# -- boundary pieces ----------------------------------------------------------------------
class _Piece:
    def sample(self, n: int) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def length(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def green(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class _Line(_Piece):
    def __init__(self, p0, p1):
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)

    def sample(self, n):
        t = np.linspace(0.0, 1.0, n)[:, None]
        return self.p0 + t * (self.p1 - self.p0)

    def length(self):
        return float(np.hypot(*(self.p1 - self.p0)))

    def green(self):
        return 0.5 * float(self.p0[0] * self.p1[1] - self.p1[0] * self.p0[1])


class _Arc(_Piece):
    def __init__(self, c, r, th0, th1):
        self.c, self.r, self.th0, self.th1 = np.asarray(c, float), float(r), th0, th1

    def sample(self, n):
        th = np.linspace(self.th0, self.th1, n)
        return self.c + self.r * np.stack([np.cos(th), np.sin(th)], axis=1)

    def length(self):
        return abs(self.th1 - self.th0) * self.r

    def green(self):
        r, (cx, cy), t0, t1 = self.r, self.c, self.th0, self.th1
        return 0.5 * (
            r * r * (t1 - t0)
            + r * (cx * (math.sin(t1) - math.sin(t0)) - cy * (math.cos(t1) - math.cos(t0)))
        )


class _Offset(_Piece):
    """Offset curve ``X(u) + r n(u)`` from ``u0`` to ``u1``."""

    def __init__(self, corner: _Corner2D, r: float, u0: float, u1: float):
        self.c, self.r, self.u0, self.u1 = corner, r, u0, u1

    def sample(self, n):
        return self.c.offset(np.linspace(self.u0, self.u1, n), self.r)

    def _quad(self, fn):
        u = 0.5 * (self.u0 + self.u1) + 0.5 * (self.u1 - self.u0) * _GAUSS_T
        return 0.5 * (self.u1 - self.u0) * float(np.sum(_GAUSS_W * fn(u)))

    def length(self):
        return abs(self._quad(lambda u: np.linalg.norm(self.c.offset_deriv(u, self.r), axis=1)))

    def green(self):
        def g(u):
            q = self.c.offset(u, self.r)
            dq = self.c.offset_deriv(u, self.r)
            return 0.5 * (q[:, 0] * dq[:, 1] - q[:, 1] * dq[:, 0])

        return self._quad(g)


def _sample_pieces(pieces: list[_Piece], n: int) -> np.ndarray:
    """Polygon (CCW, no repeated vertex) through all pieces with about ``n`` vertices."""
    lengths = np.array([p.length() for p in pieces])
    total = float(lengths.sum()) or 1.0
    out = []
    for p, ln in zip(pieces, lengths, strict=True):
        k = max(2, int(round(n * ln / total)) + 1)
        pts = p.sample(k)
        out.append(pts[:-1])
    poly = np.concatenate(out, axis=0)
    # drop (near-)duplicate consecutive vertices (zero-length pieces)
    keep = np.ones(len(poly), dtype=bool)
    step = np.linalg.norm(np.diff(poly, axis=0, append=poly[:1]), axis=1)
    keep[1:] = step[:-1] > 1e-12 * total
    return poly[keep]
