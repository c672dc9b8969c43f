# ruff: noqa: E501  (cell sources are notebook code and prose, kept readable as written)
"""Cells of ``notebooks/04_scanning.ipynb``: heuristic serpentine IK against optimisation IK
(the paper's Table III, Figs. 12 and 13)."""

CELLS = [
    (
        "md",
        r"""
# Scanning a blade with a fixed base: heuristic serpentine IK or optimisation IK? (Table III, Figs. 12-13)

**Question.** For inspection the base stays put and only the arm moves: its tip (the camera)
must visit a sequence of scan points on a blade with the camera axis along the surface
normal, while the joints inside the confined region bend less than the others. The paper
solves each point with a heuristic serpentine IK, iterating link by link until the tip is
within $D$ of the target. How many iterations does it need as $D$ shrinks and the joints are
limited more (Table III), and does it reach every scan point as well, as accurately and with
as little motion of the confined joints as an optimisation-based IK?

**Set-up.** Three IK methods: `heuristic` (the paper's serpentine IK, with a 3DSE collision
check per point), `nlp` (a nonlinear program solved by IPOPT) and `qp` (sequential quadratic
programs). *Table III*: `hrm_opt.methods.scan.table_iii` draws 50 reachable tip targets
(tips of random configurations, seeded) and solves each from the straight arm, without
obstacles, position only, at the bend limits $\theta_c$ = 60, 40, 20° and the tolerances
$D$ = 10 mm to 0.001 mm: success rate, iterations and time per solve [ms] of the converged
solves. The paper does not say how its targets were drawn, so two protocols: *same-limit*,
each $\theta_c$ with its own targets from configurations bent within that same limit; and
*paper*, one target set from configurations bent within 60° solved at every $\theta_c$.
*Scans*: the arm `hrm16` (8 universal joints, link length 128.5 mm, link radius 50 mm) with
its base fixed in front of `blade_0` of a four-blade row on a hub. `problems/blade_scan_vertical.toml`
is a serpentine raster of 5 × 13 points (60 × 120 mm, 70 mm stand-off) with the four
proximal joints limited to 30° and the four distal ones to 45°, as in the paper's vertical
scan; `problems/blade_scan_surround.toml` is a closed loop of camera poses on a 30 mm circle
around a damage point, each camera aimed at it, limits 45° and 60°. Each point is solved
from the previous solution; a point counts as reached when the certifier (Pinocchio forward
kinematics) finds the tip within 1 mm and the axis within 2°. Measured: points reached,
largest tip error [mm], largest camera-axis error [deg], the certified clearance between the
links and the blades over the whole motion (approach from the arrival configuration
included) [mm], the joint motion $\sum_k \|\Delta q_k\|$ [rad] in the confined and in the
free region, and the bends at the scan points [deg] against the regional limits.
""",
    ),
    (
        "code",
        """
from hrm_opt.methods.scan.table_iii import PAPER_TABLE_III, PROTOCOLS, paper_cell_met, table_iii

METHODS = ("heuristic", "nlp", "qp")
TOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)  # D [m]
LIMITS = (60, 40, 20)  # theta_c [deg]
tab = {(p, m): table_iii(m, n_targets=50, tolerances=TOLS, limits_deg=LIMITS, protocol=p)
       for p in PROTOCOLS for m in METHODS}
rows = {(p, m, r["tolerance_m"], r["limit_deg"]): r for (p, m), rs in tab.items() for r in rs}
row = {k[1:]: r for k, r in rows.items() if k[0] == "same-limit"}  # the figures below
prow = {k[1:]: r for k, r in rows.items() if k[0] == "paper"}
for p, table in (("same-limit", row), ("paper", prow)):
    print(f"Table III, {p} protocol, 50 targets: median iterations (95th percentile) / success rate")
    print("method      D [mm]   " + "   ".join(f"theta_c = {c} deg".ljust(19) for c in LIMITS))
    for m in METHODS:
        for D in TOLS:
            cells = [f"{table[m, D, float(c)]['iterations_median']:5.1f} ({table[m, D, float(c)]['iterations_p95']:5.1f}) / "
                     f"{table[m, D, float(c)]['success_rate']:.2f}" for c in LIMITS]
            print(f"{m:<10} {1e3 * D:7.3f}   " + "   ".join(cells))
    print()
print("the paper's Table III (heuristic, iterations): D = 10, 1, 0.1, 0.01, 0.001 mm")
print("  theta_c = 60 deg: 2, 5, 7, 9, 12;  40 deg: 3, 5, 8, 10, 13;  20 deg: 5, 8, 12, 16, 20")
""",
    ),
    (
        "code",
        """
print("time per solve [ms], median (95th percentile), for theta_c = " + ", ".join(f"{c}" for c in LIMITS) + " deg")
for m in METHODS:
    for D in TOLS:
        cells = [f"{row[m, D, float(c)]['time_median_ms']:.3f} ({row[m, D, float(c)]['time_p95_ms']:.3f})" for c in LIMITS]
        print(f"{m:<10} D = {1e3 * D:g} mm: " + " | ".join(cells))
print("the paper's heuristic (its Table III): 0.023 to 0.222 ms")
""",
        ["timings"],
    ),
    (
        "md",
        r"""
**The protocol question.** Under the same-limit protocol the heuristic needs several times the
paper's iterations at 40° and 20°. The cause is the target set, not the cone limits: targets
from configurations bent within 20° lie near full reach with a nearly straight arm, where
FABRIK-style passes converge slowly even without limits. Solving one set of targets drawn from
60° configurations at every limit (the *paper* protocol) gives the paper's counts: below, each
cell of the heuristic against the paper (the target: within 25 %, or within one iteration where
the paper's count is at most 5), with the share of targets reached — at 20° about half are out
of reach within the limit, which is the paper's remark that "smaller $\theta_c$ may lead to the
failure of IK solutions".
""",
    ),
    (
        "code",
        """
print("heuristic, paper protocol: median iterations (paper) per D, success rate")
for c in LIMITS:
    cells = []
    for D in TOLS:
        r = prow["heuristic", D, float(c)]
        ok = paper_cell_met(r["iterations_median"], PAPER_TABLE_III[(D, c)])
        cells.append(f"{r['iterations_median']:4.0f} ({PAPER_TABLE_III[(D, c)]:2d}){'' if ok else ' MISSED'}")
    rate = min(prow["heuristic", D, float(c)]["success_rate"] for D in TOLS)
    print(f"  theta_c = {c} deg: " + "  ".join(cells) + f"   reached {100 * rate:.0f} %")
cells_met = sum(paper_cell_met(prow["heuristic", D, float(c)]["iterations_median"], PAPER_TABLE_III[(D, c)])
                for D in TOLS for c in LIMITS)
same_met = sum(paper_cell_met(row["heuristic", D, float(c)]["iterations_median"], PAPER_TABLE_III[(D, c)])
               for D in TOLS for c in LIMITS)
print(f"cells within the target: paper protocol {cells_met} of 15, same-limit protocol {same_met} of 15")
""",
    ),
    (
        "md",
        r"""
**Cone or per angle?** Eq. (16) is printed for $\theta_i, i \in \{1..16\}$: sixteen angles for
eight universal joints, so it may also bound each of a joint's two angles instead of its bend.
`SerpentineOptions(limit_shape="box")` reads it that way (a frame carried along the chain; the
backward pass clips both angles). The box holds the cone, so it admits more configurations.
Below, the paper protocol's targets under both readings, at $D$ = 0.001 mm.
""",
    ),
    (
        "code",
        """
from hrm_opt.methods.scan.table_iii import heuristic_table_iii

for shape in ("cone", "box"):
    rows_s = heuristic_table_iii(n_targets=50, tolerances=(1e-6,), protocol="paper", limit_shape=shape)
    print(f"{shape:>4}: " + "   ".join(f"{r['limit_deg']:.0f} deg: {r['iterations_median']:.0f} iterations, "
                                     f"{100 * r['success_rate']:.0f} % reached" for r in rows_s))
""",
    ),
    (
        "md",
        r"""
The iteration counts change by a few, and the heuristic reaches *fewer* targets with the box
(on 200 targets: the same counts to within 2 and 2-8 % fewer reached): clipping two angles in a turning frame jams the passes more often than projecting onto a
cone (the forward pass, which has no frames, can only use the cone around the box). So the
reading does not change Table III; the cone stays the default (200-target figures in
BENCHMARKS.md).
""",
    ),
    (
        "md",
        r"""
**Table III as a figure.** Median iterations against $D$ for each bend limit (left three
panels; the paper's heuristic as black crosses), and the median time per solve (right; run
times of this machine, in Python).
""",
    ),
    (
        "code",
        """
from matplotlib.ticker import FormatStrFormatter, NullFormatter

from hrm_opt.apps.style import COLORS, LINE_STYLES, method_color


def plain_log_axes(ax):
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(NullFormatter())


PAPER = {60: (2, 5, 7, 9, 12), 40: (3, 5, 8, 10, 13), 20: (5, 8, 12, 16, 20)}
D_mm = 1e3 * np.array(TOLS)
fig, axs = plt.subplots(1, 4, figsize=(13, 3.3), layout="constrained")
for k, c in enumerate(LIMITS):
    ax = axs[k]
    for n, m in enumerate(METHODS):
        its = [row[m, D, float(c)]["iterations_median"] for D in TOLS]
        ax.plot(D_mm, its, color=method_color(m), ls=LINE_STYLES[n], marker="o", ms=3, lw=1.5, label=m)
    ax.plot(D_mm, PAPER[c], "x", color=COLORS["goal"], ms=6, label="paper (heuristic)")
    ax.set_xscale("log"); ax.set_yscale("log"); ax.invert_xaxis()
    ax.set_xlabel("tolerance D [mm]"); ax.set_ylabel("median iterations")
    ax.set_title(f"theta_c = {c} deg")
    ax.set_yticks([2, 5, 10, 20, 50, 100]); plain_log_axes(ax)
axs[0].legend(fontsize=7)
ax = axs[3]
for n, m in enumerate(METHODS):
    ax.plot(D_mm, [row[m, D, 20.0]["time_median_ms"] for D in TOLS], color=method_color(m),
            ls=LINE_STYLES[n], marker="o", ms=3, lw=1.5, label=f"{m}, 20 deg")
    ax.plot(D_mm, [row[m, D, 60.0]["time_median_ms"] for D in TOLS], color=method_color(m),
            ls=LINE_STYLES[n], marker="s", ms=3, lw=0.8, alpha=0.6, label=f"{m}, 60 deg")
ax.set_xscale("log"); ax.set_yscale("log"); ax.invert_xaxis()
ax.set_xlabel("tolerance D [mm]"); ax.set_ylabel("median time per solve [ms]")
ax.set_title("time per solve (this machine)"); ax.legend(fontsize=6, ncols=2)
plain_log_axes(ax)
plt.show()
""",
        ["timings"],
    ),
    (
        "md",
        r"""
**The two scans.** Each method solves both scans; the table follows the command line's scan
summary (`_print_scan` in `hrm_opt/apps/cli.py`): the certifier's tip and axis errors over the reached points, its
smallest clearance over the whole motion and where it occurs (a scan point index; a negative
fraction is on the approach from the arrival configuration to point 0), and the joint motion.
""",
    ),
    (
        "code",
        """
from hrm_opt import load_problem, solve

scans, bend_max = {}, {}
for mode in ("vertical", "surround"):
    problem = load_problem(f"problems/blade_scan_{mode}.toml")
    for m in METHODS:
        scans[mode, m] = (problem, solve(problem, m))
print("scan      method     reached   tip error  axis error  clearance  (at point)   confined    free      largest bend [deg]")
print("                               max [mm]   max [deg]   [mm]                    motion [rad]          confined / free (limits)")
for (mode, m), (problem, r) in scans.items():
    mt, cert, st = r.metrics, r.certificate, r.stats
    reached = sum(p.success for p in r.points)
    lim = np.degrees(problem.task.bend_limits(problem.robot))
    nc = problem.task.confined_joints
    ok = np.all(np.isfinite(r.q), axis=1)
    bends = np.degrees(np.array([problem.robot.bend_angles(q) for q in r.q[ok]]))
    bend_max[mode, m] = (bends[:, :nc].max(), bends[:, nc:].max(), lim[0], lim[-1])
    print(f"{mode:<9} {m:<9}  {reached:>3} / {len(r.points):<3}  {1e3 * mt['position_error_max_m']:9.4f}  "
          f"{mt['axis_error_max_deg']:10.4f}  {1e3 * r.min_clearance_m:9.2f}  ({cert['clearance_at']:6.2f})   "
          f"{mt['joint_motion_confined_rad']:8.3f}  {mt['joint_motion_work_rad']:8.3f}      "
          f"{bends[:, :nc].max():5.2f} / {bends[:, nc:].max():5.2f} ({lim[0]:.0f} / {lim[-1]:.0f})")
for (mode, m), (problem, r) in scans.items():
    for p in r.points:
        if not p.success:
            print(f"{mode} {m}: point {p.index} missed: {p.message}")
""",
    ),
    (
        "code",
        """
for (mode, m), (problem, r) in scans.items():
    t = r.timings
    print(f"{mode:<9} {m:<9}: IK per point (median) {1e3 * t['per_point_median_s']:.2f} ms, "
          f"all points {1e3 * t['solve_s']:.1f} ms, certification {1e3 * t['certify_s']:.1f} ms")
""",
        ["timings"],
    ),
    (
        "md",
        r"""
**Fig. 13(a), (b): where the scan points are.** A side view along the hub axis ($y$): the
blade row (grey), the arm at the first scan point (solved by `qp`, orange) and the scan
points (green), then per method a close-up of
`blade_0` with the scan points (the tip positions, 70 mm off the surface) green where reached
and red where missed, in scan order. The view is along $y$, so the raster and the circle,
which face the camera axis, appear foreshortened.
""",
    ),
    (
        "code",
        """
from hrm_opt.apps.plots import draw_obstacles

fig, axs = plt.subplots(2, 4, figsize=(13, 6.6), layout="constrained")
for row_k, mode in enumerate(("vertical", "surround")):
    problem, r_qp = scans[mode, "qp"]
    P = 1e3 * np.asarray(problem.task.path.positions)
    ax = axs[row_k, 0]
    draw_obstacles(ax, problem, "xz")
    N = 1e3 * problem.robot.nodes(r_qp.q[0])
    ax.plot(N[:, 0], N[:, 2], "o-", color=COLORS["arm"], lw=2, ms=3, label="arm at point 0 (qp)")
    ax.plot(P[:, 0], P[:, 2], ".", color=COLORS["reached"], ms=2, label="scan points")
    ax.set_title(f"{mode} scan: the scene from the side", fontsize=9)
    ax.annotate("base", (N[0, 0], N[0, 2]), textcoords="offset points", xytext=(0, 6), fontsize=7)
    ax.annotate("blade_0", (1276, -330), textcoords="offset points", xytext=(-45, -4), fontsize=7)
    ax.annotate("hub", (1750, 0), ha="center", fontsize=7)
    ax.set_ylim(N[:, 2].min() - 60, None)
    lo, hi = P.min(axis=0) - 25, P.max(axis=0) + 25
    for k, m in enumerate(METHODS):
        problem, r = scans[mode, m]
        ax = axs[row_k, k + 1]
        draw_obstacles(ax, problem, "xz")
        ax.plot(P[:, 0], P[:, 2], "-", color="0.6", lw=0.6, zorder=2)
        good = np.array([p.success for p in r.points])
        ax.plot(P[good, 0], P[good, 2], "o", color=COLORS["reached"], ms=4, zorder=3,
                label=f"reached ({good.sum()})")
        if (~good).any():
            ax.plot(P[~good, 0], P[~good, 2], "X", color=COLORS["missed"], ms=8, mec="k", mew=0.5,
                    zorder=4, label=f"missed ({(~good).sum()})")
            for i in np.flatnonzero(~good):
                ax.annotate(f"{i}", (P[i, 0], P[i, 2]), textcoords="offset points", xytext=(6, 4), fontsize=7)
        ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[2], hi[2])
        ax.set_title(f"{mode}, {m}: {good.sum()} / {len(good)} reached", fontsize=9, color=method_color(m))
        ax.legend(fontsize=7, loc="upper left")
plt.show()
""",
    ),
    (
        "md",
        r"""
**Fig. 13(c): the joints during the scans.** The bend of each universal joint at each scan
point, one panel per scan and method: the four confined joints in the method's colour, the
four free ones in grey, each with its own dash pattern; the regional limits as red lines
(dashed: confined, dotted: free). Missed points are gaps.
""",
    ),
    (
        "code",
        """
fig, axs = plt.subplots(2, 3, figsize=(13, 6.2), layout="constrained", sharey="row")
for row_k, mode in enumerate(("vertical", "surround")):
    for k, m in enumerate(METHODS):
        problem, r = scans[mode, m]
        ax = axs[row_k, k]
        nc = problem.task.confined_joints
        lim = np.degrees(problem.task.bend_limits(problem.robot))
        bends = np.full((len(r.q), problem.robot.n_joints), np.nan)
        for i, q in enumerate(r.q):
            if np.all(np.isfinite(q)):
                bends[i] = np.degrees(problem.robot.bend_angles(q))
        for j in range(problem.robot.n_joints):
            conf = j < nc
            ax.plot(r.d, bends[:, j], color=method_color(m) if conf else COLORS["reference"],
                    ls=LINE_STYLES[j % nc % len(LINE_STYLES)], lw=1.5 if conf else 1.0,
                    label=f"joint {j + 1}" + (" (confined)" if conf else ""))
        ax.axhline(lim[0], color=COLORS["margin"], ls="--", lw=0.8)
        ax.axhline(lim[-1], color=COLORS["margin"], ls=":", lw=0.8)
        ax.set_title(f"{mode}, {m}", fontsize=9, color=method_color(m))
        ax.set_xlabel("scan point N_s"); ax.set_ylabel("bend [deg]")
        ax.set_ylim(0, lim[-1] + 8)
axs[0, 0].legend(fontsize=6, ncols=2, loc="upper right")
plt.show()
""",
    ),
    (
        "code",
        """
from IPython.display import Markdown

def _its(m, D, c):
    return row[m, D, float(c)]["iterations_median"]

def _succ(m):
    return min(r["success_rate"] for r in tab["same-limit", m])

res = {k: (sum(p.success for p in r.points), len(r.points), r) for k, (_, r) in scans.items()}
mt = {k: r.metrics for k, (_, r) in scans.items()}
ratios = [mt[mode, m]["joint_motion_confined_rad"] / mt[mode, "heuristic"]["joint_motion_confined_rad"]
          for mode in ("vertical", "surround") for m in ("nlp", "qp")]
_pv, _rv = scans["vertical", "heuristic"]
_b1 = np.degrees([_pv.robot.bend_angles(q)[0] for q in _rv.q])
at_limit = int(np.sum(_b1 >= bend_max["vertical", "heuristic"][2] - 0.01))
Markdown(f\"\"\"
**Conclusion.** *Table III.* The heuristic's iteration count grows steadily as $D$ shrinks,
as in the paper, and at $\\\\theta_c$ = 60° it is close to the paper's (median {_its('heuristic', 1e-2, 60):g}
at 10 mm to {_its('heuristic', 1e-6, 60):g} at 0.001 mm, against 2 to 12). With targets drawn per
limit (same-limit protocol) it needs far more than the paper reports at tighter limits:
{_its('heuristic', 1e-6, 40):g} at 40° and {_its('heuristic', 1e-6, 20):g} at 20° for $D$ = 0.001 mm
(paper: 13 and 20), converging on {100 * _succ('heuristic'):.0f} % of the targets. With one target
set from 60° configurations solved at every limit (paper protocol), {cells_met} of the 15 cells
land within the target of the paper's counts ({prow['heuristic', 1e-6, 40.0]['iterations_median']:g}
and {prow['heuristic', 1e-6, 20.0]['iterations_median']:g} at 0.001 mm), and at 20° only
{100 * min(prow['heuristic', D, 20.0]['success_rate'] for D in TOLS):.0f} % of the targets are reached,
the failures the paper warns of: the paper's table is most likely this protocol. The optimisation IKs hardly depend on
$D$: `qp` needs {min(_its('qp', D, c) for D in TOLS for c in LIMITS):.0f} to
{max(_its('qp', D, c) for D in TOLS for c in LIMITS):.0f} steps, and `nlp`'s IPOPT iteration count
does not change with $D$ at all ({_its('nlp', 1e-2, 60):.0f} at 60°, whatever $D$), i.e. its own
convergence test, not $D$, decides when it stops. The times per solve are in the timing cells
above (this machine, Python; not compared between runs).

*Scans.* On the vertical raster all three methods reach all {res['vertical', 'heuristic'][1]} points,
with the certified clearance to the blade at {1e3 * res['vertical', 'heuristic'][2].min_clearance_m:.1f},
{1e3 * res['vertical', 'nlp'][2].min_clearance_m:.1f} and {1e3 * res['vertical', 'qp'][2].min_clearance_m:.1f} mm
(heuristic, nlp, qp). On the surround loop the heuristic reaches {res['surround', 'heuristic'][0]} of
{res['surround', 'heuristic'][1]} points, as `nlp` and `qp` do; its hardest points need
{max(p.iterations for p in scans['surround', 'heuristic'][1].points)} iterations: when the cones of the last two
joints come to overlap, the last link snaps onto the camera axis and the tip error jumps before it
falls again (the stall test restarts there). The largest tip errors are
{1e3 * mt['vertical', 'heuristic']['position_error_max_m']:.3f} mm (heuristic, its own 0.01 mm tolerance),
{1e3 * max(mt['vertical', 'nlp']['position_error_max_m'], mt['surround', 'nlp']['position_error_max_m']):.4f} mm (nlp) and
{1e3 * max(mt['vertical', 'qp']['position_error_max_m'], mt['surround', 'qp']['position_error_max_m']):.3f} mm (qp), all far inside
the 1 mm acceptance. The camera axis is exact for the heuristic (largest error
{max(mt['vertical', 'heuristic']['axis_error_max_deg'], mt['surround', 'heuristic']['axis_error_max_deg']):.4f}°: it aligns the last link by construction),
within {max(mt['vertical', 'qp']['axis_error_max_deg'], mt['surround', 'qp']['axis_error_max_deg']):.3f}° for `qp`, and
{mt['vertical', 'nlp']['axis_error_max_deg']:.3f}° for `nlp` at every point: a constant offset of
{np.radians(mt['vertical', 'nlp']['axis_error_median_deg']):.4f} rad (the median equals the maximum),
because the NLP's camera-axis row is an inequality, $\\mathbf{{d}} \\cdot \\mathbf{{a}} \\ge \\cos(\\mathrm{{tol}}/2)$ with the
method's default axis tolerance of 0.01 rad (not the task's 2°), and IPOPT, minimising the joint change, stops on that bound.
The decisive difference is the motion of the confined joints: over the vertical raster the heuristic moves
them by {mt['vertical', 'heuristic']['joint_motion_confined_rad']:.2f} rad, the optimisation IKs by
{mt['vertical', 'nlp']['joint_motion_confined_rad']:.2f} (nlp) and {mt['vertical', 'qp']['joint_motion_confined_rad']:.2f} rad (qp),
{mt['vertical', 'heuristic']['joint_motion_confined_rad'] / mt['vertical', 'nlp']['joint_motion_confined_rad']:.1f} times less;
on the surround loop {mt['surround', 'heuristic']['joint_motion_confined_rad']:.2f} rad against
{mt['surround', 'nlp']['joint_motion_confined_rad']:.2f} and {mt['surround', 'qp']['joint_motion_confined_rad']:.2f} rad.
The free joints move
{mt['vertical', 'heuristic']['joint_motion_work_rad']:.2f} rad against {mt['vertical', 'nlp']['joint_motion_work_rad']:.2f}
and {mt['vertical', 'qp']['joint_motion_work_rad']:.2f} rad. The heuristic also works at the regional limits: its largest confined bend on the vertical raster is
{bend_max['vertical', 'heuristic'][0]:.2f}° (limit {bend_max['vertical', 'heuristic'][2]:.0f}°; joint 1 is within 0.01° of it at
{at_limit} of the {res['vertical', 'heuristic'][1]} points), against {bend_max['vertical', 'nlp'][0]:.1f}° (nlp) and {bend_max['vertical', 'qp'][0]:.1f}° (qp), whose objective is the
joint change with the confined joints weighted 100 times. So the heuristic reaches points about as well as the paper claims
(all on the raster, {res['surround', 'heuristic'][0]} of {res['surround', 'heuristic'][1]} on the loop), but it does not spare the
confined region: the optimisation IKs reach every point with {100 * min(ratios):.0f} to {100 * max(ratios):.0f} % of its confined-joint
motion and with margin to the confined limits.
\"\"\")
""",
    ),
]
