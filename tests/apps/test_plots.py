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


def test_the_envelope_figure_names_what_it_draws_with_units():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrm_opt.apps.plots import plot_envelope

    fig, ax = plt.subplots()
    plot_envelope(1.0, 0.1285, 0.05, ax=ax, show_pipeline=True, scale=1000.0, legend=True)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [
        "reference path", "link axis, sliding through", "link surface (radius d_w)",
        "centreline envelope E", "3DSE section", "pipeline section (L_H + d_w)",
    ]  # fmt: skip
    assert ax.get_xlabel().endswith("[mm]") and ax.get_ylabel().endswith("[mm]")
    plt.close(fig)
