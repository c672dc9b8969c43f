"""Heuristic serpentine IK (paper eq. (15)-(16)): validity, convergence, batch, Table III."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrm_opt.methods.scan.serpentine import (
    SerpentineOptions,
    bend_angles,
    bend_limits,
    sample_configurations,
    serpentine_ik,
)
from hrm_opt.methods.scan.serpentine_batch import serpentine_ik_batch
from hrm_opt.methods.scan.table_iii import heuristic_table_iii

L = 0.1285
N = 8
DEG = math.pi / 180.0
LIM60 = np.full(N, 60 * DEG)
REGIONAL = bend_limits(N, 60 * DEG, 4, 0.5, 0.75)  # first 4 joints 30 deg, last 4 45 deg


def straight(n=N, heading=(1.0, 0.0, 0.0), base=(0.0, 0.0, 0.0)):
    h = np.asarray(heading, float) / np.linalg.norm(heading)
    return np.asarray(base, float) + L * np.arange(n + 1)[:, None] * h


def last_dir(nodes):
    u = nodes[-1] - nodes[-2]
    return u / np.linalg.norm(u)


def assert_valid(nodes, nodes0, limits, heading=(1.0, 0.0, 0.0)):
    assert np.isfinite(nodes).all()
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    np.testing.assert_allclose(lengths, L, rtol=0, atol=1e-9)
    np.testing.assert_allclose(nodes[0], nodes0[0], rtol=0, atol=1e-12)
    assert (bend_angles(nodes, heading) <= limits + 1e-9).all()


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


# ------------------------------------------------------------------ helpers


def test_bend_limits_regions():
    lim = bend_limits(8, 60 * DEG, 4, 0.5, 0.75)
    np.testing.assert_allclose(lim[:4], 30 * DEG)
    np.testing.assert_allclose(lim[4:], 45 * DEG)
    np.testing.assert_allclose(bend_limits(3, 1.0, 0, 2.0, 0.5), 0.5)
    np.testing.assert_allclose(bend_limits(3, 1.0, 3, 2.0, 0.5), 2.0)
    with pytest.raises(ValueError, match="confined_joints"):
        bend_limits(8, 1.0, 9, 1.0, 1.0)
    with pytest.raises(ValueError, match="lambda_work"):
        bend_limits(8, 1.0, 2, 1.0, -1.0)


def test_sample_configurations_respect_limits():
    cfg = sample_configurations(500, REGIONAL, L, rng=3)
    assert cfg.shape == (500, N + 1, 3)
    np.testing.assert_allclose(np.linalg.norm(np.diff(cfg, axis=1), axis=2), L, atol=1e-12)
    th = bend_angles(cfg)
    assert (th <= REGIONAL + 1e-12).all()
    # uniform on the cap: some bends come close to the limit
    assert (th.max(axis=0) > 0.9 * REGIONAL).all()


# ----------------------------------------------------------- property tests


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    regional=st.booleans(),
    forward_cones=st.booleans(),
    heading=st.sampled_from([(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.5, 0.8)]),
)
def test_solution_is_always_a_valid_configuration(seed, regional, forward_cones, heading):
    limits = REGIONAL if regional else LIM60
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1.0, 1.0, 3)
    target = sample_configurations(1, limits, L, heading=heading, base=base, rng=rng)[0, -1]
    target = target + rng.normal(0.0, 0.02, 3)  # not always reachable
    nodes0 = straight(heading=heading, base=base)
    opts = SerpentineOptions(forward_cones=forward_cones)
    r = serpentine_ik(nodes0, target, L, limits, heading=heading, options=opts)
    assert_valid(r.nodes, nodes0, limits, heading)
    assert r.error == pytest.approx(np.linalg.norm(r.nodes[-1] - target), abs=1e-12)
    assert r.success == (r.error <= opts.tolerance)
    assert r.message


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), regional=st.booleans())
def test_reachable_targets_converge_with_regional_limits(seed, regional):
    limits = REGIONAL if regional else LIM60
    target = sample_configurations(1, limits, L, rng=seed)[0, -1]
    nodes0 = straight()
    r = serpentine_ik(nodes0, target, L, limits)
    assert_valid(r.nodes, nodes0, limits)
    # FABRIK is a heuristic: a small fraction of reachable targets jam (measured
    # below); those must still come back valid and flagged
    if r.success:
        assert np.linalg.norm(r.nodes[-1] - target) <= 1e-6
    else:
        assert "stalled" in r.message or "cap" in r.message


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), regional=st.booleans())
def test_tip_direction_variant(seed, regional):
    limits = REGIONAL if regional else LIM60
    cfg = sample_configurations(1, limits, L, rng=seed)[0]
    target, d = cfg[-1], last_dir(cfg)
    nodes0 = straight()
    r = serpentine_ik(nodes0, target, L, limits, tip_direction=d)
    assert_valid(r.nodes, nodes0, limits)
    if r.success:
        np.testing.assert_allclose(last_dir(r.nodes), d, rtol=0, atol=1e-9)
        assert np.linalg.norm(r.nodes[-1] - target) <= 1e-6


@pytest.mark.parametrize("tip", [False, True])
@pytest.mark.parametrize("seed", [21, 22])
def test_success_rate_60deg(seed, tip):
    """>= 99 % of 2000 reachable targets at 60 deg (batch == single, tested below)."""
    cfg = sample_configurations(2000, LIM60, L, rng=seed)
    d = (cfg[:, -1] - cfg[:, -2]) / L if tip else None
    out = serpentine_ik_batch(straight(), cfg[:, -1], L, LIM60, tip_direction=d)
    assert out["converged"].mean() >= 0.99
    conv = out["converged"]
    err = np.linalg.norm(out["nodes"][conv, -1] - cfg[conv, -1], axis=1)
    assert (err <= 1e-6).all()
    np.testing.assert_allclose(err, out["error"][conv], atol=1e-15)
    if tip:
        u = out["nodes"][conv, -1] - out["nodes"][conv, -2]
        np.testing.assert_allclose(u / L, d[conv], atol=1e-9)
    lengths = np.linalg.norm(np.diff(out["nodes"], axis=1), axis=2)
    np.testing.assert_allclose(lengths, L, atol=1e-9)
    assert (bend_angles(out["nodes"]) <= LIM60 + 1e-9).all()


def test_tolerance_is_respected_for_loose_d():
    cfg = sample_configurations(50, LIM60, L, rng=4)
    for tol in (1e-2, 1e-4):
        for t in cfg[:, -1]:
            r = serpentine_ik(straight(), t, L, LIM60, options=SerpentineOptions(tolerance=tol))
            assert r.success and r.error <= tol


def test_already_at_target_takes_no_iteration():
    cfg = sample_configurations(1, LIM60, L, rng=5)[0]
    r = serpentine_ik(cfg, cfg[-1], L, LIM60)
    assert r.success and r.iterations == 0
    np.testing.assert_array_equal(r.nodes, cfg)
    r = serpentine_ik(cfg, cfg[-1], L, LIM60, tip_direction=last_dir(cfg))
    assert r.success and r.iterations == 0


def test_short_chains_and_tip_direction_on_two_links():
    for n in (1, 2, 3):
        lim = np.full(n, 60 * DEG)
        cfg = sample_configurations(1, lim, L, rng=n)[0]
        r = serpentine_ik(straight(n), cfg[-1], L, lim)
        assert_valid(r.nodes, straight(n), lim)
        if n >= 2:
            rt = serpentine_ik(straight(n), cfg[-1], L, lim, tip_direction=last_dir(cfg))
            assert_valid(rt.nodes, straight(n), lim)
            if rt.success:
                np.testing.assert_allclose(last_dir(rt.nodes), last_dir(cfg), atol=1e-9)
    # one link: the tip is fixed by the direction, exactly
    r = serpentine_ik(straight(1), (L * math.cos(0.3), L * math.sin(0.3), 0.0), L, 0.5)
    assert r.success and r.iterations <= 2


# ------------------------------------------------------------------- batch


@pytest.mark.parametrize("tip", [False, True])
@pytest.mark.parametrize(
    ("limits", "heading"),
    [(LIM60, (1.0, 0.0, 0.0)), (REGIONAL, (1.0, 0.0, 0.0)), (LIM60, (0.0, 0.6, 0.8))],
    ids=["60deg", "regional", "heading"],
)
def test_batch_equals_single(limits, heading, tip):
    cfg = sample_configurations(50, limits, L, heading=heading, rng=7)
    targets = cfg[:, -1].copy()
    targets[::10] += 0.05  # some not reachable
    d = (cfg[:, -1] - cfg[:, -2]) / L if tip else None
    P0 = straight(heading=heading)
    out = serpentine_ik_batch(P0, targets, L, limits, heading=heading, tip_direction=d)
    for j in range(len(targets)):
        dj = None if d is None else d[j]
        r = serpentine_ik(P0, targets[j], L, limits, heading=heading, tip_direction=dj)
        np.testing.assert_allclose(out["nodes"][j], r.nodes, rtol=0, atol=1e-9)
        assert out["iterations"][j] == r.iterations
        assert out["converged"][j] == r.success
        assert out["error"][j] == pytest.approx(r.error, abs=1e-12)


def test_batch_per_row_start_and_converged_rows_stop():
    rng = np.random.default_rng(8)
    cfg = sample_configurations(30, LIM60, L, rng=rng)
    starts = sample_configurations(30, LIM60, L, rng=rng)
    starts[:5] = cfg[:5]  # already at their targets
    out = serpentine_ik_batch(starts, cfg[:, -1], L, LIM60)
    np.testing.assert_array_equal(out["nodes"][:5], cfg[:5])
    assert (out["iterations"][:5] == 0).all() and out["converged"][:5].all()
    for j in (5, 17, 29):
        r = serpentine_ik(starts[j], cfg[j, -1], L, LIM60)
        np.testing.assert_allclose(out["nodes"][j], r.nodes, atol=1e-9)
    # a row that converges early is not touched by the iterations of the others
    pair = np.stack([cfg[0, -1], cfg[0, -1] + 2.0])
    both = serpentine_ik_batch(straight(), pair, L, LIM60)
    alone = serpentine_ik_batch(straight(), pair[:1], L, LIM60)
    np.testing.assert_array_equal(both["nodes"][0], alone["nodes"][0])
    assert both["converged"].tolist() == [True, False]


def test_batch_throughput(record_property):
    """Print solves/s for B = 2000, D = 1e-6 m, 60 deg (no assertion on timing)."""
    cfg = sample_configurations(2000, LIM60, L, rng=9)
    serpentine_ik_batch(straight(), cfg[:50, -1], L, LIM60)  # warm-up
    t0 = time.perf_counter()
    out = serpentine_ik_batch(straight(), cfg[:, -1], L, LIM60)
    dt = time.perf_counter() - t0
    t1 = time.perf_counter()
    for t in cfg[:200, -1]:
        serpentine_ik(straight(), t, L, LIM60)
    single = (time.perf_counter() - t1) / 200
    # the figures go to the test report (junit XML), not to the terminal
    record_property("batch_solves_per_s", round(2000 / dt))
    record_property("single_ms_per_solve", round(single * 1e3, 4))
    assert out["converged"].mean() > 0.98


# -------------------------------------------------------- failure handling


@pytest.mark.parametrize(
    ("target", "limit_deg"),
    [((2.0, 0.3, 0.0), 60), ((-0.5, 0.0, 0.0), 20), ((0.0, 0.0, 0.05), 20), ((0.0, 3.0, 0.0), 60)],
)
def test_unreachable_target(target, limit_deg):
    lim = np.full(N, limit_deg * DEG)
    for tip in (None, (0.0, 1.0, 0.0)):
        r = serpentine_ik(straight(), target, L, lim, tip_direction=tip)
        assert not r.success
        assert np.isfinite(r.nodes).all() and math.isfinite(r.error)
        assert r.message and ("stalled" in r.message or "cap" in r.message)
        assert_valid(r.nodes, straight(), lim)
    if np.linalg.norm(target) > N * L:
        assert "reach" in r.message
    out = serpentine_ik_batch(straight(), np.array([target, target]), L, lim)
    assert not out["converged"].any() and np.isfinite(out["nodes"]).all()


def test_iteration_cap_message():
    cfg = sample_configurations(1, np.full(N, 20 * DEG), L, rng=1)[0]
    opts = SerpentineOptions(max_iterations=3, stall_window=0)
    r = serpentine_ik(straight(), cfg[-1], L, np.full(N, 20 * DEG), options=opts)
    assert not r.success and r.iterations == 3 and "cap 3" in r.message


def test_bad_inputs_raise_value_error():
    P, t = straight(), np.array([0.5, 0.2, 0.1])
    bent = P.copy()
    bent[3:] += 0.01
    cases = [
        (dict(target=(np.nan, 0.0, 0.0)), "target"),
        (dict(target=(0.1, 0.2)), "target"),
        (dict(nodes0=P[:, :2]), "nodes0"),
        (dict(nodes0=P[:1]), "nodes0"),
        (dict(nodes0=bent), "nodes0"),
        (dict(nodes0=np.where(P == 0, np.inf, P)), "nodes0"),
        (dict(link_length=0.0), "link_length"),
        (dict(link_length=-L), "link_length"),
        (dict(link_length=0.12), "nodes0"),
        (dict(limits=np.full(N - 1, 1.0)), "limits"),
        (dict(limits=-0.1), "limits"),
        (dict(limits=np.full(N, np.nan)), "limits"),
        (dict(heading=(0.0, 0.0, 0.0)), "heading"),
        (dict(tip_direction=(1.0, np.nan, 0.0)), "tip_direction"),
        (dict(tip_direction=(0.0, 0.0)), "tip_direction"),
        (dict(collides=3), "collides"),
    ]
    for kw, name in cases:
        args = dict(nodes0=P, target=t, link_length=L, limits=LIM60)
        args.update(kw)
        with pytest.raises(ValueError, match=name):
            serpentine_ik(
                args.pop("nodes0"), args.pop("target"), args.pop("link_length"),
                args.pop("limits"), **args,
            )  # fmt: skip
    with pytest.raises(ValueError, match="targets"):
        serpentine_ik_batch(P, np.array([[0.1, np.nan, 0.0]]), L, LIM60)
    with pytest.raises(ValueError, match="targets"):
        serpentine_ik_batch(P, np.zeros(3), L, LIM60)
    with pytest.raises(ValueError, match="nodes0"):
        serpentine_ik_batch(np.stack([P, P]), np.zeros((3, 3)), L, LIM60)
    with pytest.raises(ValueError, match="tip_direction"):
        serpentine_ik_batch(P, np.zeros((2, 3)), L, LIM60, tip_direction=np.ones((3, 3)))
    for kw in (
        dict(tolerance=0.0),
        dict(tolerance=np.nan),
        dict(max_iterations=0),
        dict(stall_window=-1),
        dict(stall_ratio=1.5),
    ):
        with pytest.raises(ValueError, match=next(iter(kw))):
            SerpentineOptions(**kw)


# ---------------------------------------------------------- collision hook


def sphere(center, radius):
    center = np.asarray(center, float)
    calls = {"n": 0, "hits": 0}

    def collides(nodes):
        calls["n"] += 1
        hit = bool((np.linalg.norm(nodes - center, axis=1) < radius).any())
        calls["hits"] += hit
        return hit

    return collides, calls


def test_collides_result_never_collides():
    cfg = sample_configurations(40, LIM60, L, rng=12)
    rng = np.random.default_rng(13)
    total_hits = converged = 0
    for c in cfg:
        # obstacle on the way: near a node of the midpoint between start and goal
        k = rng.integers(3, N)
        center = 0.5 * (straight()[k] + c[k]) + rng.normal(0.0, 0.02, 3)
        radius = 0.05
        if np.linalg.norm(c - center, axis=1).min() < radius + 0.01:
            continue  # the goal configuration itself is blocked
        collides, calls = sphere(center, radius)
        if collides(straight()):
            continue
        r = serpentine_ik(straight(), c[-1], L, LIM60, collides=collides)
        assert not collides(r.nodes)
        assert_valid(r.nodes, straight(), LIM60)
        total_hits += calls["hits"]
        converged += r.success
        if not r.success:
            assert "collide" in r.message or "stalled" in r.message or "cap" in r.message
    assert total_hits > 0  # the damping was exercised
    assert converged > 0


def test_collides_stops_when_every_damped_step_collides():
    cfg = sample_configurations(1, LIM60, L, rng=14)[0]
    calls = {"n": 0}

    def collides(nodes):
        calls["n"] += 1
        return calls["n"] > 2  # nodes0 and the first update are free, then everything hits

    r = serpentine_ik(straight(), cfg[-1], L, LIM60, collides=collides)
    assert not r.success and r.iterations == 1
    assert "iteration 2" in r.message
    assert calls["n"] == 2 + 1 + 5  # nodes0, iteration 1, iteration 2 + its 5 halvings
    # the initial configuration itself colliding: nothing is done
    r = serpentine_ik(straight(), cfg[-1], L, LIM60, collides=lambda nodes: True)
    assert not r.success and r.iterations == 0 and "nodes0" in r.message
    np.testing.assert_array_equal(r.nodes, straight())


def test_collides_damped_step_is_accepted():
    """A rejected update is retried toward the halfway target; the solve goes on."""
    cfg = sample_configurations(1, LIM60, L, rng=15)[0]
    seen = []

    def collides(nodes):
        seen.append(nodes.copy())
        return len(seen) == 2  # only the first full update is rejected

    r = serpentine_ik(straight(), cfg[-1], L, LIM60, collides=collides)
    free = serpentine_ik(straight(), cfg[-1], L, LIM60)
    assert r.success and free.success
    np.testing.assert_array_equal(seen[1], serpentine_ik(
        straight(), cfg[-1], L, LIM60, options=SerpentineOptions(max_iterations=1)
    ).nodes)  # fmt: skip
    # the accepted damped step aimed at the midpoint between the old tip and the target
    half = 0.5 * (straight()[-1] + cfg[-1])
    damped = serpentine_ik(straight(), half, L, LIM60, options=SerpentineOptions(max_iterations=1))
    np.testing.assert_array_equal(seen[2], damped.nodes)


# ---------------------------------------------------------------- Table III


def test_table_iii_small():
    rows = heuristic_table_iii(n_targets=20)
    assert len(rows) == 15
    keys = {
        "tolerance_m",
        "limit_deg",
        "success_rate",
        "iterations_median",
        "iterations_p95",
        "time_median_ms",
        "time_p95_ms",
        "protocol",
        "limit_shape",
    }
    for row in rows:
        assert set(row) == keys
        assert 0.0 <= row["success_rate"] <= 1.0
        assert 0 < row["iterations_median"] <= row["iterations_p95"] <= 500
        # times are measured, not judged here (speed lives in `hrm-opt bench`): ordered only
        assert 0 < row["time_median_ms"] <= row["time_p95_ms"]
    assert [r["limit_deg"] for r in rows] == [60] * 5 + [40] * 5 + [20] * 5
    for k in range(3):
        block = rows[5 * k : 5 * k + 5]
        its = [r["iterations_median"] for r in block]
        assert its == sorted(its)  # tighter tolerance, never fewer iterations
        assert block[0]["success_rate"] == 1.0
        assert min(r["success_rate"] for r in block) >= 0.9


def test_table_iii_paper_protocol_reproduces_the_papers_counts():
    """One target set from 60 deg configurations solved at every limit (the "paper"
    protocol): every cell within 25 % of the paper's median iterations, or within one
    iteration where the paper's count is at most 5; about half the targets are out of
    reach at 20 deg, as the paper remarks. Per limit (the "same-limit" protocol) the
    counts at 20 deg are several times the paper's."""
    from hrm_opt.exceptions import BadInputError
    from hrm_opt.methods.scan.table_iii import PAPER_TABLE_III, paper_cell_met, table_targets

    rows = heuristic_table_iii(n_targets=200, protocol="paper")
    for row in rows:
        paper = PAPER_TABLE_III[(row["tolerance_m"], int(row["limit_deg"]))]
        assert paper_cell_met(row["iterations_median"], paper), (row, paper)
        assert row["protocol"] == "paper"
    at20 = [r["success_rate"] for r in rows if r["limit_deg"] == 20]
    assert all(0.3 <= s <= 0.7 for s in at20)
    assert all(r["success_rate"] >= 0.99 for r in rows if r["limit_deg"] == 60)
    same = heuristic_table_iii(n_targets=200, limits_deg=(20,), tolerances=(1e-6,))
    assert same[0]["iterations_median"] > 3 * PAPER_TABLE_III[(1e-6, 20)]
    # the paper protocol's targets are one set; the same-limit ones differ per limit
    a = table_targets("paper", 5, 20, 2, 0, 0.1285, 8)
    assert np.array_equal(a, table_targets("paper", 5, 60, 0, 0, 0.1285, 8))
    assert not np.allclose(table_targets("same-limit", 5, 20, 2, 0, 0.1285, 8), a)
    with pytest.raises(BadInputError, match="protocol"):
        table_targets("mine", 5, 20, 2, 0, 0.1285, 8)


