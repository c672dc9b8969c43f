"""One colour table for the viewer and every figure (overview, notebooks, reports).

A method's colour is part of its registration (:func:`hrm_opt.methods.registry.method_color`);
everything else the viewer and the figures draw takes its colour from :data:`COLORS`, so a
method, an obstacle or a missed target looks the same in the browser, in ``overview.png``
and in the notebooks. Colours are ``"#rrggbb"`` strings; :func:`rgb` and :func:`hex_int`
convert them for matplotlib and meshcat.
"""

from __future__ import annotations

from hrm_opt.methods.registry import REFERENCE_COLOR, method_color

__all__ = ["COLORS", "LINE_STYLES", "hex_int", "method_color", "rgb"]

#: colours of what is not a method (the keys are what the viewer and the figures draw)
COLORS: dict[str, str] = {
    "arm": "#f28c0d",  # the robot's links (orange; no method uses it)
    "obstacle": "#8c9aa8",  # obstacles, in the viewer and as top-view footprints
    "reference": REFERENCE_COLOR,  # the reference curve the methods start from
    "goal": "#000000",  # the traverse's goal (a star in the figures)
    "start": "#000000",  # where the tip starts
    "reached": "#2ca02c",  # a reached scan point or reach target
    "missed": "#d62728",  # a missed one
    "plain": "#7f7f7f",  # a target without a result
    "failure": "#ff0000",  # the failing corner or closest pair of a failed result
    "envelope": "#22aa66",  # the 3DSE drawn on request
    "highlight": "#ffd700",  # the reach target the animation shows
    "pipeline": "#9467bd",  # the virtual guiding pipeline (the pipeline method's colour)
    "margin": "#d62728",  # the clearance margin line in the profiles
}

#: dash patterns for overlaid paths, in drawing order: coincident paths stay visible as
#: stripes of different widths and dashes
LINE_STYLES: tuple = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)), (0, (3, 3)))


def rgb(color: str) -> tuple[float, float, float]:
    """``"#rrggbb"`` as ``(r, g, b)`` in ``[0, 1]``."""
    v = hex_int(color)
    return ((v >> 16) / 255.0, ((v >> 8) & 0xFF) / 255.0, (v & 0xFF) / 255.0)


def hex_int(color: str) -> int:
    """``"#rrggbb"`` as the integer ``0xRRGGBB`` (meshcat materials)."""
    return int(color.lstrip("#"), 16)
