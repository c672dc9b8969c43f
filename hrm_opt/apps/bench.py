"""The benchmark suite behind ``hrm-opt bench``: where the speed targets are measured.

Every figure is the median over repeats with its spread (interquartile range and
min..max), on one core, after warm-up; functions are built once and the build time is
reported apart. Targets are the ones the issues set; a missed target is reported as
missed, never hidden — nothing here fails a test.

Sections
--------
``kinematics``
    Pinocchio FK vs our POE vs the CasADi FK for one configuration of ``hrm18``.
``envelope``
    3DSE exact membership and signed distance of 1e5 points; the CasADi smooth form,
    value + gradients for one corner and 100 points (target 0.2 ms).
``clearance``
    Whole-path 3DSE clearance with coal, 20 corners vs 50 cylinders (target 5 ms).
``methods``
    ``geometric`` on ``paper_cylinders`` (target 50 ms, reference planning excluded and
    reported apart) and ``blade_row``; ``nlp`` (target 150 ms) and ``sqp`` (target
    100 ms) on ``paper_cylinders`` warm-started from the reference with the CasADi
    functions built once; the certifier.
``scan``
    The heuristic serpentine IK for one target at D = 1e-6 m and 60 deg (target
    0.25 ms) and batched (target 20,000 solves/s); ``nlp`` and ``qp`` IK per scan point
    on ``blade_scan_vertical``.
``timing``
    toppra with 18 joint DOF, 24 cable speed and acceleration constraints and the
    platform limits on the paper_cylinders traverse, 200 gridpoints (target 50 ms) and
    1000 (the 200-point duration should be within 2 %).
``cache``
    What a user waits for (issue 13): for ``sqp`` and ``nlp`` on ``paper_cylinders``, the
    cold build in a fresh process with an empty disk cache (target 1.5 s), the load from
    the disk cache in another fresh process (target 0.2 s), and whole ``hrm-opt solve``
    processes with a warm cache, ``geometric`` / ``sqp`` / ``nlp`` alternating, with the
    ratios to ``geometric`` (targets 2x for ``sqp``, 2.5x for ``nlp``).
``batch``
    Batch throughput (runs/s, one worker process per run) with 1 and 2 workers.
``table_iii``
    The paper's Table III grid (D in 10..0.001 mm, limits 60/40/20 deg, 200 reachable
    targets per cell) for the heuristic, ``qp`` and ``nlp``: success rate, iterations
    (median, p95, and the paper's count for the heuristic), time per solve.
``reach``
    Reach problems (issue 15): the registered ``reach`` methods through
    :func:`hrm_opt.solve` on 5 generated ``rows`` problems
    (``family:rows?n=5&rows=2..4&gap=1.2..1.6&targets=50``) and on the shipped
    ``reach_rows``: success at the margin by the independent certifier, median and p95
    time per target, and apart the set-up (``build_s``, ``seeds_s``: drawing the restart
    seeds, once per solver) and ``wall_s`` (set-up plus every target's time). With
    ``peers``: Drake's ``InverseKinematics`` (IPOPT) on the same targets from the same
    start, side by side (``drake``), and pink with DAQP against
    our ``qp`` on the position-only Table III targets at 60 deg (``pink``); a peer that
    is not installed is reported as such (``pip install 'hrm-opt[bench]'``,
    :mod:`hrm_opt.apps.peers`). Not in the default run (slow); ``--only reach``.
``receding``
    Receding-horizon re-optimisation (issue 17): the windows re-optimised over a
    ``paper_cylinders`` traverse, warm (median target 20 ms, p99 target 50 ms), whole
    steps, and the re-optimisation over a traverse against one full ``nlp`` solve
    measured alternately in the same run (target 3x); ``moved_post`` and 20 generated
    ``events`` problems: how many the receding method certifies against the true scene,
    of those for which ``nlp`` with the final scene known from the start finds a certified
    path, and how many one-shot ``sqp`` plans made on the first scene collide; the
    point-cloud problems: each method's clearance certified against the cloud and measured
    against the true posts or blades, against the requested margin minus the cloud's gap
    (the documented bound). Not in the default run (minutes); ``--only receding``.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["Measurement", "run_benchmarks", "format_report", "SECTIONS", "DEFAULT_SECTIONS"]

SECTIONS = (
    "kinematics", "envelope", "clearance", "methods", "scan", "timing", "table_iii", "cache",
    "batch", "reach", "receding", "families",
)  # fmt: skip

#: sections of a run without ``--only`` (``reach`` and ``receding`` take minutes)
DEFAULT_SECTIONS = tuple(s for s in SECTIONS if s not in ("reach", "receding", "families"))

#: the generated reach problems of the ``reach`` section (quick: one member, 10 targets)
REACH_FAMILY = "rows?n=5&rows=2..4&gap=1.2..1.6&targets=50&seed=0"
REACH_FAMILY_QUICK = "rows?n=1&rows=3&gap=1.2..1.6&targets=10&seed=0"


@dataclass
class Measurement:
    """One benchmark figure.

    Attributes
    ----------
    section, name : str
    median_ms, q1_ms, q3_ms, min_ms, max_ms : float
        Statistics over ``repeats`` timings [ms].
    repeats : int
    target_ms : float or None
        The target the issues set, if any.
    extra : dict
        Further figures (build times, iteration counts, ...).
    """

    section: str
    name: str
    median_ms: float
    q1_ms: float
    q3_ms: float
    min_ms: float
    max_ms: float
    repeats: int
    target_ms: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def met(self) -> bool | None:
        return None if self.target_ms is None else self.median_ms <= self.target_ms


def _stats(section, name, times_s, target_ms=None, **extra) -> Measurement:
    t = 1e3 * np.asarray(times_s, dtype=float)
    q1, med, q3 = np.percentile(t, [25, 50, 75])
    return Measurement(
        section, name, float(med), float(q1), float(q3), float(t.min()), float(t.max()),
        len(t), target_ms, extra,
    )  # fmt: skip


def _time(fn: Callable, repeats: int, number: int = 1) -> list[float]:
    fn()  # warm-up
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    return out


def bench_kinematics(repeats: int) -> list[Measurement]:
    from hrm_opt.problem.shipped import shipped_urdf_path
    from hrm_opt.robot.model import HRM

    robot = HRM.from_urdf(shipped_urdf_path("hrm18"))
    q = np.random.default_rng(0).uniform(-0.3, 0.3, robot.nq)
    poe, cas = robot.poe, robot.casadi
    runs = (
        ("Pinocchio FK (tip pose)", lambda: robot.tip_pose(q)),
        ("POE FK (tip pose, numpy)", lambda: poe.fk(q)),
        ("CasADi FK (tip pose, VM)", lambda: cas.tip(q)),
    )
    return [_stats("kinematics", name, _time(fn, repeats, 200)) for name, fn in runs]


def bench_envelope(repeats: int) -> list[Measurement]:
    import casadi as ca

    from hrm_opt.constraints.smooth_envelope import clearance_function
    from hrm_opt.geometry import envelope as ev

    rng = np.random.default_rng(0)
    L, r, a = 0.1285, 0.05, math.radians(60.0)
    nodes = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0.0]])
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    pts = rng.uniform([-L - r, -r, -r], [L + r, L + r, r], (100_000, 3))
    t_in = _time(lambda: env.contains(pts), repeats)
    t_sd = _time(lambda: env.signed_distance(pts), repeats)
    out = [
        _stats("envelope", "contains, 1e5 points", t_in, 20.0),
        _stats("envelope", "signed_distance, 1e5 points", t_sd),
    ]
    P = rng.uniform([-0.2, -0.08, -0.08], [0.15, 0.2, 0.08], (100, 3)).T.copy()
    args = [ca.DM(v) for v in (nodes[0], nodes[1], nodes[2], P)]
    t0 = time.perf_counter()
    F = clearance_function(L, r, 100)
    build = time.perf_counter() - t0
    out.append(
        _stats("envelope", "CasADi smooth value+grad, 1 corner x 100 pts (VM)",
               _time(lambda: F(*args), repeats, 20), 0.2, build_s=build)
    )  # fmt: skip
    try:
        t0 = time.perf_counter()
        Fj = clearance_function(L, r, 100, jit=True)
        Fj(*args)
        build = time.perf_counter() - t0
        out.append(
            _stats("envelope", "CasADi smooth value+grad, 1 corner x 100 pts (JIT)",
                   _time(lambda: Fj(*args), repeats, 50), 0.2, build_s=build)
        )  # fmt: skip
    except Exception as exc:  # no compiler: say so
        out.append(_stats("envelope", f"JIT unavailable ({type(exc).__name__})", [math.nan]))
    return out


def bench_clearance(repeats: int) -> list[Measurement]:
    from hrm_opt.constraints.corner_clearance import SceneClearance
    from hrm_opt.geometry.envelope_prisms import path_clearance
    from hrm_opt.geometry.obstacles import Cylinder
    from hrm_opt.geometry.scene import Scene

    rng = np.random.default_rng(1)
    L, r = 0.1285, 0.05
    # a 20-corner path with bends of up to 20 deg, and 50 posts around (not on) it
    nodes = [np.zeros(3)]
    d = np.array([1.0, 0.0, 0.0])
    for _ in range(21):
        nodes.append(nodes[-1] + L * d)
        ang = rng.uniform(-0.35, 0.35, 2)
        d = d + np.array([0.0, math.sin(ang[0]), math.sin(ang[1])])
        d /= np.linalg.norm(d)
    nodes = np.array(nodes)
    obstacles = []
    while len(obstacles) < 50:
        c = nodes[rng.integers(len(nodes))] + rng.uniform(-0.5, 0.5, 3)
        if np.min(np.linalg.norm(nodes - c, axis=1)) > 0.12:
            obstacles.append(Cylinder.make(f"c{len(obstacles)}", c, [0, 0, 1], 0.04, 0.3))
    scene = Scene(obstacles)
    path_clearance(nodes, L, r, scene)
    times = _time(lambda: path_clearance(nodes, L, r, scene), repeats)
    out = [_stats("clearance", "path clearance, 20 corners x 50 cylinders (coal prisms)", times)]
    # the constraint layer's 3DSE clearance, as the geometric method and the heuristic use it
    t0 = time.perf_counter()
    sc = SceneClearance(scene, L, r).build()
    build = time.perf_counter() - t0
    times = _time(lambda: sc.path(nodes[1:], nodes[1] - nodes[0]), repeats)
    out.append(
        _stats("clearance", "path clearance, 20 corners x 50 cylinders (constraint layer)",
               times, 5.0, build_s=build)
    )  # fmt: skip
    return out


def bench_methods(repeats: int) -> list[Measurement]:
    from hrm_opt.methods.base import certify_path
    from hrm_opt.methods.traverse.geometric import solve_geometric
    from hrm_opt.methods.traverse.nlp import NlpOptions, solve_nlp
    from hrm_opt.methods.traverse.sqp import SqpOptions, solve_sqp
    from hrm_opt.problem.problem import load_problem

    out = []
    cyl = load_problem("paper_cylinders")
    blade = load_problem("blade_row")
    for prob, target in ((cyl, 50.0), (blade, None)):
        plans = []

        def run(prob=prob, plans=plans):
            plans.append(solve_geometric(prob, None, 0))

        times = _time(run, repeats)
        ref = [p.timings.get("reference_s", math.nan) for p in plans]
        out.append(
            _stats("methods", f"geometric on {prob.name} (excl. reference)",
                   [p.solve_time_s for p in plans[1:]] or times, target,
                   reference_planning_ms=1e3 * float(np.median(ref)), status=plans[-1].status.value)
        )  # fmt: skip
    for name, fn, opts, target in (
        ("nlp", solve_nlp, NlpOptions(warm_start="reference"), 150.0),
        ("sqp", solve_sqp, SqpOptions(warm_start="reference"), 100.0),
    ):
        t0 = time.perf_counter()
        first = fn(cyl, opts, 0)  # builds and caches the CasADi functions
        build = first.timings.get("build_s", math.nan)
        plans = [fn(cyl, opts, 0) for _ in range(repeats)]
        iters = [p.stats.get("iterations", p.stats.get("qp_count", 0)) for p in plans]
        out.append(
            _stats("methods", f"{name} on paper_cylinders (warm from reference, built once)",
                   [p.solve_time_s for p in plans], target, build_s=build,
                   first_call_s=time.perf_counter() - t0, status=plans[-1].status.value,
                   iterations=int(np.median(iters)) if iters else 0)
        )  # fmt: skip
    plan = solve_geometric(cyl, None, 0)
    if plan.path is not None:
        times = _time(lambda: certify_path(cyl, plan.path), max(3, repeats // 2))
        out.append(_stats("methods", "certifier on paper_cylinders (geometric path)", times))
    return out


def bench_scan(repeats: int) -> list[Measurement]:
    from hrm_opt.methods.scan.serpentine import (
        SerpentineOptions,
        sample_configurations,
        serpentine_ik,
    )
    from hrm_opt.methods.scan.serpentine_batch import serpentine_ik_batch
    from hrm_opt.problem.problem import load_problem

    L, n = 0.1285, 8
    lim = np.full(n, math.radians(60.0))
    chains = sample_configurations(max(200, 20 * repeats), lim, L, n_links=n, rng=0)
    targets = chains[:, -1]
    straight = np.column_stack([L * np.arange(n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    opts = SerpentineOptions(tolerance=1e-6)
    times, iters = [], []
    for t in targets:
        t0 = time.perf_counter()
        r = serpentine_ik(straight, t, L, lim, options=opts)
        times.append(time.perf_counter() - t0)
        iters.append(r.iterations)
    out = [
        _stats("scan", "heuristic IK, one target, D = 1e-6 m, 60 deg", times, 0.25,
               iterations_median=float(np.median(iters)))
    ]  # fmt: skip
    B = 2000
    big = sample_configurations(B, lim, L, n_links=n, rng=1)[:, -1]
    bt = _time(
        lambda: serpentine_ik_batch(straight, big, L, lim, options=opts), max(3, repeats // 3)
    )
    out.append(
        _stats("scan", f"heuristic IK, batch of {B} (per solve)", np.array(bt) / B,
               1e3 / 20000, solves_per_s=float(B / np.median(bt)))
    )  # fmt: skip
    from hrm_opt.methods.scan.nlp_ik import NlpIk
    from hrm_opt.methods.scan.qp_ik import QpIk
    from hrm_opt.methods.scan.runner import ScanOptions

    prob = load_problem("blade_scan_vertical")
    path = prob.task.path
    for method, cls in (("nlp", NlpIk), ("qp", QpIk)):
        solver = cls(prob, ScanOptions().ik_options())
        ts, q = [], prob.task.initial
        for k in range(len(path)):
            r = solver.solve(path.positions[k], path.axes[k], q)
            ts.append(r.time_s)
            q = r.q if r.success else q
        out.append(_stats("scan", f"{method} IK per scan point, blade_scan_vertical", ts))
    return out


def bench_timing(repeats: int) -> list[Measurement]:
    """toppra on the paper_cylinders traverse (geometric result): 18 DOF + 24 cables."""
    from hrm_opt.methods import solve
    from hrm_opt.problem.problem import load_problem
    from hrm_opt.timing.parametrize import TimingOptions, time_parametrize

    prob = load_problem("paper_cylinders")
    res = solve(prob, "geometric")
    out = []
    runs = {}
    for grid in (200, 1000):
        trs = [time_parametrize(prob, res, TimingOptions(gridpoints=grid, recertify=False))
               for _ in range(max(3, repeats // 2))]  # fmt: skip
        runs[grid] = trs[-1]
        out.append(
            _stats("timing", f"toppra, {grid} gridpoints (paper_cylinders)",
                   [t.stats["toppra_s"] for t in trs], 50.0 if grid == 200 else None,
                   duration_s=trs[-1].stats["toppra_duration_s"],
                   exported_duration_s=trs[-1].duration,
                   peak_utilisation=max(trs[-1].utilisation.values()))
        )  # fmt: skip
    d200 = runs[200].stats["toppra_duration_s"]
    d1000 = runs[1000].stats["toppra_duration_s"]
    out[0].extra["duration_vs_1000_pct"] = 100.0 * (d200 - d1000) / d1000
    return out


_BUILD_PROBE = """
import json, sys, time
t0 = time.perf_counter()
import hrm_opt
r = hrm_opt.solve(hrm_opt.load_problem("paper_cylinders"), sys.argv[1])
print(json.dumps({"status": r.status.value, "build_s": r.timings.get("build_s", 0.0),
                  "process_s": time.perf_counter() - t0}))
