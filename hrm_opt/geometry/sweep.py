"""A brute-force reference for the exact 3DSE: the sweep of link positions itself.

Written independently of the slide-parameter closed forms of
:mod:`hrm_opt.geometry.envelope`: link positions by the sine rule on a dense grid of the
link angle, distances to them refined by a bounded 1-D minimisation.
:func:`tightness_gap` measures how exactly the closed-form boundary of the 3DSE section
matches that sweep (quoted in the tests and in ``hrm-opt bench``).
"""

from __future__ import annotations

import math

import numpy as np

from hrm_opt.geometry.corner_plane import _Corner2D, _sample_pieces
from hrm_opt.geometry.envelope import _check_alpha, _check_positive

__all__ = ["tightness_gap"]


def _swept_segments(alpha: float, L: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Link positions by the sine rule on a uniform grid of the link angle beta.

    Written independently of the slide-parameter formulas used everywhere else.
    """
    if alpha == 0.0:
        a = np.linspace(L, 0.0, n)
        b = L - a
    else:
        beta = np.linspace(0.0, alpha, n)
        a = L * np.sin(alpha - beta) / math.sin(alpha)
        b = L * np.sin(beta) / math.sin(alpha)
    rear = np.stack([-a, np.zeros_like(a)], axis=1)
    front = b[:, None] * np.array([math.cos(alpha), math.sin(alpha)])
    return rear, front


def _refined_sweep_dist(alpha: float, L: float, q: np.ndarray, n: int = 4001) -> np.ndarray:
    """Distance of points (m, 2) to the union of swept link centrelines: dense beta grid,
    then a bounded scalar minimisation around the best grid position (independent of
    the envelope formulas)."""
    from scipy.optimize import minimize_scalar

    rear, front = _swept_segments(alpha, L, n)
    d = front - rear
    ll = np.maximum(np.sum(d * d, axis=1), 1e-300)
    out = np.empty(len(q))
    for s in range(0, len(q), 64):
        qq = q[s : s + 64, None, :] - rear[None]
        t = np.clip(np.sum(qq * d[None], axis=2) / ll, 0.0, 1.0)
        dd = np.linalg.norm(qq - t[..., None] * d[None], axis=2)
        out[s : s + 64] = np.min(dd, axis=1)
        if alpha == 0.0:
            continue
        for i, k in enumerate(np.argmin(dd, axis=1)):
            lo = alpha * max(k - 1, 0) / (n - 1)
            hi = alpha * min(k + 1, n - 1) / (n - 1)
            pt = q[s + i]

            def fn(beta, pt=pt):
                a = L * math.sin(alpha - beta) / math.sin(alpha)
                b = L * math.sin(beta) / math.sin(alpha)
                r0 = np.array([-a, 0.0])
                e = b * np.array([math.cos(alpha), math.sin(alpha)]) - r0
                tt = min(max(float(np.dot(pt - r0, e) / max(e @ e, 1e-300)), 0.0), 1.0)
                return float(np.linalg.norm(pt - r0 - tt * e))

            res = minimize_scalar(fn, bounds=(lo, hi), method="bounded", options={"xatol": 1e-14})
            out[s + i] = min(out[s + i], float(res.fun))
    return out


def tightness_gap(alpha: float, link_length: float, link_radius: float, n: int = 400) -> float:
    """Worst tightness gap of the exact 3DSE section against a brute-force sweep.

    ``n`` points on the boundary of ``Omega`` (from the exact boundary pieces) are
    compared with the distance to the union of swept link centrelines computed by
    brute force (sine-rule positions on a dense ``beta`` grid, refined by a bounded
    1-D minimisation): every boundary point should lie exactly ``d_w`` from the sweep,
    i.e. on the boundary of some swept capsule section and inside none.

    Returns
    -------
    float
        ``max |dist(q, sweep) - d_w|`` over the boundary samples, [m].
    """
    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    poly = _sample_pieces(_Corner2D(a, L).boundary(r), int(n))
    d = _refined_sweep_dist(a, L, poly)
    return float(np.max(np.abs(d - r)))