# ------------------------------------------------------- per-angle reading of eq. (16)
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), limit_deg=st.sampled_from([20.0, 40.0, 60.0]))
def test_the_box_reading_keeps_every_joint_angle_within_the_limit(seed, limit_deg):
    """limit_shape='box': every output has links of L and both angles of every joint
    (frames carried from the base, box_angles) within the limit; the box holds the cone,
    so a configuration bent within the cone reads as within the box."""
    from hrm_opt.methods.scan.serpentine import box_angles

    L, n, lim = 0.1285, 8, math.radians(limit_deg)
    rng = np.random.default_rng(seed)
    cone = sample_configurations(3, np.full(n, lim), L, rng=rng)
    assert np.all(np.abs(box_angles(cone[0])) <= lim + 1e-12)
    straight = np.column_stack([L * np.arange(n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    target = rng.uniform(-0.5, 0.9, 3)
    r = serpentine_ik(straight, target, L, lim, options=SerpentineOptions(limit_shape="box"))
    np.testing.assert_allclose(np.linalg.norm(np.diff(r.nodes, axis=0), axis=1), L, atol=1e-12)
    assert np.all(np.abs(box_angles(r.nodes)) <= lim + 1e-12)
    if r.success:
        assert np.linalg.norm(r.nodes[-1] - target) <= 1e-6


def test_box_angles_of_a_known_chain():
    """A first link turned by a = 0.3 about z and then b = -0.2 about the turned y: the
    joint reads (0.3, -0.2); straight links after it read (0, 0)."""
    from hrm_opt.methods.scan.serpentine import box_angles

    L, a, b = 0.1, 0.3, -0.2
    u = np.array([math.cos(b) * math.cos(a), math.cos(b) * math.sin(a), math.sin(b)])
    # the base frame of heading +x: f2 = unit(x cross e_y) = +z, f3 = x cross z = -y
    f1, f2, f3 = np.eye(3)[0], np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])
    d = u[0] * f1 + u[1] * f2 + u[2] * f3
    nodes = np.array([np.zeros(3), L * d, 2 * L * d])
    np.testing.assert_allclose(box_angles(nodes), [[a, b], [0.0, 0.0]], atol=1e-12)


def test_the_box_reading_takes_position_targets_and_the_serial_solver_only():
    from hrm_opt.exceptions import BadInputError

    L, n = 0.1285, 4
    straight = np.column_stack([L * np.arange(n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    box = SerpentineOptions(limit_shape="box")
    with pytest.raises(BadInputError, match="position targets only"):
        serpentine_ik(straight, [0.4, 0.1, 0.0], L, 1.0, tip_direction=[1, 0, 0], options=box)
    with pytest.raises(BadInputError, match="cone reading only"):
        serpentine_ik_batch(straight[None], np.array([[0.4, 0.1, 0.0]]), L, 1.0, options=box)
    with pytest.raises(BadInputError):
        SerpentineOptions(limit_shape="sphere")


def test_the_box_reading_converges_on_targets_the_cone_reaches():
    """Targets of configurations bent within 60 deg (inside the 60 deg box): the box
    reading converges on nearly all of them (BENCHMARKS: 97-98 % on 200)."""
    L, n, lim = 0.1285, 8, math.radians(60.0)
    targets = sample_configurations(40, np.full(n, lim), L, rng=7)[:, -1]
    straight = np.column_stack([L * np.arange(n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    box = SerpentineOptions(limit_shape="box")
    ok = sum(serpentine_ik(straight, t, L, lim, options=box).success for t in targets)
    assert ok >= 36
