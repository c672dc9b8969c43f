"""Time parametrisation with toppra: limits on the exported trajectory, the certified
path, a constant-speed baseline, bad limits and infeasible paths."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt.exceptions import BadInputError
from hrm_opt.methods import solve
from hrm_opt.problem.problem import load_problem, parse_problem
from hrm_opt.timing.parametrize import (
    TimingOptions,
    constant_speed_duration,
    path_constraints,
    time_parametrize,
)

from ..conftest import ROOT

CYL = ROOT / "problems" / "paper_cylinders.toml"


@pytest.fixture(scope="module")
def cylinders():
    p = load_problem(CYL)
    return p, solve(p, "geometric")


@pytest.fixture(scope="module")
def timed(cylinders):
    p, r = cylinders
    return time_parametrize(p, r)


def test_exported_trajectory_respects_every_limit(cylinders, timed, tmp_path):
    """Re-derive rates and accelerations from the exported positions by finite differences.

    Tolerance: 1 % of each limit. Central differences of positions sampled at 100 Hz
    differ from the exact rates by O(dt^2 q''') — far below 1 % here.
    """
    p, _ = cylinders
    assert timed.success, timed.message
    f = tmp_path / "traj.npz"
    timed.save_npz(f)
    z = np.load(f)
    t, q, qd, cab, cabd = z["t"], z["q"], z["qd"], z["cables"], z["cables_d"]
    assert np.all(np.diff(t) > 0) and abs(np.diff(t)[:-1].mean() - 0.01) < 1e-12
    _, lim = path_constraints(p)
    v_fd = np.gradient(q, t, axis=0)
    a_fd = np.gradient(v_fd, t, axis=0)
    c_fd = np.gradient(cab, t, axis=0)
    ca_fd = np.gradient(c_fd, t, axis=0)
    inner = slice(2, -2)  # one-sided differences at the ends
    assert np.max(np.abs(v_fd[inner]) / lim["velocity"]) <= 1.01
    assert np.max(np.abs(a_fd[inner]) / lim["acceleration"]) <= 1.01
    assert np.max(np.abs(c_fd[inner])) / lim["cable_speed"] <= 1.01
    assert np.max(np.abs(ca_fd[inner])) / lim["cable_acceleration"] <= 1.01
    # exported rates agree with the positions
    scale = np.maximum(lim["velocity"], 1e-9)
    assert np.max(np.abs(v_fd[inner] - qd[inner]) / scale) <= 0.01
    assert np.max(np.abs(c_fd[inner] - cabd[inner])) <= 0.01 * lim["cable_speed"]
    assert max(timed.utilisation.values()) <= 1.01


def test_timed_path_matches_the_certified_path(cylinders, timed):
    p, r = cylinders
    assert timed.deviation_m < 0.02  # joint centres within 20 mm (kinks rounded)
    assert timed.stats["timed_vs_path_rad"] < 1e-2
    # the timed trajectory starts and ends where the certified one does
    assert np.allclose(timed.q[0], r.q[0], atol=1e-9)
    assert np.allclose(timed.q[-1], r.q[-1], atol=1e-6)
    assert np.allclose(timed.qd[0], 0.0, atol=1e-6)


def test_toppra_beats_constant_speed(cylinders, timed):
    p, r = cylinders
    assert timed.duration < constant_speed_duration(p, r)


def test_grid_convergence_and_csv(cylinders, tmp_path):
    p, r = cylinders
    fine = time_parametrize(p, r, TimingOptions(gridpoints=1000))
    coarse = time_parametrize(p, r)
    raw_f, raw_c = fine.stats["toppra_duration_s"], coarse.stats["toppra_duration_s"]
    assert abs(raw_c - raw_f) / raw_f < 0.02
    f = tmp_path / "traj.csv"
    coarse.save_csv(f, p.robot)
    head = f.read_text().splitlines()[0].split(",")
    assert head[0] == "t[s]" and "cable24_rate[m/s]" in head and "base_travel[m]" in head
    data = np.loadtxt(f, delimiter=",", skiprows=1)
    assert data.shape == (len(coarse.t), len(head))


def test_scan_is_time_parametrised():
    p = load_problem(ROOT / "problems" / "blade_scan_vertical.toml")
    r = solve(p, "qp")
    assert r.success
    tr = time_parametrize(p, r)
    assert tr.success, tr.message
    assert max(tr.utilisation.values()) <= 1.01
    assert np.allclose(tr.q[-1], r.q[-1], atol=1e-6)


@pytest.mark.parametrize("value", ["0.0", "-1.0", "nan"])
def test_bad_limits_are_rejected(value):
    text = CYL.read_text() + f"\n[limits]\njoint_acceleration = {value}\n"
    with pytest.raises(BadInputError) as exc:
        parse_problem(text, source="x.toml", base_dir=CYL.parent)
    assert exc.value.field == "limits.joint_acceleration"


def test_infeasible_parametrisation_reports_where(cylinders):
    """A constraint that forbids rest (a minimum speed) makes the start infeasible."""
    from toppra.constraint import LinearConstraint

    class MinSpeed(LinearConstraint):
        def __init__(self):
            super().__init__()
            self.dof = -1
            self._format_string = "    minimum speed\n"

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            xb = np.tile([1.0, 2.0], (len(gridpoints), 1))
            return None, None, None, None, None, None, xb

    p, r = cylinders
    tr = time_parametrize(p, r, extra_constraints=[MinSpeed()])
    assert not tr.success and "fails at s =" in tr.message


def test_uncertified_results_are_not_timed(cylinders):
    p, _ = cylinders
    bad = solve(p, "inflation")
    tr = time_parametrize(p, bad)
    assert not tr.success and "certified" in tr.message


def test_utilisation_plot(cylinders, timed, tmp_path):
    from hrm_opt.timing.parametrize import plot_utilisation

    p, _ = cylinders
    _, lim = path_constraints(p)
    f = tmp_path / "util.png"
    plot_utilisation(timed, lim, f)
    assert f.stat().st_size > 5000
