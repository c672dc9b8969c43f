# ruff: noqa: E501  (cell sources are notebook code and prose, kept readable as written)
"""Cells of ``notebooks/01_envelope.ipynb``: the 3DSE of one corner (the paper's Fig. 9)."""

CELLS = [
    (
        "md",
        r"""
# How much room does a link need to slide through a corner? (the 3DSE, Fig. 9)

**Question.** A hyper-redundant arm follows its tip along a node path $T_0, T_1, \dots$ whose
nodes are one link length $L_D$ apart. Between two nodes a link does not stay on the path: as
the arm advances, a link's rear end is still on the incoming segment while its front end is
already on the outgoing one, so the link cuts the corner. How far from the polyline does it
go, and how does that grow with the corner's deflection $\alpha$ and the link length?

**Set-up.** The region the link sweeps, grown by the link radius $d_w$, is the paper's 3D
dynamic safety envelope (3DSE). `hrm_opt.geometry.envelope` gives it in closed form: the
centreline envelope $E$ (the curve the sliding link axis touches), the 3DSE section, and the
deviation $L_H$, the Hausdorff distance of the swept centrelines from the polyline. Below,
the closed form is checked against a brute-force sweep of the link, then drawn as in Fig. 9
of the paper. Lengths are in millimetres, angles in degrees.
""",
    ),
    (
        "code",
        """
from hrm_opt.apps.plots import plot_envelope
from hrm_opt.geometry.envelope import deviation_hausdorff, link_ends
from hrm_opt.geometry.pipeline import summarize

L_D, d_w = 0.100, 0.010  # link length and radius [m]


def brute_force_deviation(alpha, L, n_slide=2001, n_along=201):
    \"\"\"Largest distance [m] of any point of the sliding link's axis from the corner's two
    segments, by sampling (the corner at the origin, incoming along -x).\"\"\"
    rear, front = link_ends(alpha, L, np.linspace(-1, 1, n_slide))
    s = np.linspace(0, 1, n_along)[None, :, None]
    pts = (rear[:, None] + s * (front - rear)[:, None]).reshape(-1, 2)
    d_in = np.where(pts[:, 0] <= 0, np.abs(pts[:, 1]), np.hypot(*pts.T))
    u = np.array([np.cos(alpha), np.sin(alpha)])
    t = np.clip(pts @ u, 0, None)
    d_out = np.linalg.norm(pts - t[:, None] * u, axis=1)
    return np.minimum(d_in, d_out).max()


print("alpha [deg]   L_H closed form [mm]   brute force [mm]   difference [um]")
worst = 0.0
for a_deg in (15, 30, 45, 60, 75, 90):
    a = np.radians(a_deg)
    exact, brute = deviation_hausdorff(a, L_D), brute_force_deviation(a, L_D)
    worst = max(worst, abs(exact - brute))
    print(f"{a_deg:>11}   {1e3 * exact:>20.3f}   {1e3 * brute:>16.3f}   {1e6 * (exact - brute):>15.2f}")
print(f"largest difference: {1e6 * worst:.2f} um (the sampling's own error)")
""",
    ),
    (
        "md",
        r"""
The closed form and the sweep agree to within the sweep's sampling error, and the brute force
never exceeds the closed form: $L_H$ is the true worst case, not an estimate.

**Fig. 9.** (a) the 3DSE of a 100 mm link for deflections of 0 to 90°, (b) $L_H$ against
$\alpha$, (c) the 3DSE at $\alpha = 60°$ for link lengths 80 to 140 mm, (d) $L_H$ against
$L_D$. In (a) and (c) the grey lines are positions of the sliding link and the dotted curve is
the centreline envelope $E$.
""",
    ),
    (
        "code",
        """
alphas = np.radians(np.linspace(0, 90, 46))
lengths = np.array([0.08, 0.10, 0.12, 0.14])
fig, axs = plt.subplots(1, 4, figsize=(14, 3.3), layout="constrained")
for k, a_deg in enumerate((30, 60, 90)):
    plot_envelope(np.radians(a_deg), L_D, d_w, ax=axs[0], scale=1e3, color=f"C{k}",
                  label=f"alpha = {a_deg} deg", n_positions=5 if a_deg == 90 else 0)
axs[0].set_title("(a) 3DSE, L_D = 100 mm"); axs[0].legend(fontsize=7)
axs[0].set_xlabel("x along the incoming link [mm]"); axs[0].set_ylabel("y [mm]")
axs[1].plot(np.degrees(alphas), [1e3 * deviation_hausdorff(a, L_D) for a in alphas])
axs[1].set_title("(b) L_H against alpha"); axs[1].set_xlabel("deflection alpha [deg]"); axs[1].set_ylabel("L_H [mm]")
for k, L in enumerate(lengths):
    plot_envelope(np.radians(60), L, d_w, ax=axs[2], scale=1e3, color=f"C{k}",
                  label=f"L_D = {1e3 * L:.0f} mm", n_positions=0)
axs[2].set_title("(c) 3DSE, alpha = 60 deg"); axs[2].legend(fontsize=7)
axs[2].set_xlabel("x along the incoming link [mm]"); axs[2].set_ylabel("y [mm]")
LH_L = np.array([deviation_hausdorff(np.radians(60), L) for L in lengths])
axs[3].plot(1e3 * lengths, 1e3 * LH_L, "o-")
axs[3].set_title("(d) L_H against L_D, alpha = 60 deg"); axs[3].set_xlabel("L_D [mm]"); axs[3].set_ylabel("L_H [mm]")
plt.show()
""",
    ),
    (
        "code",
        """
from IPython.display import Markdown

ratio = LH_L / lengths
s60 = summarize(np.radians(60), L_D, d_w)
Markdown(f\"\"\"
**Conclusion.** The deviation is exactly linear in the link length: $L_H / L_D$ =
{ratio.min():.5f} to {ratio.max():.5f} at 60° over 80 to 140 mm. It grows steadily with the
deflection, from 0 on a straight path to {1e3 * deviation_hausdorff(np.radians(30), L_D):.2f} mm
at 30°, {1e3 * deviation_hausdorff(np.radians(60), L_D):.2f} mm at 60° and
{1e3 * deviation_hausdorff(np.radians(90), L_D):.2f} mm at 90° for a 100 mm link. At 60° the
3DSE of a link of radius {1e3 * d_w:.0f} mm covers {1e6 * s60.area:.0f} mm², while a pipeline
of radius $L_H + d_w$ = {1e3 * s60.pipeline_radius:.2f} mm around the same two segments covers
{1e6 * s60.pipeline_area:.0f} mm²: the envelope needs
{100 * (1 - s60.area / s60.pipeline_area):.0f} % less free room than inflating the path by the
worst deviation. That difference is what lets the planners of the next notebooks use tight
passages that obstacle inflation must reject.
\"\"\")
""",
    ),
]