"""


def bench_cache(repeats: int) -> list[Measurement]:
    """Cold build, disk-cache load and whole ``hrm-opt solve`` processes (see the module
    docstring); every process is a fresh interpreter, as a user's command is."""
    import json
    import subprocess
    import sys
    import tempfile

    def probe(method, folder):
        env = {**os.environ, "HRM_OPT_CACHE_DIR": folder}
        env.pop("HRM_OPT_CACHE", None)
        out = subprocess.run([sys.executable, "-c", _BUILD_PROBE, method], env=env,
                             capture_output=True, text=True, check=True)  # fmt: skip
        return json.loads(out.stdout.strip().splitlines()[-1])

    n = max(3, repeats // 3)
    out = []
    for method in ("sqp", "nlp"):
        cold, load = [], []
        for _ in range(n):
            with tempfile.TemporaryDirectory() as folder:
                cold.append(probe(method, folder)["build_s"])
                load.append(probe(method, folder)["build_s"])
        out.append(_stats("cache", f"{method}: cold build per robot (empty disk cache)", cold,
                          1500.0))  # fmt: skip
        out.append(_stats("cache", f"{method}: load from the disk cache (new process)", load,
                          200.0))  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "HRM_OPT_CACHE_DIR": folder}
        env.pop("HRM_OPT_CACHE", None)
        cmd = [sys.executable, "-m", "hrm_opt.apps.cli", "solve", "paper_cylinders", "--method"]
        for method in ("sqp", "nlp"):  # fill the cache
            subprocess.run(cmd + [method], env=env, capture_output=True, check=False)
        walls: dict = {"geometric": [], "sqp": [], "nlp": []}
        for _ in range(n):
            for method in walls:  # alternating, so load changes hit all alike
                t0 = time.perf_counter()
                subprocess.run(cmd + [method], env=env, capture_output=True, check=False)
                walls[method].append(time.perf_counter() - t0)
    geo = float(np.median(walls["geometric"]))
    for method, target in (("geometric", None), ("sqp", 2.0), ("nlp", 2.5)):
        ratio = float(np.median(walls[method])) / geo
        ratios = [w / g for w, g in zip(walls[method], walls["geometric"], strict=True)]
        out.append(
            _stats("cache", f"whole `hrm-opt solve paper_cylinders --method {method}`, warm cache",
                   walls[method], None if target is None else target * geo * 1e3,
                   ratio_to_geometric=ratio, ratio_range=[min(ratios), max(ratios)])
        )  # fmt: skip
    return out


