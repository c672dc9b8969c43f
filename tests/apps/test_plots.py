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


# ---- the overview and notebook figures (one module, one colour table) ----------------

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrm_opt.apps import plots, style  # noqa: E402


@pytest.fixture(scope="module")
def cylinders():
    from hrm_opt import load_problem, solve

    problem = load_problem("paper_cylinders")
    return problem, [solve(problem, m) for m in ("inflation", "geometric")]


def _segment_distance(points, a, b):
    d = b - a
    t = np.clip(
        np.einsum("pij,ij->pi", points[:, None] - a[None], d) / np.einsum("ij,ij->i", d, d), 0, 1
    )
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


def test_the_band_is_the_union_of_the_link_capsules():
    """Inside the drawn band exactly where a point is within the radius of some link axis
    (a brute-force distance), up to the arcs' polygonisation."""
    rng = np.random.default_rng(3)
    segs = rng.uniform(0, 100, (12, 2, 2))
    r = 6.0
    path = plots._capsules_path(segs, r, n_arc=24)
    pts = rng.uniform(-10, 110, (4000, 2))
    d = _segment_distance(pts, segs[:, 0], segs[:, 1])
    # matplotlib's contains_points uses the non-zero rule as the fill does
    inside = path.contains_points(pts)
    clear = np.abs(d - r) > r * (1 - np.cos(np.pi / 23))  # away from the polygonised rim
    assert inside[clear].tolist() == (d[clear] < r).tolist()
    assert inside.sum() > 500 and (~inside).sum() > 500


def test_the_drawn_path_stops_where_the_tip_stops(cylinders):
    from hrm_opt.geometry.tracking import NodePath

    problem, (_, geo) = cylinders
    P = plots._tip_path(problem, geo)
    end = NodePath(geo.nodes, problem.robot.link_length, geo.goal_fraction).end
    assert np.allclose(P[-1], end) and len(P) == len(geo.nodes)
    assert np.linalg.norm(P[-1] - problem.task.goal) <= problem.task.goal_tolerance + 1e-9


def test_swept_segments_are_the_links_along_the_motion(cylinders):
    problem, (_, geo) = cylinders
    segs = plots.swept_segments(problem, geo, n_configs=10)
    n_links = problem.robot.n_joints
    assert segs.shape == (10 * n_links, 2, 3)
    assert np.allclose(segs[:n_links, 0], problem.robot.nodes(geo.q[0])[:-1])
    assert np.allclose(
        np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1), problem.robot.link_length, rtol=1e-6
    )


def test_the_overview_has_a_panel_per_method_with_status_units_and_marks(cylinders):
    import matplotlib.pyplot as plt

    problem, results = cylinders
    fig = plots.overview_figure(problem, results)
    axs = [ax for ax in fig.axes if ax.has_data()]
    assert len(axs) == 2
    titles = [ax.get_title() for ax in axs]
    assert titles[0].startswith("inflation, collision") and "mm long" in titles[0]
    assert titles[1].startswith("geometric, success") and "clearance" in titles[1]
    assert all(ax.get_xlabel() in ("x [mm]", "") for ax in axs) and axs[0].get_ylabel() == "y [mm]"
    assert "collision: link_" in " ".join(t.get_text() for t in axs[0].get_legend().get_texts())
    gx, gy = 1e3 * problem.task.goal[:2]
    (x0, x1), (y0, y1) = axs[1].get_xlim(), axs[1].get_ylim()
    assert x0 < gx < x1 and y0 < gy < y1
    # the band in the method's colour, the path line in it too
    line = next(ln for ln in axs[1].lines if ln.get_label().startswith("geometric"))
    assert line.get_color() == style.method_color("geometric")
    assert [p.get_facecolor()[:3] for p in axs[1].patches] == [
        style.rgb(style.method_color("geometric"))
    ]
    plt.close(fig)


def test_the_clearance_profile_is_the_certifiers(cylinders):
    """Sampled at every configuration, the profile's minimum is the certified clearance."""
    problem, (_, geo) = cylinders
    d, c = plots.clearance_profile(problem, geo, n_samples=len(geo.q))
    assert len(d) == len(geo.q)
    assert c.min() == pytest.approx(geo.min_clearance_m, abs=1e-6)


def test_no_method_wears_the_arms_colour_and_methods_of_a_kind_differ():
    from matplotlib.colors import rgb_to_hsv

    from hrm_opt.methods.registry import registered_methods

    arm_hue = rgb_to_hsv(np.array(style.rgb(style.COLORS["arm"])))[0]
    for kind in ("traverse", "scan", "reach"):  # the shipped methods (other tests add toys)
        colors = [m.color for m in registered_methods(kind) if m.module.startswith("hrm_opt.")]
        assert len(set(colors)) == len(colors), kind
        for c in colors:
            h, s, _ = rgb_to_hsv(np.array(style.rgb(c)))
            assert s < 0.2 or min(abs(h - arm_hue), 1 - abs(h - arm_hue)) > 0.03, c
