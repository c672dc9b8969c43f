# ruff: noqa: E501  (cell sources are notebook code, kept readable as written)
"""Write the notebooks in ``notebooks/`` from the cell sources below (no outputs stored).

    python scripts/make_notebooks.py

The test suite executes every notebook (``tests/test_notebooks.py``), so they cannot rot;
edit the cells here and re-run this script rather than editing the ``.ipynb`` by hand.
Each notebook runs from the repository root and saves its figures under
``out/notebooks/`` (gitignored).
"""

from __future__ import annotations

from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent

SETUP = """\
import os
from pathlib import Path
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
%matplotlib inline
ROOT = Path.cwd()
while not (ROOT / "pyproject.toml").exists():
    ROOT = ROOT.parent
os.chdir(ROOT)
OUT = ROOT / "out" / "notebooks"
OUT.mkdir(parents=True, exist_ok=True)
"""

NOTEBOOKS = {
    "01_envelope": [
        (
            "md",
            "# The 3D dynamic safety envelope (3DSE) and Fig. 9 of the paper\n\n"
            "A link of length $L_D$ slides through a corner of the node path with its rear "
            "end on the incoming segment and its front end on the outgoing one. The region it "
            "sweeps (grown by the link radius $d_w$) is the 3DSE. Its deviation from the "
            "polyline, the Hausdorff distance $L_H$, grows with the deflection $\\alpha$ and "
            "is exactly linear in $L_D$.",
        ),
        ("code", SETUP),
        (
            "code",
            """\
from hrm_opt.geometry.envelope import SafetyEnvelope, deviation_hausdorff, envelope_curve
from hrm_opt.geometry.pipeline import summarize
alphas = np.radians(np.linspace(0, 90, 46))
LH = [1e3 * deviation_hausdorff(a, 0.100) for a in alphas]
lengths = np.array([0.08, 0.10, 0.12, 0.14])
LH_L = [1e3 * deviation_hausdorff(np.radians(60), L) for L in lengths]
for a in (30, 60, 90):
    print(f"L_H({a} deg, L_D = 100 mm) = {1e3 * deviation_hausdorff(np.radians(a), 0.1):.3f} mm")
""",
        ),
        (
            "code",
            """\
fig, axs = plt.subplots(1, 4, figsize=(15, 3.4))
for a in (0, 30, 60, 90):
    tp = np.array([-0.1, 0, 0]); tn = 0.1 * np.array([np.cos(np.radians(a)), np.sin(np.radians(a)), 0])
    env = SafetyEnvelope.from_nodes(tp, np.zeros(3), tn, 0.1, 0.01)
    o = env.outline()
    axs[0].plot(o[:, 0], o[:, 1], label=f"{a} deg")
axs[0].set_aspect("equal"); axs[0].legend(fontsize=7); axs[0].set_title("(a) 3DSE, L_D = 100 mm")
axs[1].plot(np.degrees(alphas), LH); axs[1].set_xlabel("alpha [deg]"); axs[1].set_ylabel("L_H [mm]")
axs[1].set_title("(b) L_H vs alpha")
for L in lengths:
    tp = np.array([-L, 0, 0]); tn = L * np.array([np.cos(np.radians(60)), np.sin(np.radians(60)), 0])
    o = SafetyEnvelope.from_nodes(tp, np.zeros(3), tn, L, 0.01).outline()
    axs[2].plot(o[:, 0], o[:, 1], label=f"{1e3 * L:.0f} mm")
axs[2].set_aspect("equal"); axs[2].legend(fontsize=7); axs[2].set_title("(c) 3DSE, alpha = 60 deg")
axs[3].plot(1e3 * lengths, LH_L, "o-"); axs[3].set_xlabel("L_D [mm]"); axs[3].set_title("(d) L_H vs L_D")
fig.tight_layout(); fig.savefig(OUT / "fig9.png", dpi=100)
""",
        ),
        (
            "code",
            """\
# linear in L_D, increasing in alpha, zero when straight
ratios = np.array(LH_L) / lengths
assert np.allclose(ratios, ratios[0]) and np.all(np.diff(LH[1:]) > 0) and LH[0] == 0
s = summarize(np.radians(60), 0.1285, 0.05)
print(s)
""",
        ),
    ],
    "02_sine_tracking": [
        (
            "md",
            "# Fig. 10: tracking the paper's sinusoid, eq. (17)\n\n"
            "The nodes are placed exactly $L_D$ apart on $y = A_c \\sin(\\omega_c x)$, the "
            "sliding window gives the whole-body configuration $q(d_B)$, and the virtual "
            "guiding pipeline is compared with the union of the 3DSEs.",
        ),
        ("code", SETUP),
        (
            "code",
            """\
from hrm_opt import load_problem, solve
from hrm_opt.methods.traverse.pipeline import free_volume_report
from hrm_opt.geometry.tracking import NodePath
problem = load_problem("problems/paper_sine.toml")
result = solve(problem, "geometric")
print(result.status, result.message)
path = NodePath(result.nodes, problem.robot.link_length, result.goal_fraction)
report = free_volume_report(problem, path, inflation=problem.robot.link_radius)
print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in report.items()})
""",
        ),
        (
            "code",
            """\
d, q = result.d, result.q
ref = np.asarray(result.reference)
dense = np.vstack([np.linspace(a, b, 20, endpoint=False) for a, b in zip(ref[:-1], ref[1:])])
dev = []
for qk in q[:: max(1, len(q) // 200)]:
    nodes = problem.robot.nodes(qk)
    mids = np.vstack([np.linspace(a, b, 9) for a, b in zip(nodes[:-1], nodes[1:])])
    dev.append(np.min(np.linalg.norm(mids[:, None] - dense[None], axis=2), axis=1).max())
fig, axs = plt.subplots(1, 3, figsize=(15, 3.6))
axs[0].plot(ref[:, 0], ref[:, 1], "k:", label="reference")
axs[0].plot(result.nodes[:, 0], result.nodes[:, 1], "o-", label="nodes T_i")
axs[0].set_aspect("equal"); axs[0].legend(); axs[0].set_title("(a)/(b) path and nodes")
bends = np.degrees(np.array([problem.robot.bend_angles(x) for x in q]))
axs[1].plot(d, bends); axs[1].set_xlabel("d_B [m]"); axs[1].set_ylabel("bend [deg]")
axs[1].set_title("(c) joint angles over base travel")
axs[2].plot(np.linspace(d[0], d[-1], len(dev)), 1e3 * np.array(dev))
axs[2].set_xlabel("d_B [m]"); axs[2].set_ylabel("deviation [mm]"); axs[2].set_title("(d) path deviation")
fig.tight_layout(); fig.savefig(OUT / "fig10.png", dpi=100)
print(f"max deviation {1e3 * max(dev):.1f} mm")
""",
        ),
    ],
    "03_confined_space": [
        (
            "md",
            "# Fig. 11: inflation vs the 3DSE rules vs optimisation\n\n"
            "Every method solves the same problem and every result goes through the same "
            "independent certifier (Pinocchio FK + coal on the real link geometry).",
        ),
        ("code", SETUP),
        (
            "code",
            """\
from hrm_opt import load_problem, solve, summarize
from hrm_opt.apps.compare import format_table
rows = {}
for name in ("paper_cylinders", "blade_row"):
    problem = load_problem(f"problems/{name}.toml")
    rows[name] = [solve(problem, m) for m in ("inflation", "geometric", "nlp", "sqp")]
    print(f"== {name}")
    for r in rows[name]:
        print(f"  {r.method:<10} {r.status.value:<10} length {1e3 * r.path_length_m:7.1f} mm  "
              f"clearance {1e3 * r.min_clearance_m:6.2f} mm  max bend {r.max_bend_deg:5.1f} deg")
""",
        ),
        (
            "code",
            """\
fig, axs = plt.subplots(1, 2, figsize=(14, 3.6))
for r in rows["paper_cylinders"]:
    if r.success:
        bends = np.degrees(np.array([load_problem("problems/paper_cylinders.toml").robot.bend_angles(x) for x in r.q[::5]]))
        axs[0].plot(r.d[::5], bends.max(axis=1), label=r.method)
axs[0].set_xlabel("d_B [m]"); axs[0].set_ylabel("largest bend [deg]"); axs[0].legend()
for r in rows["paper_cylinders"]:
    if r.nodes is not None:
        axs[1].plot(r.nodes[:, 0], r.nodes[:, 1], "o-", ms=3, label=f"{r.method} ({r.status.value})")
axs[1].set_aspect("equal"); axs[1].legend(fontsize=7); axs[1].set_title("paper_cylinders, top view")
fig.tight_layout(); fig.savefig(OUT / "fig11.png", dpi=100)
""",
        ),
        (
            "code",
            """\
from hrm_opt.apps.viewer import view_results
problem = load_problem("problems/paper_cylinders.toml")
view = view_results(problem, rows["paper_cylinders"])
size = view.save_html(OUT / "paper_cylinders.html")
print(f"static viewer: {size / 1024:.0f} KiB")
view.vis.render_static()  # the meshcat scene, embedded
""",
        ),
    ],
    "04_scanning": [
        (
            "md",
            "# Fig. 12-13 and Table III: heuristic serpentine IK vs optimisation IK\n\n"
            "The base is fixed; the tip follows a scan path on the blade with the camera "
            "axis along the surface normal; the joints in the confined region are limited "
            "to $\\lambda \\hat\\theta$ (eq. 16).",
        ),
        ("code", SETUP),
        (
            "code",
            """\
from hrm_opt.methods.scan.table_iii import table_iii
for method in ("heuristic", "qp", "nlp"):
    for row in table_iii(method, n_targets=20, tolerances=(1e-2, 1e-4, 1e-6), limits_deg=(60, 20)):
        print(f"{method:<9} D = {1e3 * row['tolerance_m']:g} mm, {row['limit_deg']:.0f} deg: "
              f"success {row['success_rate']:.2f}, iterations {row['iterations_median']:.0f}, "
              f"{row['time_median_ms']:.3f} ms")
""",
        ),
        (
            "code",
            """\
from hrm_opt import load_problem, solve
scans = {}
for mode in ("vertical", "surround"):
    problem = load_problem(f"problems/blade_scan_{mode}.toml")
    for m in ("heuristic", "nlp", "qp"):
        r = solve(problem, m)
        scans[(mode, m)] = (problem, r)
        mt = r.metrics
        print(f"{mode:<9} {m:<9} {r.status.value:<8} confined motion {mt['joint_motion_confined_rad']:.3f} rad, "
              f"work {mt['joint_motion_work_rad']:.3f} rad, clearance {1e3 * r.min_clearance_m:.1f} mm")
""",
        ),
        (
            "code",
            """\
fig, axs = plt.subplots(1, 3, figsize=(15, 3.6))
for k, m in enumerate(("heuristic", "nlp", "qp")):
    problem, r = scans[("vertical", m)]
    bends = np.degrees(np.array([problem.robot.bend_angles(x) if np.all(np.isfinite(x)) else np.full(8, np.nan) for x in r.q]))
    axs[k].plot(bends); axs[k].set_title(f"vertical scan, {m}"); axs[k].set_xlabel("scan point")
axs[0].set_ylabel("bend of each joint [deg]")
fig.tight_layout(); fig.savefig(OUT / "fig13.png", dpi=100)
""",
        ),
    ],
    "05_geometric_vs_optimised": [
        (
            "md",
            "# Geometric rules vs optimisation over a generated problem family\n\n"
            "A seeded family of confined-space problems (cylinder forests and plate slots, "
            "gaps 1.1-1.6 x the arm's diameter). The full 50-problem comparison is "
            "`python scripts/compare.py` (figures in BENCHMARKS.md); here a small subset.",
        ),
        ("code", SETUP),
        (
            "code",
            """\
from hrm_opt import compare, family_problems, summarize
from hrm_opt.apps.compare import format_table, paired
problems = family_problems("cylinders?n=1&gap=1.5&seed=3") + family_problems("plates?n=2&gap=1.3..1.6&seed=101")
opts = {m: {"time_limit": 8.0} for m in ("nlp", "sqp")}
results = compare(problems, ("inflation", "geometric", "nlp", "sqp"), options=opts)
rows = summarize(results)
print(format_table(rows))
print("nlp vs geometric:", paired(results, "nlp", "geometric"))
""",
        ),
        (
            "code",
            """\
fig, axs = plt.subplots(1, 3, figsize=(14, 3.4))
names = [r.method for r in rows]
axs[0].bar(names, [100 * r.success_rate for r in rows]); axs[0].set_ylabel("certified success [%]")
axs[1].bar(names, [1e3 * r.path_length_m for r in rows]); axs[1].set_ylabel("median length [mm]")
axs[2].bar(names, [1e3 * r.solve_time_s for r in rows]); axs[2].set_ylabel("median solve time [ms]")
fig.tight_layout(); fig.savefig(OUT / "comparison.png", dpi=100)
""",
        ),
    ],
}


def main() -> None:
    out = ROOT / "notebooks"
    out.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        nb.cells = [
            nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
            for kind, src in cells
        ]
        nbformat.write(nb, out / f"{name}.ipynb")
        print(f"wrote notebooks/{name}.ipynb")


if __name__ == "__main__":
    main()
