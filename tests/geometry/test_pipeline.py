"""The virtual guiding pipeline and the size summary of a corner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrm_opt.geometry import pipeline as pl

DEG = math.pi / 180.0


def test_pipeline_radius_and_summary():
    L, r = 0.1, 0.02
    nodes = np.array([[0, 0, 0], [L, 0, 0], [L + L * math.cos(0.5), L * math.sin(0.5), 0]])
    nodes = np.vstack([nodes, nodes[-1] + [0, 0, L]])
    a2 = pl.deflection_angle(nodes[1], nodes[2], nodes[3])
    expect = max(pl.deviation_hausdorff(0.5, L), pl.deviation_hausdorff(a2, L)) + r
    assert pl.pipeline_radius(nodes, L, r) == pytest.approx(expect)
    assert pl.pipeline_radius(nodes[:2], L, r) == r
    s = pl.summarize(60 * DEG, L, r)
    assert s.deviation == pytest.approx(0.025)
    assert s.pipeline_radius == pytest.approx(0.045)
    assert s.pipeline_area > s.area and s.area_ratio > 1
    assert s.volume == pytest.approx(s.area * 2 * r)
    # pipeline section: closed form against the numeric union of two capsules
    a, R = 60 * DEG, 0.05
    closed = pl._pipeline_area(a, L, R)
    caps = [(np.array([-L, 0.0]), np.zeros(2)), (np.zeros(2), L * np.array([0.5, math.sqrt(0.75)]))]
    num = sum(
        pl._green_outside(
            pl._capsule_boundary(p, q, R, 20000),
            *caps[1 - k],
            R * (1 - 1e-9 if k == 0 else 1 + 1e-9),
        )
        for k, (p, q) in enumerate(caps)
    )
    assert closed == pytest.approx(num, rel=1e-4)
    # pipeline tube volume: closed form against slicing the section areas
    tt, ww = np.polynomial.legendre.leggauss(40)
    sl = 0.5 * math.pi * tt
    vol = (
        0.5
        * math.pi
        * sum(
            w * pl._pipeline_area(a, L, R * math.cos(x)) * R * math.cos(x)
            for x, w in zip(sl, ww, strict=True)
        )
    )
    assert pl._pipeline_volume(a, L, R) == pytest.approx(vol, rel=1e-6)
