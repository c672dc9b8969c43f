"""Plots: matplotlib drawings of corners, paths and results (imported only here).

Library code does not draw; the command line, the demo, the scripts and the notebooks
call these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hrm_opt._files import atomic_write
from hrm_opt.geometry.corner_plane import _Corner2D
from hrm_opt.geometry.envelope import (
    SafetyEnvelope,
    _check_alpha,
    _check_positive,
    deviation_hausdorff,
    envelope_curve,
)
from hrm_opt.geometry.pipeline import _capsule_boundary

__all__ = ["plot_envelope", "save_figure"]


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """Write a matplotlib figure to ``path`` whole or not at all (a temporary file
    renamed into place); the format follows the name's ending (PNG without one).

    Parameters
    ----------
    fig : matplotlib Figure
    path : str or Path
    **kwargs
        Passed to ``Figure.savefig`` (``dpi``, ``bbox_inches``).
    """
    fmt = Path(path).suffix[1:].lower() or "png"
    return atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, **kwargs))


def plot_envelope(
    alpha: float,
    link_length: float,
    link_radius: float,
    ax: Any = None,
    n_positions: int = 7,
    scale: float = 1.0,
    color: str | None = None,
    label: str | None = None,
    show_links: bool = True,
    show_pipeline: bool = False,
    legend: bool = False,
) -> Any:
    """Draw one corner in its corner-plane frame (matplotlib, imported here only).

    Draws the reference polyline, ``n_positions`` link positions (centreline and
    capsule outline), the centreline envelope ``E``, the 3DSE section outline and,
    optionally, the pipeline section of radius ``L_H + d_w``.

    Parameters
    ----------
    alpha, link_length, link_radius : float
        Deflection [rad], ``L`` and ``d_w`` [m].
    ax : matplotlib Axes, optional
        Target axes (a new figure if omitted).
    n_positions : int
        Number of link positions drawn (0 for none).
    scale : float
        Factor applied to lengths (1000 draws in mm).
    color, label : str, optional
        Colour and legend label of the 3DSE outline.
    show_links, show_pipeline : bool
        Draw link positions / the pipeline section.
    legend : bool
        Label every element (reference path, link positions, centreline envelope,
        3DSE, pipeline), draw the legend and label the axes with their unit (mm when
        ``scale = 1000``, else m).

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt

    a = _check_alpha(alpha)
    L = _check_positive(link_length, "link_length")
    r = _check_positive(link_radius, "link_radius")
    if ax is None:
        _, ax = plt.subplots()
    c = _Corner2D(a, L)
    env = SafetyEnvelope(a, np.zeros(3), np.eye(3), L, r)
    s = float(scale)
    poly = np.vstack([[-L, 0.0], [0.0, 0.0], L * np.array([c.cos_a, c.sin_a])])

    def name(text):  # a legend label only for the first element of each kind
        return text if legend else None

    ax.plot(poly[:, 0] * s, poly[:, 1] * s, "k--", lw=1.0, label=name("reference path"))
    if show_links and n_positions > 0:
        a_, b_ = c.rear_front(np.linspace(-1.0, 1.0, int(n_positions)))
        for k, (ai, bi) in enumerate(zip(a_, b_, strict=True)):
            p0 = np.array([-ai, 0.0])
            p1 = bi * np.array([c.cos_a, c.sin_a])
            ax.plot([p0[0] * s, p1[0] * s], [p0[1] * s, p1[1] * s], color="0.55", lw=0.8,
                    label=name("link axis, sliding through") if k == 0 else None)  # fmt: skip
            cap = _capsule_boundary(p0, p1, r, 80)
            cap = np.vstack([cap, cap[:1]])
            ax.plot(cap[:, 0] * s, cap[:, 1] * s, color="0.8", lw=0.5,
                    label=name("link surface (radius d_w)") if k == 0 else None)  # fmt: skip
    e = envelope_curve(a, L, 200)
    ax.plot(e[:, 0] * s, e[:, 1] * s, color=color or "C1", lw=1.0, ls=":",
            label=name("centreline envelope E"))  # fmt: skip
    o = env.outline(600)
    o = np.vstack([o, o[:1]])
    ax.plot(o[:, 0] * s, o[:, 1] * s, color=color or "C0", lw=1.5,
            label=label or name("3DSE section"))  # fmt: skip
    if show_pipeline:
        R = deviation_hausdorff(a, L) + r
        for k, (p0, p1) in enumerate(((poly[0], poly[1]), (poly[1], poly[2]))):
            cap = _capsule_boundary(p0, p1, R, 200)
            cap = np.vstack([cap, cap[:1]])
            ax.plot(cap[:, 0] * s, cap[:, 1] * s, color="C3", lw=0.8, ls="-.",
                    label=name("pipeline section (L_H + d_w)") if k == 0 else None)  # fmt: skip
    ax.set_aspect("equal")
    if legend:
        unit = "mm" if s == 1000.0 else "m"
        ax.set_xlabel(f"x along the incoming link [{unit}]")
        ax.set_ylabel(f"y in the corner plane [{unit}]")
        ax.legend(loc="best", fontsize=7, framealpha=0.85)
    return ax