def bench_batch(repeats: int) -> list[Measurement]:
    """Batch throughput (runs/s) with 1 and 2 workers: geometric on a cylinders family."""
    import tempfile

    from hrm_opt.apps.batch import BatchOptions, collect_problems, plan_batch, run_batch

    n = 6 if repeats <= 3 else 20
    problems = collect_problems([f"family:cylinders?n={n}&gap=1.1..1.6&seed=0"])
    plan = plan_batch(problems, ["geometric"], seeds=[0])
    out = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_batch(plan.runs, f"{tmp}/b.sqlite", BatchOptions(workers=workers))
            wall = time.perf_counter() - t0
        out.append(
            _stats("batch", f"batch of {len(plan.runs)} geometric runs, {workers} worker(s)",
                   [wall / len(plan.runs)], None, runs_per_s=len(plan.runs) / wall)
        )  # fmt: skip
    out[1].extra["speedup"] = out[1].extra["runs_per_s"] / out[0].extra["runs_per_s"]
    return out


def table_iii_rows(report: dict) -> list[dict]:
    """The Table III cells of a benchmark report as plain rows (``--json`` writes them
    under ``"table_iii"``): ``method``, ``protocol``, ``limit_deg``, ``D_mm``,
    ``iterations_median``, ``iterations_p95``, ``time_median_ms``, ``success_rate``,
    ``limit_shape`` (the reading of eq. (16): ``cone``, or ``box`` for the heuristic's
    per-angle rows) and, for the heuristic, ``paper_iterations`` and ``paper_met``."""
    rows = []
    for m in report["measurements"]:
        if m["section"] != "table_iii":
            continue
        e = m["extra"]
        row = {k: e[k] for k in ("method", "protocol", "limit_deg", "D_mm", "iterations_median",
                                 "iterations_p95")}  # fmt: skip
        row["limit_shape"] = e.get("limit_shape", "cone")
        row["time_median_ms"] = m["median_ms"]
        row["success_rate"] = e["success"]
        if "paper_iterations" in e:
            row["paper_iterations"], row["paper_met"] = e["paper_iterations"], e["paper_met"]
        rows.append(row)
    return rows


