# ruff: noqa: E501  (cell sources are notebook code and prose, kept readable as written)
"""Cells of ``notebooks/03_confined_space.ipynb``: inflation vs the 3DSE rules vs
optimisation on the shipped confined-space problems (the paper's Fig. 11)."""

CELLS = [
    (
        "md",
        r"""
# Through the posts and between the blades: inflation, the 3DSE rules and optimisation (Fig. 11)

**Question.** The arm must thread its tip from outside a confined space to a goal inside it:
between rows of posts (`paper_cylinders`, the paper's Fig. 11 scene, 150 mm passages for an
arm of 100 mm diameter) and between two blades of an aero-engine row (`blade_row`, blade
meshes). Which planning rule gets through, how much clearance does it keep, and how long is
the path?

**Set-up.** Four methods on the same two problems:
- `inflation`: the classic baseline, plans the tip among obstacles grown by the link radius;
- `geometric`: the paper's Algorithm 1, which moves nodes until every corner's 3DSE is clear;
- `nlp`: the node path optimised with IPOPT, the 3DSE clearance as smooth inequality constraints;
- `sqp`: the same constraints, solved as a sequence of QPs.

Every result is checked by the independent certifier (Pinocchio forward kinematics and coal
distances on the real link geometry), and only a certified result counts as a success.
Lengths in mm, angles in degrees.
""",
    ),
    (
        "code",
        """
from hrm_opt import load_problem, solve
from hrm_opt.apps.plots import overview_figure, plot_clearance_profiles
from hrm_opt.apps.style import LINE_STYLES, method_color

METHODS = ("inflation", "geometric", "nlp", "sqp")
problems = {name: load_problem(name) for name in ("paper_cylinders", "blade_row")}
results = {name: [solve(p, m) for m in METHODS] for name, p in problems.items()}

for name, rs in results.items():
    print(name)
    print(f"  {'method':<10} {'status':<10} {'length':>10} {'clearance':>10} {'max bend':>9}  closest pair")
    for r in rs:
        c = r.certificate or {}
        length = f"{1e3 * r.path_length_m:.1f} mm" if np.isfinite(r.path_length_m) else "-"
        clear = f"{1e3 * r.min_clearance_m:.2f} mm" if np.isfinite(r.min_clearance_m) else "-"
        bend = f"{r.max_bend_deg:.1f} deg" if np.isfinite(r.max_bend_deg) else "-"
        pair = f"{c.get('clearance_link', '')} vs {c.get('clearance_obstacle', '')}" if c else r.message[:60]
        print(f"  {r.method:<10} {r.status.value:<10} {length:>10} {clear:>10} {bend:>9}  {pair}")
""",
    ),
    (
        "code",
        """
print("time per solve (reference, warm start, build, solve and certification) [ms]")
for name, rs in results.items():
    print(f"  {name:<16}" + "  ".join(f"{r.method} {1e3 * r.timings.get('total_s', r.solve_time_s):.0f}" for r in rs))
""",
        ["timings"],
    ),
    (
        "md",
        r"""
**The paths.** One panel per method, seen from above: the obstacles in grey, the region the
links sweep along the motion (grown by the link radius) as a tinted band, the node path up to
where the tip stops, and the other methods' paths as thin grey lines. A red cross marks the
closest pair of a colliding result.
""",
    ),
    (
        "code",
        """
fig = overview_figure(problems["paper_cylinders"], results["paper_cylinders"])
plt.show()
""",
    ),
    (
        "code",
        """
fig = overview_figure(problems["blade_row"], results["blade_row"])
plt.show()
""",
    ),
    (
        "md",
        r"""
**Clearance and bending along the motion.** Left: the certified clearance (the smallest
distance between any link and any obstacle) at each configuration along the base travel
$d_B$; below the red line links and obstacles touch. Right: the largest joint bend along the motion of the
`paper_cylinders` traverse, against the robot's bend limit.
""",
    ),
    (
        "code",
        """
fig, axs = plt.subplots(1, 3, figsize=(14, 3.4), layout="constrained")
for ax, name in zip(axs[:2], problems):
    plot_clearance_profiles(ax, problems[name], results[name])
    ax.set_title(f"{name}: clearance along the motion")
robot = problems["paper_cylinders"].robot
for k, r in enumerate(r for r in results["paper_cylinders"] if r.q is not None):
    bends = np.degrees([robot.bend_angles(q).max() for q in r.q[::4]])
    axs[2].plot(1e3 * r.d[::4], bends, color=method_color(r.method), ls=LINE_STYLES[k % len(LINE_STYLES)], label=r.method)
axs[2].axhline(np.degrees(robot.max_bend.min()), color="k", lw=0.8, ls="--", label="bend limit")
axs[2].set_xlabel("base travel d_B [mm]"); axs[2].set_ylabel("largest joint bend [deg]")
axs[2].set_title("paper_cylinders: bending"); axs[2].legend(fontsize=7)
plt.show()
""",
    ),
    (
        "code",
        """
from IPython.display import Markdown

def verdicts(name):
    return ", ".join(f"`{r.method}` {r.status.value}" for r in results[name])

def best(name):
    ok = [r for r in results[name] if r.success]
    return min(ok, key=lambda r: r.path_length_m) if ok else None

pc, br = results["paper_cylinders"], results["blade_row"]
infl = pc[0]
geo, nlp, sqp = pc[1], pc[2], pc[3]
bp, bb = best("paper_cylinders"), best("blade_row")
Markdown(f\"\"\"
**Conclusion.** On `paper_cylinders`: {verdicts("paper_cylinders")}. Inflation plans a
{1e3 * infl.path_length_m:.0f} mm path that the certifier rejects, with a clearance of
{1e3 * infl.min_clearance_m:.1f} mm: growing the obstacles by the link radius does not account
for the links cutting the corners, which is exactly what the 3DSE adds. The paper's geometric
rule gets through with {1e3 * geo.min_clearance_m:.1f} mm clearance on a
{1e3 * geo.path_length_m:.0f} mm path; the optimisers keep the same constraints and shorten it
to {1e3 * nlp.path_length_m:.0f} mm (`nlp`) and {1e3 * sqp.path_length_m:.0f} mm (`sqp`), with
{1e3 * nlp.min_clearance_m:.1f} and {1e3 * sqp.min_clearance_m:.1f} mm clearance, and bend less: largest bend
{nlp.max_bend_deg:.0f}° and {sqp.max_bend_deg:.0f}° against {geo.max_bend_deg:.0f}°.
On `blade_row`: {verdicts("blade_row")}; the shortest certified path is
{"none" if bb is None else f"`{bb.method}`, {1e3 * bb.path_length_m:.0f} mm with {1e3 * bb.min_clearance_m:.1f} mm clearance"}.
Every success above is the certifier's, on the real link geometry.
\"\"\")
""",
    ),
]
