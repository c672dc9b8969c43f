# ruff: noqa: E501  (cell sources are notebook code and prose, kept readable as written)
"""Cells of ``notebooks/06_receding.ipynb``: re-planning while the base advances (issue 17)."""

CELLS = [
    (
        "md",
        r"""
# Re-planning as the scene is discovered: receding-horizon 3DSE optimisation

**Question.** The paper plans once, offline, for a scene known in advance, and names that as
its main limitation (section V). What happens when the scene is only discovered on the way
— and can the arm re-plan the part of the path it has not laid down yet, fast enough for a
control loop, without ever commanding a collision?

**Set-up.** `problems/moved_post.toml` is the paper's Fig. 11 scene, but post `post_b0`
stands 30 mm off its nominal position ($y$ = 85 mm instead of 115 mm), and the sensor
finds out when the base has travelled $d_B$ = 0.40 m. Three plans:

* **one-shot**: `sqp` planned once on the nominal scene, then certified against the scene as
  it really is from $d_B$ = 0.40 m on;
* **receding**: `hrm_opt.methods.traverse.receding.Replanner`, stepped every control period
  (base travel 10 mm): each step re-optimises the nodes ahead of the laid-down part (the
  *window*, up to 8 nodes) with the same path problem and SQP solver, warm-started from the
  previous plan, against the scene known at that travel; laid-down nodes never move
  (follow-the-leader);
* **full knowledge**: `nlp` with the moved post known from the start (the best one could do).

Every plan goes through the independent certifier against the scene valid at each stretch of
the motion. The window's time cap is lifted here (`step_time_limit` = 600 s) so that the
plan does not depend on this machine's speed; the time per step is measured in the cells
tagged `timings`. Lengths in mm, times in ms.
""",
    ),
    (
        "code",
        """
import dataclasses

from hrm_opt import load_problem, solve
from hrm_opt.apps.plots import draw_obstacles, top_view
from hrm_opt.apps.style import COLORS, method_color
from hrm_opt.certify.certifier import Certifier, scene_after
from hrm_opt.methods.traverse.receding import Replanner

problem = load_problem("problems/moved_post.toml")
(event,) = problem.events
print(f"event: {event.action} {event.name} at d_B = {1e3 * event.at_travel:.0f} mm "
      f"(to {np.round(1e3 * event.obstacle.position, 1).tolist()} mm)")

one_shot = solve(problem, "sqp")
full = solve(problem.known_from_start(), "nlp")
receding = solve(problem, "receding", options={"step_time_limit": 600.0})
print(f"{'plan':<16}{'status':<12}{'clearance':>12}{'length':>12}")
for name, r in (("one-shot sqp", one_shot), ("receding", receding), ("full knowledge", full)):
    print(f"{name:<16}{r.status.value:<12}{1e3 * r.min_clearance_m:>9.2f} mm{1e3 * r.path_length_m:>9.1f} mm")
print()
print("one-shot:", one_shot.message.split("certifier: ")[-1])
""",
    ),
    (
        "md",
        r"""
**The loop.** The same receding run step by step: at each step the window's nodes, whether it
was re-optimised, and the commands for the next period, each checked against the scene valid
then by a certifier of its own.
""",
    ),
    (
        "code",
        """
rp = Replanner(problem, {"step_time_limit": 600.0})
windows = rp.run()  # step(d_B) period by period, each at the travel the last one's commands reach

unsafe = 0
for w in windows:
    truth = Certifier(problem, obstacles=scene_after(problem, w.travel))
    unsafe += not truth.check(w.commands, at=w.travels).passed
moved = next(w for w in windows if w.scene_changed)
laid_kept = all(np.array_equal(w.path.nodes[: w.committed + 1], rp.path.nodes[: w.committed + 1]) for w in windows)
print(f"{len(windows)} steps, last: {windows[-1].status}; windows re-optimised: {sum(w.replanned for w in windows)}")
print(f"commands failing the certifier against the scene valid then: {unsafe}")
print(f"laid-down nodes unchanged to the end: {laid_kept}")
print(f"at d_B = {1e3 * moved.travel:.0f} mm the scene changed: window T_{moved.free_nodes[0]}..T_{moved.free_nodes[-1]} "
      f"re-optimised in {moved.iterations} SQP iterations ({moved.message.split(': ', 1)[-1]})")
print(f"receding path equal to the method's: {np.allclose(rp.path.nodes, receding.nodes, atol=1e-12)}")
""",
    ),
    (
        "md",
        r"""
**The window advancing.** Four steps seen from above, with the obstacles the arm knows at that
step (the true post drawn in red from the event on): laid-down nodes black, the window's nodes
in the receding colour, the rest of the plan dotted, the arm at that travel in orange.
""",
    ),
    (
        "code",
        """
picks = [windows[0], windows[windows.index(moved) - 1], moved, windows[windows.index(moved) + 25]]
fig, axs = plt.subplots(2, 2, figsize=(12, 6.4), layout="constrained", sharex=True, sharey=True)
axs = axs.ravel()
rc = method_color("receding")
for ax, w in zip(axs, picks):
    known = dataclasses.replace(problem, scene=problem.scene_at(w.travel))
    draw_obstacles(ax, known)
    if w.travel >= event.at_travel:
        c = event.obstacle.position
        ax.add_patch(plt.Circle((1e3 * c[0], 1e3 * c[1]), 1e3 * event.obstacle.radius, color=COLORS["failure"], alpha=0.5))
    N = 1e3 * w.path.nodes
    j0 = w.committed
    ax.plot(N[: j0 + 1, 0], N[: j0 + 1, 1], "k.-", lw=2, label="laid down")
    if w.free_nodes:
        f = list(w.free_nodes)
        ax.plot(N[[j0] + f, 0], N[[j0] + f, 1], "o-", color=rc, mfc="none", label="window")
    ax.plot(N[j0:, 0], N[j0:, 1], ":", color=rc, lw=1)
    P = 1e3 * problem.robot.nodes(w.commands[0])
    ax.plot(P[:, 0], P[:, 1], "-", color=COLORS["arm"], lw=3, alpha=0.8, label="arm")
    ax.set_xlim(900, 2200); ax.set_ylim(-250, 300)
    ax.set_title(f"d_B = {1e3 * w.travel:.0f} mm ({'re-optimised' if w.replanned else 'kept'})")
axs[0].legend(fontsize=7, loc="lower left")
plt.show()
""",
    ),
    (
        "md",
        r"""
**One-shot against receding.** Both motions against the true scene (the moved post): the
one-shot path runs into `post_b0`, the receding one bends around it after $d_B$ = 0.40 m; the
full-knowledge `nlp` path for comparison.
""",
    ),
    (
        "code",
        """
truth = problem.known_from_start()
fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
top_view(ax, truth, [one_shot, receding, full], band=True)
ax.set_title("against the true scene: one-shot sqp (collides), receding, nlp with full knowledge")
plt.show()
""",
    ),
    (
        "md",
        r"""
**Time per step.** The re-optimisation of every window over the traverse (warm-started; the
scene change at 0.40 m marked) and the whole step (re-optimisation, commands and their
certification), against one full `nlp` solve. Run times of this machine: not compared when
the notebook is checked.
""",
    ),
    (
        "code",
        """
import time

nlp_solve = [solve(problem.known_from_start(), "nlp").timings["solve_s"] for _ in range(3)]
wt = Replanner(problem).run()  # the default 50 ms cap per window
solve_ms = np.array([1e3 * w.solve_time_s for w in wt if w.replanned])
step_ms = np.array([1e3 * w.step_time_s for w in wt])
print(f"re-optimisation per window: median {np.median(solve_ms):.1f} ms, p99 {np.percentile(solve_ms, 99):.1f} ms, "
      f"max {solve_ms.max():.1f} ms over {len(solve_ms)} windows (targets 20 / 50 ms)")
print(f"whole step: median {np.median(step_ms):.1f} ms, max {step_ms.max():.1f} ms; holds {sum(w.status == 'hold' for w in wt)}; "
      f"end: {wt[-1].status}")
print(f"re-optimisation over the traverse {solve_ms.sum():.0f} ms = {solve_ms.sum() / (1e3 * np.median(nlp_solve)):.2f} x one nlp "
      f"solve ({1e3 * np.median(nlp_solve):.0f} ms; target 3 x)")
fig, ax = plt.subplots(figsize=(8, 3), layout="constrained")
dd = [1e3 * w.travel for w in wt if w.replanned]
ax.plot(dd, solve_ms, ".", color=method_color("receding"), label="window re-optimisation")
ax.plot([1e3 * w.travel for w in wt], step_ms, "-", color="0.5", lw=0.8, label="whole step")
ax.axvline(1e3 * event.at_travel, color=COLORS["failure"], ls="--", lw=1, label="post_b0 found")
ax.axhline(20, color="k", ls=":", lw=0.8, label="20 ms")
ax.set_yscale("log"); ax.set_xlabel("base travel d_B [mm]"); ax.set_ylabel("time [ms]")
ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
ax.legend(fontsize=7)
plt.show()
""",
        ["timings"],
    ),
    (
        "code",
        """
from IPython.display import Markdown

bent = moved.iterations
Markdown(f\"\"\"
**Conclusion.** Planned once on the nominal scene, the `sqp` path runs into the moved post:
the certifier finds {1e3 * -one_shot.min_clearance_m:.1f} mm of penetration against the true
scene. The receding replanner finds the post at $d_B$ = {1e3 * event.at_travel:.0f} mm, when
{moved.committed + 1} nodes are laid down, re-optimises the window
T_{moved.free_nodes[0]}..T_{moved.free_nodes[-1]} in {bent} SQP iterations and passes with
{1e3 * receding.min_clearance_m:.2f} mm clearance, certified against the true scene — close to
the {1e3 * full.min_clearance_m:.2f} mm of `nlp` with the post known from the start. Over
{len(windows)} steps none of its commands failed the certifier against the scene valid then,
and no laid-down node moved. It needs no second formulation: the windows are the `sqp` path
problem with the laid-down and far nodes fixed through the variable bounds.
\"\"\")
""",
    ),
]
