"""Drawing (matplotlib, only in apps)."""

from __future__ import annotations

import math

import matplotlib

from hrm_opt.apps.plots import plot_envelope

DEG = math.pi / 180.0


def test_plot_envelope_draws():
    matplotlib.use("Agg")
    ax = plot_envelope(60 * DEG, 0.1, 0.02, scale=1000.0, show_pipeline=True, label="60")
    assert len(ax.lines) > 5
    import matplotlib.pyplot as plt

    plt.close(ax.figure)
