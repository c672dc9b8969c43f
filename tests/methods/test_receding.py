"""The receding-horizon replanner: laid-down nodes stay put, every command is certified
against the scene valid then, a blocked window stops the base and names the obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from hrm_opt import load_problem, solve
from hrm_opt.certify.certifier import Certifier, scene_after
from hrm_opt.exceptions import BadInputError
from hrm_opt.methods.traverse.receding import Replanner
from hrm_opt.result import Status

from ..conftest import ROOT

#: no time cap per window or rescue slice: the outcome of the solvers, not of the
#: machine's speed
UNCAPPED = {"step_time_limit": 600.0, "rescue_time_limit": 600.0}


@pytest.fixture(scope="module")
def moved_post():
    return load_problem(ROOT / "problems" / "moved_post.toml")


@pytest.fixture(scope="module")
def cylinders():
    return load_problem(ROOT / "problems" / "paper_cylinders.toml")


def _run(rp: Replanner, scene_updates=None, limit: int = 1000):
    """Step a replanner to the end; ``scene_updates``: ``{travel: events}`` passed at the
    first step at or past that travel (without them: ``Replanner.run``)."""
    if not scene_updates:
        return rp.run()
    pending = dict(scene_updates)
    d, windows = 0.0, []
    for _ in range(limit):
        update = None
        for t in sorted(pending):
            if t <= d + 1e-12:
                update = pending.pop(t)
        w = rp.step(d, update)
        windows.append(w)
        if w.status in ("stop", "done"):
            return windows
        d = float(w.travels[-1])
    raise AssertionError("the loop did not end")


@pytest.fixture(scope="module")
def moved_windows(moved_post):
    rp = Replanner(moved_post, UNCAPPED)
    return rp, _run(rp)


def test_laid_down_nodes_never_move(moved_windows):
    rp, windows = moved_windows
    assert windows[-1].status == "done"
    final = rp.path.nodes
    for w in windows:
        assert np.array_equal(w.path.nodes[: w.committed + 1], final[: w.committed + 1])
    assert any(w.scene_changed for w in windows)  # post_b0 was found ...
    moved = [w for w in windows if w.scene_changed][0]
    assert moved.replanned and moved.travel == pytest.approx(0.40)  # ... and acted on


def test_every_command_is_certified_against_the_scene_valid_then(moved_post, moved_windows):
    _, windows = moved_windows
    last = -1.0
    for w in windows:
        assert w.travels[0] >= last - 1e-12  # the base never goes back
        last = w.travels[-1]
        truth = Certifier(moved_post, obstacles=scene_after(moved_post, w.travel))
        cert = truth.check(w.commands, at=w.travels)
        assert cert.passed, (w.travel, cert.failures)
        assert cert.min_clearance_m == pytest.approx(w.clearance_m, abs=1e-12)


def test_receding_is_certified_where_the_one_shot_plan_collides(moved_post):
    one_shot = solve(moved_post, "sqp")
    assert one_shot.status == Status.COLLISION and "post_b0" in one_shot.message
    r = solve(moved_post, "receding", options=UNCAPPED)
    assert r.success, r.message
    assert r.certificate["extra"]["clearance_scene_after_m"] == pytest.approx(0.40)
    assert r.stats["replans"] >= 2 and r.stats["reoptimisation_total_s"] > 0


@pytest.mark.slow  # two traverses, 8 s
def test_a_scene_update_through_the_api_equals_the_problems_event(cylinders, moved_post):
    (event,) = moved_post.events
    rp = Replanner(cylinders, UNCAPPED)
    windows = _run(rp, {0.40: [event]})
    assert windows[-1].status == "done"
    rp_file = Replanner(moved_post, UNCAPPED)
    _run(rp_file)
    np.testing.assert_allclose(rp.path.nodes, rp_file.path.nodes, atol=1e-12)


def _with_event(tmp_path, event: str):
    text = (ROOT / "problems" / "paper_cylinders.toml").read_text() + "\n" + event
    path = tmp_path / "event.toml"
    path.write_text(text)
    return load_problem(path)


def test_an_obstacle_on_the_laid_down_path_stops_the_base(tmp_path):
    # at d_B = 0.30 m a sphere appears on the laid-down node T_2 (the tip is past it)
    rp0 = Replanner(load_problem(ROOT / "problems" / "paper_cylinders.toml"), UNCAPPED)
    t2 = rp0.path.nodes[2]
    problem = _with_event(
        tmp_path,
        f'[[events]]\nat_travel = 0.30\naction = "add"\n[events.obstacle]\nname = "debris"\n'
        f'type = "sphere"\ncenter = [{t2[0]}, {t2[1] + 0.03}, {t2[2]}]\nradius = 0.01\n',
    )
    rp = Replanner(problem, UNCAPPED)
    windows = _run(rp)
    stop = windows[-1]
    assert stop.status == "stop" and stop.blocking == "debris"
    assert stop.travel == pytest.approx(0.30) and "laid-down" in stop.message
    assert len(stop.travels) == 1  # it holds where it is
    again = rp.step(stop.travel + 0.05)
    assert again.status == "stop"  # a stop is for good
    r = solve(problem, "receding", options=UNCAPPED)
    assert r.status == Status.INFEASIBLE and "debris" in r.message
    assert r.stats["blocking"] == "debris" and r.stats["stopped_at_m"] == pytest.approx(0.30)


@pytest.mark.slow  # the IPOPT rescue's 200 iterations, 12 s
def test_a_blocked_passage_stops_the_base_with_the_obstacle_named(tmp_path):
    # a wall across every passage beyond the posts, found at d_B = 0.30 m
    problem = _with_event(
        tmp_path,
        '[[events]]\nat_travel = 0.30\naction = "add"\n[events.obstacle]\nname = "wall"\n'
        'type = "box"\ncenter = [1.90, 0.0, 0.0]\nsize = [0.02, 1.5, 1.5]\n',
    )
    rp = Replanner(problem, UNCAPPED)
    windows = _run(rp)
    stop = windows[-1]
    assert stop.status == "stop" and stop.blocking == "wall", stop.message
    for w in windows:  # nothing commanded ever touched the wall
        truth = Certifier(problem, obstacles=scene_after(problem, w.travel))
        assert truth.check(w.commands, at=w.travels).passed


def test_a_time_cap_keeps_a_clear_plan_and_holds_the_base_when_the_plan_is_not(moved_post):
    rp = Replanner(moved_post, {"step_time_limit": 1e-9, "max_holds": 3})
    w = rp.step(0.0)  # no re-optimisation finishes, but the plan clears the scene: it stands
    assert w.status == "advance" and "the plan stands" in w.message and len(w.travels) > 1
    d = float(w.travels[-1])
    while d < 0.40 - 1e-9:  # up to the event
        d = float(rp.step(d).travels[-1])
    held = rp.step(0.40)  # post_b0 moved onto the plan: the base holds where it is
    assert held.status == "hold" and "not solved within" in held.message
    assert held.travels.tolist() == [0.40] and held.commands.shape[0] == 1
    assert rp.step(0.40).status == "hold"
    w3 = rp.step(0.40)
    assert w3.status == "stop" and "3 periods in a row" in w3.message
    assert w3.blocking == "post_b0"


def test_bad_input_is_rejected(cylinders):
    rp = Replanner(cylinders, UNCAPPED)
    with pytest.raises(BadInputError, match="d_B"):
        rp.step(-0.1)
    rp.step(0.2)
    with pytest.raises(BadInputError, match="not below the last step's 0.2000 m"):
        rp.step(0.1)
    with pytest.raises(BadInputError, match="horizon"):
        Replanner(cylinders, {"horizon": -1})
    scan = load_problem(ROOT / "problems" / "blade_scan_vertical.toml")
    with pytest.raises(BadInputError, match="traverses"):
        Replanner(scan)


def test_window_rows_are_the_rows_that_touch_a_free_variable(cylinders):
    """``set_window``'s row mask against CasADi's own Jacobian structure."""
    rp = Replanner(cylinders, UNCAPPED)
    po = rp.po
    sp = po.jac_g_fn.sparsity_out(0)
    rows, cols = (np.array(a) for a in sp.get_triplet())
    for free, with_f in (((3, 4, 5), False), ((7, 8, 9), True), ((2,), False)):
        po.set_window(rp.x, free, with_f)
        free_cols = np.flatnonzero(po.lbx < po.ubx)
        touched = np.zeros(po.n_g, bool)
        touched[rows[np.isin(cols, free_cols)]] = True
        np.testing.assert_array_equal(po.row_mask, touched)
        fixed = po.lbx == po.ubx
        np.testing.assert_array_equal(po.lbx[fixed], rp.x[fixed])
    po.set_window(None, None, False)
    assert po.row_mask is None and np.all(po.lbx[:-1] == -np.inf)


def test_sqp_keeps_fixed_variables_exactly(cylinders):
    rp = Replanner(cylinders, UNCAPPED)
    po, x = rp.po, rp.x.copy()
    x[3 * 3 : 3 * 3 + 3] += 0.004  # disturb a node inside the window
    po.set_window(x, (4, 5, 6), False)
    out = rp.solver.solve(x, rp.reference, rp.options)
    fixed = po.lbx == po.ubx
    assert np.array_equal(out["x"][fixed], x[fixed])
    assert np.abs(out["x"][~fixed] - x[~fixed]).max() > 0  # the window did move
    po.set_window(None, None, False)


@pytest.mark.slow
def test_ipopt_rescues_a_window_the_sqp_cannot_solve():
    """events member 10: debris appears before the second gap at d_B = 0.42 m; the SQP
    alone stalls 1 mm short of feasible (the base would stop), IPOPT from its iterate
    finds the window, and the traverse is certified against the true scene."""
    from hrm_opt import family_problems

    problem = family_problems("events?n=1&gap=1.3..1.6&seed=10")[0]
    alone = solve(problem, "receding", options={**UNCAPPED, "rescue": False, "max_holds": 4})
    assert alone.status == Status.INFEASIBLE and "debris" in alone.message
    r = solve(problem, "receding", options=UNCAPPED)
    assert r.success, r.message
    assert r.certificate["passed"] and r.min_clearance_m >= 0


@pytest.mark.slow  # two traverses, 6 s
def test_an_obstacle_on_the_arm_itself_is_reported_by_the_certifier(tmp_path, cylinders):
    """Debris appearing on the arm where it stands: the base stops, and the stop's
    command (staying put) is certified too, so its failure is in the message."""
    rp0 = Replanner(cylinders, UNCAPPED)
    _run(rp0)
    q = rp0._commands(0.30, rp0.path, hold=True)[1][0]
    on_arm = cylinders.robot.nodes(q)[5]  # a joint of the arm at d_B = 0.30 m
    problem = _with_event(
        tmp_path,
        f'[[events]]\nat_travel = 0.30\naction = "add"\n[events.obstacle]\nname = "debris"\n'
        f'type = "sphere"\ncenter = [{on_arm[0]}, {on_arm[1]}, {on_arm[2]}]\nradius = 0.01\n',
    )
    rp = Replanner(problem, UNCAPPED)
    stop = _run(rp)[-1]
    assert stop.status == "stop" and stop.blocking == "debris"
    assert "where it stands: collision" in stop.message and stop.clearance_m < 0