def bench_table_iii(repeats: int, protocols=("paper", "same-limit")) -> list[Measurement]:
    """Table III for the heuristic (both readings of eq. (16), cone and per-angle box),
    ``qp`` and ``nlp`` under each target protocol
    (:data:`~hrm_opt.methods.scan.table_iii.PROTOCOLS`): 200 targets per cell (20 quick).
    Iterations and times are over the converged solves; the heuristic's cells are
    compared with the paper's counts (:func:`paper_cell_met`)."""
    from hrm_opt.methods.scan.table_iii import PAPER_TABLE_III, paper_cell_met, table_iii

    n = 200 if repeats > 3 else 20
    out = []
    runs = [("heuristic", "cone"), ("heuristic", "box"), ("qp", "cone"), ("nlp", "cone")]
    for protocol in protocols:
        for method, shape in runs:
            for row in table_iii(method, n_targets=n, protocol=protocol, limit_shape=shape):
                tol, lim = row["tolerance_m"], row["limit_deg"]
                extra = {
                    "method": method,
                    "protocol": protocol,
                    "limit_shape": shape,
                    "limit_deg": lim,
                    "D_mm": tol * 1e3,
                    "success": row["success_rate"],
                    "iterations_median": row["iterations_median"],
                    "iterations_p95": row["iterations_p95"],
                    "time_p95_ms": row["time_p95_ms"],
                }
                if method == "heuristic":
                    paper = PAPER_TABLE_III.get((tol, int(lim)), math.nan)
                    extra["paper_iterations"] = paper
                    extra["paper_met"] = paper_cell_met(row["iterations_median"], paper)
                nan = math.nan
                what = method if shape == "cone" else f"{method}, per-angle box"
                name = f"{what} ({protocol}), D = {tol * 1e3:g} mm, limit {lim:g} deg"
                out.append(Measurement("table_iii", name, row["time_median_ms"], nan, nan, nan,
                                       nan, n, None, extra))  # fmt: skip
    return out


