"""Brute-force references shared by the 3DSE tests: the sweep of link positions itself.

Sine-rule link positions on a uniform grid of the link angle (the package's own brute
force, :mod:`hrm_opt.geometry.sweep`), with no slide-parameter formulas - independent of
:mod:`hrm_opt.geometry.envelope` and of the smooth form.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from hrm_opt.geometry.sweep import _swept_segments


def sweep(alpha, L, n):
    """Link positions (rear (n,2), front (n,2)) on a uniform grid of the link angle."""
    return _swept_segments(alpha, L, n)


def brute_dist(q, rear, front):
    d = front - rear
    ll = np.maximum(np.sum(d * d, 1), 1e-300)
    out = np.empty(len(q))
    for s in range(0, len(q), 128):
        qq = q[s : s + 128, None, :] - rear[None]
        t = np.clip(np.sum(qq * d[None], 2) / ll, 0.0, 1.0)
        out[s : s + 128] = np.min(np.linalg.norm(qq - t[..., None] * d[None], axis=2), 1)
    return out


def first_hits(pole, dirs, rear, front):
    """Distance along each ray from ``pole`` to the first swept segment it meets."""
    e = front - rear
    out = np.full(len(dirs), np.inf)
    for s in range(0, len(dirs), 64):
        d = dirs[s : s + 64, None, :]
        w = rear[None] - pole
        den = d[..., 0] * e[None, :, 1] - d[..., 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
            u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
        ok = (np.abs(den) > 1e-300) & (u >= 0.0) & (u <= 1.0) & (t > 0.0)
        out[s : s + 64] = np.min(np.where(ok, t, np.inf), axis=1)
    return out


def polyline_dist(q, poly):
    """Distance of points to a dense polyline (nearest vertex, then adjacent edges)."""
    tree = cKDTree(poly)
    _, k = tree.query(q)
    best = np.full(len(q), np.inf)
    for j in (-1, 0):
        a = poly[np.clip(k + j, 0, len(poly) - 1)]
        b = poly[np.clip(k + j + 1, 0, len(poly) - 1)]
        e = b - a
        ll = np.maximum(np.sum(e * e, 1), 1e-300)
        t = np.clip(np.sum((q - a) * e, 1) / ll, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - a - t[:, None] * e, axis=1))
    return best


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def corner_nodes(alpha, L, rng):
    R = random_rotation(rng)
    o = rng.normal(size=3)
    d1 = R[:, 0]
    d2 = R @ np.array([math.cos(alpha), math.sin(alpha), 0.0])
    return np.stack([o - L * d1, o, o + L * d2])
