# ruff: noqa: E501  (cell sources are notebook code and prose, kept readable as written)
"""Cells of ``notebooks/02_sine_tracking.ipynb``: tracking the sinusoid of eq. (17) (Fig. 10)."""

CELLS = [
    (
        "md",
        r"""
# Does the whole arm stay on the curve? Tracking the sinusoid of eq. (17) (Fig. 10)

**Question.** The tip of the arm is steered along a node path $T_0, T_1, \dots$ placed on a
reference curve, and every other link follows the leader by sliding along that polyline as
the mobile base advances by $d_B$. Does this keep the *whole* arm on the curve, or only the
tip? And how much free space does it take: the paper claims that the union of the corners'
3D dynamic safety envelopes (3DSE) needs less room than the usual virtual guiding pipeline,
a tube of radius $\max_i L_H(\alpha_i) + d_w$ around the path.

**Set-up.** The problem `problems/paper_sine.toml` is the paper's eq. (17):
$y = A_c \sin(\omega_c x + \phi_c)$ with $A_c$ = 83.3 mm, $\omega_c = \pi/600$ mm⁻¹
(wavelength 1.2 m), $\phi_c = 0$, starting at the tip of the straight arm and running
0.95 m along the base heading $+x$; no obstacles. The arm is `hrm18` (mobile base, 8
universal joints, link length $L_D$ = 128.5 mm, link radius $d_w$ = 50 mm). The method is
`geometric` (nodes exactly $L_D$ apart on the curve, Algorithm 1, sliding-window
follow-the-leader tracking), and the result goes through the independent certifier. Measured:
the joint angles over the base travel $d_B$, the deviation of the links from the reference
curve over $d_B$, and the in-plane area and the volume of the pipeline, of the union of the
3DSEs and of what the links really sweep. Lengths in mm, angles in degrees, areas in mm²,
volumes in litres (dm³).
""",
    ),
    (
        "code",
        """
from hrm_opt import load_problem, solve
from hrm_opt.geometry.envelope import deviation_hausdorff
from hrm_opt.geometry.tracking import NodePath, deflection_angles

problem = load_problem("problems/paper_sine.toml")
robot = problem.robot
L_D, d_w = robot.link_length, robot.link_radius
result = solve(problem, "geometric")
path = NodePath(result.nodes, L_D, result.goal_fraction)
heading = np.asarray(problem.heading)
back = path.nodes[0] - L_D * heading  # the straight arm's last joint before the tip T_0
alpha = deflection_angles(np.vstack([back, path.nodes]))  # at T_0 .. T_{k-1}
cert = result.certificate
print(f"arm: {robot.n_joints} links, L_D = {1e3 * L_D:.1f} mm, d_w = {1e3 * d_w:.1f} mm, "
      f"arm length {1e3 * robot.arm_length:.1f} mm")
print(f"result: {result.status.value} ({result.message})")
print(f"tip path {1e3 * result.path_length_m:.1f} mm, {path.k} links, the tip stops at "
      f"{result.goal_fraction:.3f} of the last; base travel {1e3 * result.d[-1]:.1f} mm in "
      f"{len(result.d)} configurations")
print(f"certificate: passed {cert['passed']}, tip error {1e3 * cert['tip_error_m']:.4f} mm, "
      f"largest bend {cert['max_bend_deg']:.2f} deg (limit {cert['bend_limit_deg']:.1f} deg), "
      f"deviation from the node polyline {1e3 * cert['deviation_m']:.2f} mm")
print()
print("corner   x [mm]    y [mm]   deflection [deg]   L_H [mm]")
for i, (T, a) in enumerate(zip(path.nodes, alpha)):
    print(f"T{i:<5} {1e3 * T[0]:8.1f}  {1e3 * T[1]:8.1f}   {np.degrees(a):16.2f}   "
          f"{1e3 * deviation_hausdorff(a, L_D):8.2f}")
""",
    ),
    (
        "code",
        """
t = result.timings
print(f"solve (geometric): reference {1e3 * t['reference_s']:.1f} ms, nodes and tracking "
      f"{1e3 * (t['build_s'] + t['solve_s']):.1f} ms, certification {1e3 * t['certify_s']:.1f} ms, "
      f"total {1e3 * t['total_s']:.1f} ms")
""",
        ["timings"],
    ),
    (
        "md",
        r"""
The largest deflection is not inside the sinusoid but at $T_0$, where the straight arm meets
the curve: with $\phi_c = 0$ the sine leaves the tip at a slope of $A_c \omega_c$ = 0.436
(23.6°), so the first corner is a 22° kink with $L_H$ ≈ 12.4 mm, while the corners inside the
curve deflect 1 to 15°. The pipeline radius is set by that worst corner.

**Free room: pipeline against the 3DSEs (Fig. 10(a)).** Below, on a 2 mm grid in the plane of
the curve, three regions are measured within the pipeline, from the straight arm's last joint
before $T_0$ on (behind it the arm only slides along a straight line):
the pipeline (distance to the polyline at most $R = \max_i L_H + d_w$), the union of the
corners' 3DSE sections, and the area the links really sweep (within $d_w$ of a link axis in
one of the tracked configurations). Their volumes follow from the same grid: the pipeline is
round (half-height $\sqrt{R^2 - \rho^2}$ at in-plane distance $\rho$), the 3DSE is a prism of
half-height $d_w$ in its corner plane, the link is round ($\sqrt{d_w^2 - \rho^2}$). The
toolbox's own count, `free_volume_report` (a 5 mm grid in 3D over the same tube, including the
tube's round end caps), is printed alongside.
""",
    ),
    (
        "code",
        """
from hrm_opt.geometry.envelope import SafetyEnvelope
from hrm_opt.methods.traverse.pipeline import free_volume_report


def segment_distance(points, a, b):
    \"\"\"Distance [m] of points (m, 3) to the nearest of the segments a[i]-b[i].\"\"\"
    e = b - a
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
    t = np.clip(np.einsum("mij,ij->mi", points[:, None] - a, e) / ee, 0, 1)
    return np.linalg.norm(points[:, None] - (a + t[..., None] * e), axis=2).min(axis=1)


report = free_volume_report(problem, path, inflation=d_w, spacing=0.005)
R = report["pipeline_radius_m"]
poly = np.vstack([back, path.nodes[:-1], path.end])  # the polyline the arm follows
h = 0.002  # grid spacing [m]
xs = np.arange(back[0], poly[:, 0].max() + R + h, h)
ys = np.arange(poly[:, 1].min() - R - h, poly[:, 1].max() + R + h, h)
X, Y = np.meshgrid(xs, ys)
grid = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
rho_p = segment_distance(grid, poly[:-1], poly[1:])
tube = rho_p <= R
nodes = np.vstack([back, path.nodes])
envelopes = [SafetyEnvelope.from_nodes(nodes[i - 1], nodes[i], nodes[i + 1], L_D, d_w)
             for i in range(1, len(nodes) - 1)]
in_3dse = np.zeros(len(grid), dtype=bool)
for env in envelopes:
    in_3dse[tube] |= env.contains(grid[tube])
rho_s = np.full(len(grid), np.inf)  # distance to the swept link axes (every 2nd configuration)
for q in result.q[::2]:
    P = robot.nodes(q)
    rho_s[tube] = np.minimum(rho_s[tube], segment_distance(grid[tube], P[:-1], P[1:]))
swept = tube & (rho_s <= d_w)
half_tube = np.sqrt(np.clip(R**2 - rho_p**2, 0, None))
cell = h * h
area = {"pipeline": tube.sum() * cell, "3DSE union": (tube & in_3dse).sum() * cell,
        "links swept": swept.sum() * cell}
volume = {"pipeline": (2 * half_tube * tube).sum() * cell,
          "3DSE union": (2 * np.minimum(d_w, half_tube) * (tube & in_3dse)).sum() * cell,
          "links swept": (2 * np.minimum(np.sqrt(np.clip(d_w**2 - rho_s**2, 0, None)), half_tube) * swept).sum() * cell}
print(f"pipeline radius R = max L_H + d_w = {1e3 * R:.2f} mm")
print("region          in-plane area [mm^2]   area / 3DSE   volume [L]   volume / 3DSE")
for k in area:
    print(f"{k:<14}  {1e6 * area[k]:20.0f}   {area[k] / area['3DSE union']:11.3f}   "
          f"{1e3 * volume[k]:10.3f}   {volume[k] / volume['3DSE union']:13.3f}")
print(f"swept grid points outside the 3DSE union: {(swept & ~in_3dse).sum()} of {swept.sum()}")
before_end = grid[:, 0] <= path.end[0]  # up to where the tip stops
area_end = {"3DSE union": (tube & in_3dse & before_end).sum() * cell, "links swept": (swept & before_end).sum() * cell}
print(f"up to the tip's stop (x <= {1e3 * path.end[0]:.0f} mm): 3DSE union {1e6 * area_end['3DSE union']:.0f} mm^2, "
      f"links swept {1e6 * area_end['links swept']:.0f} mm^2")
print(f"free_volume_report (5 mm grid, 3D): pipeline {1e3 * report['pipeline_m3']:.3f} L, "
      f"3DSE union {1e3 * report['envelopes_m3']:.3f} L, ratio {report['pipeline_over_envelopes']:.3f}")
""",
    ),
    (
        "md",
        r"""
**Fig. 10(a), (b).** Top: the node path $T_i$ on the reference curve, the band the links sweep
(tinted, drawn by `top_view`), and the outlines of the pipeline and of the union of the 3DSEs
from the grid above. Bottom: the arm at six instants of the tracking, from the straight start
to the goal (darker is later).
""",
    ),
    (
        "code",
        """
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from hrm_opt.apps.plots import top_view
from hrm_opt.apps.style import COLORS, LINE_STYLES, method_color

fig, axs = plt.subplots(2, 1, figsize=(13, 5.4), layout="constrained", height_ratios=[3.3, 1.4])
ax = axs[0]
top_view(ax, problem, [result], legend=False)
ax.contour(1e3 * X, 1e3 * Y, tube.reshape(X.shape).astype(float), levels=[0.5],
           colors=COLORS["pipeline"], linewidths=1.2, linestyles="--")
ax.contour(1e3 * X, 1e3 * Y, (tube & in_3dse).reshape(X.shape).astype(float), levels=[0.5],
           colors=COLORS["envelope"], linewidths=1.2)
for i, T in enumerate(path.nodes):
    ax.annotate(f"T{i}", 1e3 * T[:2], textcoords="offset points", xytext=(0, 7), fontsize=7, ha="center")
handles, labels = ax.get_legend_handles_labels()
handles += [Patch(color=method_color("geometric"), alpha=0.22, label=f"swept by the links (radius {1e3 * d_w:.0f} mm)"),
            Line2D([], [], color=COLORS["pipeline"], ls="--", label=f"pipeline, R = {1e3 * R:.1f} mm"),
            Line2D([], [], color=COLORS["envelope"], label="union of the 3DSEs")]
ax.legend(handles=handles, fontsize=7, loc="upper right", ncols=2)
ax.set_xlim(1e3 * back[0] - 20, 1e3 * (poly[:, 0].max() + R) + 20)
ax.set_ylim(1e3 * (poly[:, 1].min() - R) - 15, 1e3 * (poly[:, 1].max() + R) + 15)
ax.set_title(f"(a) pipeline ({1e6 * area['pipeline']:.0f} mm²) against the 3DSE union "
             f"({1e6 * area['3DSE union']:.0f} mm²) in the plane of the curve")
ax = axs[1]
ref = np.asarray(result.reference)
ax.plot([0, 1e3 * ref[0, 0]], [0, 0], ":", color=COLORS["reference"], lw=1.0)
ax.plot(1e3 * ref[:, 0], 1e3 * ref[:, 1], ":", color=COLORS["reference"], lw=1.2, label="reference curve")
picks = np.linspace(0, len(result.q) - 1, 6).round().astype(int)
for n, k in enumerate(picks):
    P = 1e3 * robot.nodes(result.q[k])
    ax.plot(P[:, 0], P[:, 1], marker="o", ls=LINE_STYLES[n % len(LINE_STYLES)], color=COLORS["arm"],
            alpha=0.35 + 0.65 * n / 5, lw=1.4, ms=3, label=f"d_B = {1e3 * result.d[k]:.0f} mm")
ax.set_aspect("equal")
ax.set_xlabel("x [mm]"); ax.set_ylabel("y [mm]")
ax.legend(fontsize=7, loc="lower left", ncols=4)
ax.set_ylim(-150, 130)
ax.set_title("(b) the arm during the tracking (joints as dots, the base at the left end)")
plt.show()
""",
    ),
    (
        "md",
        r"""
**Fig. 10(c), (d).** The joint angles over the base travel, and how far the links are from the
reference curve (the straight line of the base's travel, then the sinusoid). The arm is in the
plane of the curve, so each universal joint bends about its vertical axis only; (c) plots
that signed angle. In (d) the deviation is the largest distance of any point of the links
from the curve (65 points per link), for the whole arm and for the links already past the
junction $T_0$ (both joint ends beyond it), with the arm's mean distance for comparison.
""",
    ),
    (
        "code",
        """
from hrm_opt.apps.style import method_color

names = robot.joint_names
z_idx = [k for k, n in enumerate(names) if n.endswith("_z")]
y_idx = [k for k, n in enumerate(names) if n.endswith("_y")]
theta = np.degrees(result.q[:, z_idx])
track = np.vstack([[0.0, 0.0, 0.0], ref])  # the straight line of the base, then the curve
s = np.linspace(0, 1, 65)[:, None]
dev_all, dev_past, dev_mean = [], [], []
for q in result.q:
    P = robot.nodes(q)
    pts = P[:-1, None] * (1 - s) + P[1:, None] * s  # (links, 16, 3)
    dist = segment_distance(pts.reshape(-1, 3), track[:-1], track[1:]).reshape(len(P) - 1, -1)
    past = P[:-1, 0] >= path.nodes[0, 0] - 1e-9
    dev_all.append(dist.max())
    dev_mean.append(dist.mean())
    dev_past.append(dist[past].max() if past.any() else np.nan)
dB = 1e3 * result.d
dev_all, dev_past, dev_mean = 1e3 * np.array(dev_all), 1e3 * np.array(dev_past), 1e3 * np.array(dev_mean)
print(f"out-of-plane joint angles: largest |theta_y| = {np.abs(result.q[:, y_idx]).max():.2e} rad")
print("joint   largest |theta| [deg]   at d_B [mm]")
for j in range(theta.shape[1]):
    k = np.abs(theta[:, j]).argmax()
    print(f"{j + 1:>5}   {abs(theta[k, j]):21.2f}   {dB[k]:11.1f}")
k = dev_all.argmax()
print(f"deviation of the whole arm: max {dev_all.max():.2f} mm (at d_B = {dB[k]:.1f} mm), "
      f"median over d_B {np.median(dev_all):.2f} mm; mean over the arm's points at most {dev_mean.max():.2f} mm")
print(f"deviation of the links past T_0: max {np.nanmax(dev_past):.2f} mm, "
      f"median over d_B {np.nanmedian(dev_past):.2f} mm")
print(f"L_H of the kink at T_0: {1e3 * deviation_hausdorff(alpha[0], L_D):.2f} mm; "
      f"largest L_H inside the curve: {1e3 * max(deviation_hausdorff(a, L_D) for a in alpha[1:]):.2f} mm")

fig, axs = plt.subplots(1, 2, figsize=(13, 3.6), layout="constrained")
cmap = plt.get_cmap("viridis")
for j in range(theta.shape[1]):
    axs[0].plot(dB, theta[:, j], color=cmap(0.85 * j / 7), ls=LINE_STYLES[j % len(LINE_STYLES)], lw=1.3,
                label=f"joint {j + 1}")
axs[0].set_xlabel("base travel d_B [mm]"); axs[0].set_ylabel("joint angle theta_z [deg]")
axs[0].set_title("(c) joint angles over the base travel"); axs[0].legend(fontsize=7, ncols=4, loc="upper left")
axs[0].set_ylim(-18, 36)
axs[1].plot(dB, dev_all, color=COLORS["arm"], ls=LINE_STYLES[0], lw=1.6, label="whole arm, max")
axs[1].plot(dB, dev_past, color=method_color("geometric"), ls=LINE_STYLES[1], lw=1.4,
            label="links past T0, max")
axs[1].plot(dB, dev_mean, color=COLORS["reference"], ls=LINE_STYLES[2], lw=1.4, label="whole arm, mean")
axs[1].axhline(1e3 * deviation_hausdorff(alpha[0], L_D), color=COLORS["margin"], lw=0.8, ls="--",
               label="L_H of the kink at T0")
axs[1].set_xlabel("base travel d_B [mm]"); axs[1].set_ylabel("deviation from the curve [mm]")
axs[1].set_title("(d) deviation of the links from the reference"); axs[1].legend(fontsize=7)
plt.show()
""",
    ),
    (
        "code",
        """
from IPython.display import Markdown

r_area = area["pipeline"] / area["3DSE union"]
r_vol = volume["pipeline"] / volume["3DSE union"]
LH0 = 1e3 * deviation_hausdorff(alpha[0], L_D)
LH_in = 1e3 * max(deviation_hausdorff(a, L_D) for a in alpha[1:])
Markdown(rf\"\"\"
**Conclusion.** Following the node path keeps the whole arm near the curve, but not on it:
every link cuts the corners it slides through, by up to that corner's $L_H$. The certificate
passes (tip error {1e3 * cert['tip_error_m']:.4f} mm at the goal, bends at most
{cert['max_bend_deg']:.1f}° against the 60° limit, no joint leaves the plane). The largest
distance of the arm from the reference is {dev_all.max():.1f} mm, and unlike the paper's
account of Fig. 10(d) (a deviation only while the arm leaves its straight start) it does not
die out: it returns to {np.percentile(dev_all, 90):.1f} mm (90th percentile over $d_B$) every
time a joint crosses $T_0$, the {np.degrees(alpha[0]):.0f}° kink where the straight track meets
the sine ($\\phi_c = 0$ starts the sine at a slope of 23.6°; $L_H$ = {LH0:.1f} mm), because some
link is sliding through that kink for the whole run. The links already past $T_0$ stay within
{np.nanmax(dev_past):.1f} mm of the curve (median {np.nanmedian(dev_past):.1f} mm): the sharpest
interior corner's $L_H$ ({LH_in:.1f} mm), give or take the chords' offset from the sine. The joint angles behave as in Fig. 10(c): one
profile, shifted by one link length of base travel per joint, each joint taking the bends of the
nodes it passes (at most {np.abs(theta).max():.1f}°, at the kink).

On free room, the pipeline of radius {1e3 * R:.1f} mm covers {1e6 * area['pipeline']:.0f} mm² of
the curve's plane, the union of the 3DSEs {1e6 * area['3DSE union']:.0f} mm²: the 3DSE frees
{100 * (1 - 1 / r_area):.0f} % of the pipeline's area, and {100 * (1 - 1 / r_vol):.0f} % of its
volume ({1e3 * volume['3DSE union']:.2f} L against {1e3 * volume['pipeline']:.2f} L; the toolbox's
3D count, `free_volume_report`, gives the ratio {report['pipeline_over_envelopes']:.3f}). The
saving is real but modest on this gentle curve, and in volume most of it is not the corners: the
3DSE is a prism of square section $2 d_w \\times 2 d_w$ and the pipeline a round tube, so on a
straight stretch their ratio is already $\\pi R^2 / 4 d_w^2$ = {np.pi * R**2 / (4 * d_w**2):.3f}.
The prism is {100 * (volume['3DSE union'] / volume['links swept'] - 1):.0f} % larger than what the
round links really sweep ({1e3 * volume['links swept']:.2f} L). In the plane, the 3DSE union
contains the whole sweep ({(swept & ~in_3dse).sum()} swept grid points outside it) and is
{100 * (area['3DSE union'] / area['links swept'] - 1):.1f} % larger; up to where the tip stops
the two agree to {100 * abs(area_end['3DSE union'] / area_end['links swept'] - 1):.2f} %, so the
excess is the last corner's envelope, which covers the whole last segment to $T_8$ though the
tip stops at {result.goal_fraction:.2f} of it. The closed form is tight where it applies.
\"\"\")
""",
    ),
]