def _nan_row(section: str, name: str, **extra) -> Measurement:
    nan = math.nan
    return Measurement(section, name, nan, nan, nan, nan, nan, 0, None, extra)


def _reach_problems(quick: bool) -> list:
    from hrm_opt.problem.families import family_problems
    from hrm_opt.problem.problem import load_problem
    from hrm_opt.problem.shipped import shipped_problem_path

    problems = family_problems(REACH_FAMILY_QUICK if quick else REACH_FAMILY)
    if not quick and shipped_problem_path("reach_rows") is not None:
        problems.append(load_problem("reach_rows"))
    return problems


def _reach_row(name: str, success, times_s, **extra) -> Measurement:
    """Per-target figures of one solver on one problem: success at the margin, times."""
    ok = np.asarray(success, dtype=bool)
    t = np.asarray(times_s, dtype=float)
    m = _stats("reach", name, t if len(t) else [math.nan])
    m.extra = {
        "reached": f"{int(ok.sum())}/{len(ok)}",
        "success": float(ok.mean()) if len(ok) else math.nan,
        "p95_ms": float(np.percentile(t, 95) * 1e3) if len(t) else math.nan,
        **extra,
    }
    return m


def bench_reach(repeats: int, peers: tuple = ()) -> list[Measurement]:
    """hrm_opt's reach methods and the requested peers on the same reach problems."""
    import hrm_opt
    from hrm_opt.apps import peers as peer_mod
    from hrm_opt.certify import Certifier
    from hrm_opt.methods.registry import available_methods

    quick = repeats <= 3
    out: list[Measurement] = []
    methods = [m for m in ("nlp", "qp", "heuristic") if m in available_methods("reach")]
    methods += [m for m in available_methods("reach") if m not in methods]
    if not methods:
        out.append(_nan_row("reach", "no reach method registered"))
    status = {p: peer_mod.peer_status(p) for p in peers}
    for p in peers:
        if status[p] == peer_mod.INSTALL_HINT:
            out.append(_nan_row("reach", f"{p}: {status[p]}"))
    for problem in _reach_problems(quick):
        task = problem.task
        label = f"{problem.name} ({len(task.targets)} targets)"
        cert = Certifier(problem, margin=task.margin)

        def certified(q, k, cert=cert, task=task) -> bool:
            return bool(
                cert.check(q[None], goal=task.targets[k], goal_tolerance=task.tolerance).passed
            )

        for method in methods:
            res = hrm_opt.solve(problem, method)
            pts = list(res.points)
            qs = None if res.q is None else np.asarray(res.q)
            ok = [
                p.success
                and qs is not None
                and len(qs) == len(task.targets)
                and certified(qs[k], k)
                for k, p in enumerate(pts)
            ]
            times = [p.time_s for p in pts]
            set_up = res.timings.get("build_s", 0.0) + res.timings.get("seeds_s", 0.0)
            out.append(
                _reach_row(
                    f"{method}, {label}", ok, times, status=res.status.value,
                    build_s=res.timings.get("build_s", 0.0),
                    seeds_s=res.timings.get("seeds_s", 0.0), wall_s=float(sum(times)) + set_up,
                )
            )  # fmt: skip
        if "drake" in peers and status["drake"] != peer_mod.INSTALL_HINT:
            r = peer_mod.drake_reach(problem, "ipopt", certifier=cert)
            out.append(
                _reach_row(
                    f"drake IK (IPOPT), {label}",
                    r["success"],
                    r["time_s"],
                    drake_says=int(r["drake_success"].sum()),
                    build_s=r["build_s"],
                    wall_s=float(np.sum(r["time_s"])) + r["build_s"],
                    fk_mismatch_m=r["fk_mismatch_m"],
                )
            )
    if "pink" in peers and status["pink"] != peer_mod.INSTALL_HINT:
        from hrm_opt.methods.scan.table_iii import table_iii

        n = 20 if quick else 200
        tols = (1e-3, 1e-6)
        ours = table_iii("qp", n_targets=n, tolerances=tols, limits_deg=(60,))
        theirs = peer_mod.pink_table_iii(n_targets=n, tolerances=tols, limit_deg=60.0)
        nan = math.nan
        for who, rows in (("hrm_opt qp", ours), ("pink (DAQP)", theirs)):
            for row in rows:
                extra = {
                    "success": row["success_rate"],
                    "qp_steps_median": row["iterations_median"],
                    "qp_steps_p95": row["iterations_p95"],
                    "time_p95_ms": row["time_p95_ms"],
                }
                if "bend_ok_rate" in row:
                    extra["bend_ok"] = row["bend_ok_rate"]
                name = f"{who}, Table III 60 deg, D = {row['tolerance_m'] * 1e3:g} mm"
                out.append(
                    Measurement("reach", name, row["time_median_ms"], nan, nan, nan, nan, n,
                                None, extra)
                )  # fmt: skip
    return out


