"""Plots: matplotlib drawings of corners, paths and results (imported only here).

Library code does not draw; the command line, the demo, the scripts and the notebooks
call these, so the overview figure and every notebook figure look alike: the colours
come from :mod:`hrm_opt.apps.style`, lengths are drawn in millimetres with the unit on
every axis, each path carries its swept link radius as a band, and overlaid paths get
their own dash pattern and width so that coincident ones stay visible.

- :func:`plot_envelope`: one corner's 3DSE in its corner plane (Fig. 9).
- :func:`draw_obstacles`, :func:`draw_result`, :func:`top_view`: a problem's obstacles
  and results in a plane view; :func:`overview_figure`: one panel per method.
- :func:`clearance_profile`, :func:`plot_clearance_profiles`: the certified clearance
  along a traverse.
- :func:`plot_distributions`: per-method distributions (solve times, lengths).
- :func:`save_figure`: write a figure whole or not at all.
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

__all__ = [
    "clearance_profile",
    "draw_obstacles",
    "draw_result",
    "overview_figure",
    "plot_clearance_profiles",
    "plot_distributions",
    "plot_envelope",
    "save_figure",
    "top_view",
]

#: millimetres per metre: the figures draw lengths in mm
MM = 1e3
#: the two world axes of each plane view
_PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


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
    kwargs.setdefault("bbox_inches", "tight")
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


def _plane(plane: str) -> tuple[int, int]:
    if plane not in _PLANES:
        from hrm_opt.exceptions import BadInputError

        raise BadInputError(f"must be one of {sorted(_PLANES)}, got {plane!r}", field="plane")
    return _PLANES[plane]


def _label_axes(ax: Any, plane: str) -> None:
    i, j = plane
    ax.set_xlabel(f"{i} [mm]")
    ax.set_ylabel(f"{j} [mm]")
    ax.set_aspect("equal")


def draw_obstacles(ax: Any, problem: Any, plane: str = "xy", resolution: int = 32) -> Any:
    """Fill the obstacles' shadows on a plane (every triangle projected, one opaque colour).

    Parameters
    ----------
    ax : matplotlib Axes
    problem : Problem
    plane : {"xy", "xz", "yz"}
        The view: ``"xy"`` from above.
    resolution : int
        Facets per circle of the analytic shapes.

    Returns
    -------
    matplotlib PolyCollection or None (no obstacles)
    """
    from matplotlib.collections import PolyCollection

    from hrm_opt.apps.style import COLORS

    i, j = _plane(plane)
    tris = []
    c = COLORS["obstacle"]
    for o in problem.scene.obstacles:
        if o.kind == "points":  # a sensed cloud: its points
            w = o.world_points
            ax.scatter(w[:, i] * MM, w[:, j] * MM, s=0.5, color=c, lw=0, rasterized=True)
            continue
        v, f = o.triangles(resolution)
        tris.append(v[f][:, :, (i, j)] * MM)
    if not tris:
        ax.autoscale_view()
        _label_axes(ax, plane)
        return None
    coll = PolyCollection(np.concatenate(tris), facecolors=c, edgecolors=c, linewidths=0.3)
    coll.set_label("obstacles")
    ax.add_collection(coll)
    ax.autoscale_view()
    _label_axes(ax, plane)
    return coll


def _capsules_path(segments: np.ndarray, radius: float, n_arc: int = 10):
    """One matplotlib Path of the planar capsules ``(S, 2, 2)`` [mm] of ``radius`` [mm]:
    all counter-clockwise, so the non-zero fill draws their union in one even tint."""
    from matplotlib.path import Path as MplPath

    a, b = segments[:, 0], segments[:, 1]
    d = b - a
    ang = np.arctan2(d[:, 1], d[:, 0])[:, None]
    t = np.linspace(-np.pi / 2, np.pi / 2, n_arc)[None, :]
    front = b[:, None, :] + radius * np.stack([np.cos(ang + t), np.sin(ang + t)], axis=2)
    back = a[:, None, :] + radius * np.stack([np.cos(ang + t + np.pi), np.sin(ang + t + np.pi)], 2)
    rings = np.concatenate([front, back, front[:, :1]], axis=1)  # (S, 2 n_arc + 1, 2)
    codes = np.full(rings.shape[1], MplPath.LINETO, dtype=np.uint8)
    codes[0], codes[-1] = MplPath.MOVETO, MplPath.CLOSEPOLY
    return MplPath(rings.reshape(-1, 2), np.tile(codes, len(rings)))


def swept_segments(problem: Any, result: Any, n_configs: int = 150) -> np.ndarray:
    """The link axes the arm occupies along a result, ``(S, 2, 3)`` [m].

    The links of ``n_configs`` configurations spread over the motion (``result.q``); a
    result without configurations (a failed plan) gives the segments of its node path.
    """
    q = getattr(result, "q", None)
    if q is not None and len(q):
        q = np.asarray(q, dtype=float)
        q = q[np.all(np.isfinite(q), axis=1)]
    if q is not None and len(q):
        pick = np.unique(np.linspace(0, len(q) - 1, min(n_configs, len(q))).round().astype(int))
        segs = []
        for k in pick:
            P = problem.robot.nodes(q[k])
            segs.append(np.stack([P[:-1], P[1:]], axis=1))
        return np.concatenate(segs)
    P = _tip_path(problem, result)
    if P is None or len(P) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([P[:-1], P[1:]], axis=1)


def _tip_path(problem: Any, result: Any) -> np.ndarray | None:
    """The node path up to where the tip stops [m] (the last node may lie past the goal)."""
    if getattr(result, "nodes", None) is None:
        return None
    from hrm_opt.geometry.tracking import NodePath

    nodes = np.asarray(result.nodes, dtype=float)
    if len(nodes) < 2:
        return nodes
    end = NodePath(nodes, problem.robot.link_length, result.goal_fraction).end
    return np.vstack([nodes[:-1], end])


def draw_result(
    ax: Any,
    problem: Any,
    result: Any,
    *,
    plane: str = "xy",
    index: int = 0,
    band: bool = True,
    label: str | None = None,
    color: str | None = None,
    lw: float = 1.6,
) -> None:
    """Draw one traverse result: its swept link radius as a tinted band and its node path
    (up to where the tip stops) as a line with node markers; a failed result's binding
    corner is circled when the method reports it.

    Parameters
    ----------
    ax : matplotlib Axes
    problem, result : Problem, Result
    plane : {"xy", "xz", "yz"}
    index : int
        Position among the overlaid results: picks the dash pattern
        (:data:`~hrm_opt.apps.style.LINE_STYLES`).
    band : bool
        Draw the region the links sweep, grown by the link radius ``d_w``.
    label : str, optional
        Legend label (default: method, status, length in mm).
    color : str, optional
        Default: the method's registered colour.
    lw : float
        Line width [pt].
    """
    from matplotlib.patches import PathPatch

    from hrm_opt.apps.style import COLORS, LINE_STYLES, method_color

    i, j = _plane(plane)
    c = color or method_color(result.method)
    if band:
        segs = swept_segments(problem, result)[:, :, (i, j)] * MM
        if len(segs):
            path = _capsules_path(segs, problem.robot.link_radius * MM)
            ax.add_patch(PathPatch(path, facecolor=c, edgecolor="none", alpha=0.22, zorder=1))
    P = _tip_path(problem, result)
    if P is None:
        return
    if label is None:
        label = result.method + ("" if result.success else f" ({result.status.value})")
        if np.isfinite(result.path_length_m):
            label += f", {MM * result.path_length_m:.0f} mm"
    ls = LINE_STYLES[index % len(LINE_STYLES)]
    ax.plot(P[:, i] * MM, P[:, j] * MM, color=c, ls=ls, lw=lw, marker="o", ms=2.5,
            label=label, zorder=3)  # fmt: skip
    cert = getattr(result, "certificate", None) or {}
    pair = cert.get("clearance_points") or []
    if not result.success and cert.get("status") == "collision" and len(pair) == 2:
        p = np.asarray(pair[0], dtype=float) * MM
        what = (
            f"collision: {cert.get('clearance_link', '')} vs {cert.get('clearance_obstacle', '')}"
        )
        ax.plot(p[i], p[j], "X", ms=9, color=COLORS["failure"], mec="k", mew=0.6, zorder=4,
                label=what)  # fmt: skip
    corner = (getattr(result, "stats", None) or {}).get("failed_corner")
    if corner is not None and not result.success and 0 <= int(corner) < len(result.nodes):
        p = np.asarray(result.nodes[int(corner)], dtype=float) * MM
        ax.plot(p[i], p[j], "o", ms=14, mfc="none", mec=COLORS["failure"], mew=2,
                label=f"failing corner T{int(corner)}", zorder=4)  # fmt: skip


def _limits(problem: Any, results: Any, plane: str, pad: float = 0.03, around: float = 0.15):
    """``(lo, hi)`` [mm] of what a plane view shows on its two axes: the paths and the goal
    with ``around`` [m] of their surroundings, within the box of the obstacles, goal and
    paths grown by ``pad`` [m] (without paths: that whole box)."""
    i, j = _plane(plane)
    paths = []
    goal = getattr(problem.task, "goal", None)
    if goal is not None:
        paths.append(np.asarray(goal, float)[None])
    for r in results:
        P = _tip_path(problem, r)
        if P is not None:
            paths.append(P)
    scene = [o.triangles(8)[0] for o in problem.scene.obstacles]
    if not paths and not scene:
        return None
    X = np.concatenate(paths + scene)[:, (i, j)]
    lo, hi = X.min(axis=0) - pad, X.max(axis=0) + pad
    if len(paths) > (goal is not None):  # at least one path: its neighbourhood only
        Y = np.concatenate(paths)[:, (i, j)]
        lo, hi = np.maximum(lo, Y.min(axis=0) - around), np.minimum(hi, Y.max(axis=0) + around)
    return lo * MM, hi * MM


def _frame(ax: Any, problem: Any, results: Any, plane: str) -> None:
    lim = _limits(problem, results, plane)
    if lim is not None:
        ax.set_xlim(lim[0][0], lim[1][0])
        ax.set_ylim(lim[0][1], lim[1][1])


def top_view(
    ax: Any,
    problem: Any,
    results: Any = (),
    *,
    plane: str = "xy",
    band: bool = True,
    reference: bool = True,
    others: Any = (),
    legend: bool = True,
) -> Any:
    """A plane view of a traverse: obstacles, the reference curve, the results (each with
    its band and dash pattern, widest first so coincident paths show as stripes), the
    goal; ``others`` are drawn as thin grey lines behind (context in small multiples).

    Returns
    -------
    matplotlib Axes
    """
    from hrm_opt.apps.style import COLORS

    i, j = _plane(plane)
    results = list(results)
    draw_obstacles(ax, problem, plane)
    for r in others:
        P = _tip_path(problem, r)
        if P is not None:
            ax.plot(P[:, i] * MM, P[:, j] * MM, color="0.55", lw=0.8, zorder=2)
    if reference:
        ref = next(
            (r.reference for r in results if getattr(r, "reference", None) is not None), None
        )
        if ref is not None:
            ref = np.asarray(ref, dtype=float)
            ax.plot(ref[:, i] * MM, ref[:, j] * MM, ls=":", color=COLORS["reference"], lw=1.2,
                    label="reference curve", zorder=2)  # fmt: skip
    n = len(results)
    for k, r in enumerate(results):
        draw_result(ax, problem, r, plane=plane, index=k, band=band, lw=1.2 + 1.4 * (n - 1 - k))
    goal = getattr(problem.task, "goal", None)
    if goal is not None:
        g = np.asarray(goal, dtype=float) * MM
        ax.plot(g[i], g[j], "*", color=COLORS["goal"], ms=11, label="goal", zorder=5)
    _frame(ax, problem, results, plane)
    _label_axes(ax, plane)
    if legend:
        ax.legend(fontsize=7, loc="best", framealpha=0.9)
    return ax


def _result_title(r: Any) -> str:
    parts = [r.method, r.status.value]
    if np.isfinite(r.path_length_m):
        parts.append(f"{MM * r.path_length_m:.0f} mm long")
    if np.isfinite(r.min_clearance_m):
        parts.append(f"clearance {MM * r.min_clearance_m:.1f} mm")
    return ", ".join(parts)


def overview_figure(problem: Any, results: Any, *, plane: str = "xy", columns: int = 2) -> Any:
    """Small multiples of a traverse: one panel per result (its band, path and status in
    the title), the other results as thin grey lines for comparison, one shared legend.

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib.pyplot as plt

    results = list(results)
    cols = max(1, min(int(columns), len(results)))
    rows = max(1, -(-len(results) // cols))
    lim = _limits(problem, results, plane)
    ratio = (
        0.6
        if lim is None
        else float(np.clip((lim[1][1] - lim[0][1]) / (lim[1][0] - lim[0][0]), 0.2, 2.0))
    )
    width = 4.6 if cols > 1 else 7.0
    size = (width * cols, ((width - 0.7) * ratio + 0.55) * rows + 0.6)  # [in]
    fig, axs = plt.subplots(rows, cols, figsize=size, squeeze=False, sharex=True, sharey=True,
                            layout="constrained")  # fmt: skip
    for k, ax in enumerate(axs.flat):
        if k >= len(results):
            ax.set_axis_off()
            continue
        r = results[k]
        others = [o for o in results if o is not r]
        top_view(ax, problem, [r], plane=plane, others=others, legend=False)
        ax.set_title(_result_title(r), fontsize=9, color="k" if r.success else "#b00000")
        marks = [(h, t) for h, t in zip(*ax.get_legend_handles_labels(), strict=True)
                 if t.startswith(("collision", "failing corner"))]  # fmt: skip
        if marks:
            ax.legend(*zip(*marks, strict=True), fontsize=7, loc="lower right", framealpha=0.9)
        if k % cols:
            ax.set_ylabel("")
        if k < len(results) - cols:
            ax.set_xlabel("")
    _frame(axs.flat[0], problem, results, plane)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from hrm_opt.apps.style import COLORS

    handles = [
        Patch(color=COLORS["obstacle"], label="obstacles"),
        Patch(
            color="0.6",
            alpha=0.35,
            label=f"swept links (radius {MM * problem.robot.link_radius:.0f} mm)",
        ),
        Line2D([], [], color=COLORS["reference"], ls=":", label="reference curve"),
        Line2D([], [], color="0.55", lw=0.8, label="the other methods"),
        Line2D([], [], color=COLORS["goal"], marker="*", ls="none", ms=10, label="goal"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3 if cols < 2 else 5, fontsize=8,
               frameon=False)  # fmt: skip
    view = "above" if plane == "xy" else f"the {plane} plane"
    fig.suptitle(f"{problem.name}: the methods' paths, seen from {view}", fontsize=11)
    return fig


def clearance_profile(problem: Any, result: Any, n_samples: int = 200, certifier: Any = None):
    """The certified clearance along a traverse: the smallest robot-obstacle distance at
    ``n_samples`` of its configurations (the certifier's own distance query).

    Returns
    -------
    d : (n,) array
        Base travel ``d_B`` of the samples [m].
    clearance : (n,) array
        Smallest signed distance at each [m].
    """
    if getattr(result, "q", None) is None or len(result.q) == 0:
        return np.zeros(0), np.zeros(0)
    if certifier is None:
        from hrm_opt.certify.certifier import Certifier

        certifier = Certifier(problem)
    q = np.asarray(result.q, dtype=float)
    d = (
        np.asarray(result.d, dtype=float)
        if result.d is not None
        else np.arange(len(q), dtype=float)
    )
    pick = np.unique(np.linspace(0, len(q) - 1, min(int(n_samples), len(q))).round().astype(int))
    c = np.array([certifier.clearances(q[k])[0] for k in pick])
    return d[pick], c


def plot_clearance_profiles(
    ax: Any, problem: Any, results: Any, margin: float | None = None
) -> Any:
    """Clearance [mm] over base travel ``d_B`` [mm] for each result with a motion, in the
    methods' colours and dash patterns, with ``margin`` [m] as a red line (default: the
    task's margin, else 0, where the certifier calls contact)."""
    from hrm_opt.apps.style import COLORS, LINE_STYLES, method_color
    from hrm_opt.certify.certifier import Certifier

    cert = Certifier(problem)
    k, lows, highs = 0, [], []
    for r in results:
        d, c = clearance_profile(problem, r, certifier=cert)
        if not len(d):
            continue
        lows.append(c.min())
        highs.append(c.max())
        ax.plot(d * MM, c * MM, color=method_color(r.method), ls=LINE_STYLES[k % len(LINE_STYLES)],
                lw=1.4, label=r.method)  # fmt: skip
        k += 1
    if margin is None:  # a reach task has its own; a traverse's certifier checks contact
        margin = getattr(problem.task, "margin", 0.0)
    what = f"margin {MM * margin:.0f} mm" if margin > 0 else "contact (0 mm)"
    ax.axhline(MM * margin, color=COLORS["margin"], lw=0.8, ls="--", label=what)
    if lows:  # the approach from outside is far from everything: keep the tight part in view
        top = min(max(highs), max(0.05, 5 * max(min(lows), 0.0)))
        ax.set_ylim(MM * min(min(lows), margin) - 3.0, MM * top)
    ax.set_xlabel("base travel d_B [mm]")
    ax.set_ylabel("clearance [mm]")
    ax.legend(fontsize=7)
    return ax


def plot_distributions(
    ax: Any, values: dict, *, unit: str = "ms", scale: float = 1e3, log: bool = True
) -> Any:
    """One box per method of ``values`` (``{method: [value, ...]}``, e.g. solve times [s]),
    the samples as dots over it, ``n`` under each box; drawn in ``unit`` (``scale`` times
    the values)."""
    from hrm_opt.apps.style import method_color

    names = list(values)
    data = [np.asarray(values[m], dtype=float) * scale for m in names]
    ticks = [f"{m}\nn = {len(v)}" for m, v in zip(names, data, strict=True)]
    bp = ax.boxplot(data, tick_labels=ticks, widths=0.5, showfliers=False, patch_artist=True)
    rng = np.random.default_rng(0)
    for k, (m, v) in enumerate(zip(names, data, strict=True)):
        bp["boxes"][k].set(facecolor=method_color(m), alpha=0.35)
        ax.plot(k + 1 + rng.uniform(-0.15, 0.15, len(v)), v, ".", color=method_color(m), ms=4)
    if log:
        ax.set_yscale("log")
    return ax