#: the generated event problems of the ``receding`` section (quick: three members)
EVENTS_FAMILY = "events?n=20&gap=1.3..1.6&seed=0"
EVENTS_FAMILY_QUICK = "events?n=3&gap=1.3..1.6&seed=5"


def bench_receding(repeats: int) -> list[Measurement]:
    """Receding-horizon re-optimisation (issue 17), side by side with ``nlp``."""
    from hrm_opt.methods.solve import solve
    from hrm_opt.methods.traverse.nlp import NlpOptions, solve_nlp
    from hrm_opt.methods.traverse.receding import Replanner
    from hrm_opt.problem.families import family_problems
    from hrm_opt.problem.problem import load_problem

    quick = repeats < 5
    out = []
    cyl = load_problem("paper_cylinders")
    # one full nlp solve and the receding traverses, alternating, warm (built once)
    solve_nlp(cyl, NlpOptions(), 0)
    Replanner(cyl).run()
    nlp_s, reopt, steps, totals, iters = [], [], [], [], []
    for _ in range(repeats):
        nlp_s.append(solve_nlp(cyl, NlpOptions(), 0).timings["solve_s"])
        rp = Replanner(cyl)
        windows = rp.run()
        solves = [w.solve_time_s for w in windows if w.replanned]
        reopt += solves
        totals.append(sum(solves))
        steps += [w.step_time_s for w in windows]
        iters += [w.iterations for w in windows if w.replanned]
    p99 = float(np.percentile(reopt, 99) * 1e3)
    out.append(_stats("receding", "window re-optimisation on paper_cylinders (warm)", reopt,
                      20.0, p99_ms=p99, p99_target_ms=50.0, p99_met=p99 <= 50.0,
                      windows=len(reopt), iterations_median=float(np.median(iters))))  # fmt: skip
    out.append(_stats("receding", "whole step on paper_cylinders (re-optimisation, commands, "
                      "their certification)", steps, None,
                      p99_ms=float(np.percentile(steps, 99) * 1e3), steps=len(steps)))  # fmt: skip
    nlp_ms = float(np.median(nlp_s) * 1e3)
    out.append(_stats("receding", "re-optimisation over a traverse (target 3x one nlp solve)",
                      totals, 3.0 * nlp_ms, nlp_solve_ms=nlp_ms,
                      ratio=float(np.median(totals) * 1e3 / nlp_ms)))  # fmt: skip
    # scene events: the receding method against the true scene, the one-shot plan, and
    # nlp with the final scene known from the start (does a certified path exist?)
    problems = [load_problem("moved_post"), *family_problems(
        EVENTS_FAMILY_QUICK if quick else EVENTS_FAMILY)]  # fmt: skip
    walls, solvable, certified, collide, missed, stopped_ok = [], 0, 0, 0, [], 0
    for p in problems:
        full = solve(p.known_from_start(), "nlp")
        one_shot = solve(p, "sqp")
        t0 = time.perf_counter()
        rec = solve(p, "receding")
        walls.append(time.perf_counter() - t0)
        collide += one_shot.status.value == "collision"
        certified += rec.success
        if full.success:
            solvable += 1
            if not rec.success:
                missed.append(p.name)
        elif not rec.success and rec.status.value == "infeasible":
            stopped_ok += 1  # a safe stop where no certified path exists
    out.append(_stats("receding", f"receding on moved_post + {len(problems) - 1} events problems "
                      "(whole run)", walls, None,
                      final_scene_solvable=f"{solvable}/{len(problems)}",
                      receding_certified=f"{certified}/{len(problems)}",
                      certified_where_solvable=f"{solvable - len(missed)}/{solvable}",
                      missed=",".join(missed) or "none",
                      safe_stops_where_unsolvable=f"{stopped_ok}/{len(problems) - solvable}",
                      one_shot_collisions=f"{collide}/{len(problems)}"))  # fmt: skip
    return out + bench_point_clouds(quick)


#: the generated traverse families of the ``families`` section (issue 18): the 50-problem
#: family of tight gaps (cylinders + plates), wider gaps, and the events family with its
#: final scene known from the start; quick: three members each
TRAVERSE_FAMILIES = (
    "cylinders?n=25&gap=1.1..1.6&seed=0",
    "plates?n=25&gap=1.1..1.6&seed=100",
    "cylinders?n=10&gap=1.6..2.2&seed=200",
    "plates?n=10&gap=1.6..2.2&seed=300",
    "events?n=10&gap=1.3..1.6&seed=0",
)


def bench_families(repeats: int) -> list[Measurement]:
    """``geometric`` and ``geometric+`` on every generated traverse family: certified
    successes and the solve time (reference excluded) per method and family."""
    from hrm_opt.methods.solve import solve
    from hrm_opt.problem.families import family_problems, parse_family

    quick = repeats < 5
    out = []
    for spec in TRAVERSE_FAMILIES:
        if quick:
            spec = spec.replace("n=25", "n=3").replace("n=10", "n=3")
        problems = family_problems(spec)
        if parse_family(spec).kind == "events":
            problems = [p.known_from_start() for p in problems]
        for method in ("geometric", "geometric+"):
            times, certified, references = [], 0, []
            for p in problems:
                r = solve(p, method)
                certified += r.success
                times.append(r.timings.get("solve_s", math.nan))
                references.append(r.stats.get("references", 1))
            n = len(problems)
            out.append(_stats("families", f"{method} on {spec} (solve, excl. reference)", times,
                              None, certified=f"{certified}/{n}", certified_rate=certified / n,
                              references_median=float(np.median(references))))  # fmt: skip
    return out


def bench_point_clouds(quick: bool = False) -> list[Measurement]:
    """The point-cloud problems: each method certified against the cloud, measured
    against the true posts or blades (part of the ``receding`` section)."""
    from hrm_opt.certify.certifier import certify_trajectory
    from hrm_opt.constants import CLEARANCE_MARGIN
    from hrm_opt.geometry.pointcloud import cloud_gap
    from hrm_opt.methods.solve import solve
    from hrm_opt.problem.problem import load_problem

    out = []
    for sensed_name, truth_name in (("paper_cylinders_scan", "paper_cylinders"),
                                    ("blade_row_pointcloud", "blade_row")):  # fmt: skip
        sensed, truth = load_problem(sensed_name), load_problem(truth_name)
        for method in ("geometric", "nlp", "sqp", "receding") if not quick else ("receding",):
            t0 = time.perf_counter()
            r = solve(sensed, method)
            wall = time.perf_counter() - t0
            if r.q is None:
                out.append(
                    _nan_row("receding", f"{method} on {sensed_name}", status=r.status.value)
                )
                continue
            true_clear = certify_trajectory(truth, r.d, r.q).min_clearance_m
            clouds = [o for o in sensed.scene.obstacles if not o.analytic and o.surface.points_only]
            gap = max(float(getattr(o, "gap", math.nan)) for o in clouds)
            if not math.isfinite(gap):  # a cloud read from a file: against the truth
                pts = np.vstack([o.surface_points(0.002) for o in truth.scene.obstacles
                                 if hasattr(o, "surface_points")])  # fmt: skip
                lo, hi = np.vstack([o.world_points for o in clouds]).min(0), np.vstack(
                    [o.world_points for o in clouds]).max(0)  # fmt: skip
                pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]  # what it covers
                gap = cloud_gap(np.vstack([o.world_points for o in clouds]), pts)
            bound = CLEARANCE_MARGIN - gap
            out.append(_stats("receding", f"{method} on {sensed_name} vs the true {truth_name}",
                              [wall], None, status=r.status.value,
                              cloud_clearance_mm=1e3 * r.min_clearance_m,
                              true_clearance_mm=1e3 * true_clear, gap_mm=1e3 * gap,
                              margin_minus_gap_mm=1e3 * bound,
                              bound_met=bool(true_clear >= bound),
                              cloud_minus_gap_met=bool(true_clear >= r.min_clearance_m - gap),
                              ))  # fmt: skip
    return out


_RUNNERS = {
    "kinematics": bench_kinematics,
    "envelope": bench_envelope,
    "clearance": bench_clearance,
    "methods": bench_methods,
    "scan": bench_scan,
    "timing": bench_timing,
    "table_iii": bench_table_iii,
    "cache": bench_cache,
    "batch": bench_batch,
    "reach": bench_reach,
    "receding": bench_receding,
    "families": bench_families,
}


def run_benchmarks(
    sections=DEFAULT_SECTIONS, quick: bool = False, progress=None, peers=(), protocols=None
) -> dict:
    """Run the benchmark sections; returns ``{"machine": ..., "measurements": [...]}``.

    Parameters
    ----------
    sections : iterable of str
        Subset of :data:`SECTIONS` (default :data:`DEFAULT_SECTIONS`: all but ``reach``).
    quick : bool
        Fewer repeats (3 instead of 11), for a smoke run.
    progress : callable, optional
        Called with each section name before it runs.
    peers : iterable of str
        Peer libraries for the ``reach`` section (:data:`hrm_opt.apps.peers.PEERS`).
    protocols : iterable of str, optional
        Target protocols of the ``table_iii`` section (default both of
        :data:`~hrm_opt.methods.scan.table_iii.PROTOCOLS`).
    """
    from hrm_opt.apps.peers import PEERS, peer_status

    peers = tuple(peers)
    bad = [p for p in peers if p not in PEERS]
    if bad:
        from hrm_opt.exceptions import BadInputError

        raise BadInputError(f"unknown peer {bad[0]!r} (known: {', '.join(PEERS)})", field="peer")
    import casadi
    import coal
    import pinocchio

    repeats = 3 if quick else 11
    machine = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "coal": getattr(coal, "__version__", "?"),
        "casadi": casadi.__version__,
        "repeats": repeats,
    }
    for p in peers:
        machine[p] = peer_status(p)
    ms = []
    for s in sections:
        if progress is not None:
            progress(s)
        if s == "reach":
            ms.extend(_RUNNERS[s](repeats, peers))
        elif s == "table_iii" and protocols:
            ms.extend(_RUNNERS[s](repeats, tuple(protocols)))
        else:
            ms.extend(_RUNNERS[s](repeats))
    report = {"machine": machine, "measurements": [asdict(m) | {"met": m.met} for m in ms]}
    if "table_iii" in sections:
        report["table_iii"] = table_iii_rows(report)
    return report


def format_report(report: dict) -> str:
    """The benchmark report as a text table (median, IQR, min..max, target)."""
    m = report["machine"]
    lines = [
        f"python {m['python']} on {m['machine']} ({m['cpus']} cpus), numpy {m['numpy']}, "
        f"pinocchio {m['pinocchio']}, coal {m['coal']}, casadi {m['casadi']}; "
        f"{m['repeats']} repeats" + "".join(f"; {p} {m[p]}" for p in ("drake", "pink") if p in m),
        f"{'benchmark':<62} {'median':>9} {'IQR':>17} {'min..max':>19}  target",
    ]
    section = None
    for r in report["measurements"]:
        if r["section"] != section:
            section = r["section"]
            lines.append(f"[{section}]")
        tgt = ""
        if r["target_ms"] is not None:
            tgt = f"{r['target_ms']:g} ms {'met' if r['met'] else 'MISSED'}"
        lines.append(
            f"  {r['name']:<60} {r['median_ms']:>7.3f}ms "
            f"{r['q1_ms']:>7.3f}..{r['q3_ms']:<7.3f}ms "
            f"{r['min_ms']:>8.3f}..{r['max_ms']:<8.3f}ms  {tgt}"
        )
        extra = {k: v for k, v in r["extra"].items()}
        if extra:
            parts = [
                f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in extra.items()
            ]
            lines.append("      " + ", ".join(parts))
    return "\n".join(lines)
