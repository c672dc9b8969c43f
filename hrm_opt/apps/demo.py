"""The toolbox's main job, as ``make demo`` runs it.

Solves ``problems/paper_cylinders.toml`` with ``inflation``, ``geometric``, ``nlp`` and
``sqp`` (every result certified), time-parametrises the shortest certified path with
toppra under the joint, platform and cable limits, prints the comparison table, and
writes into ``out/``: the static HTML viewer (``paper_cylinders.html``, opens in any
browser without a server), an overview plot (``overview.png``), the timed trajectory
(``trajectory.csv``) and every JSON result.

    python -m hrm_opt.apps.demo [--out out] [--problem problems/paper_cylinders.toml]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

METHODS = ("inflation", "geometric", "nlp", "sqp")


def overview_plot(problem, results, path) -> None:
    """Top view of the obstacles and every method's path with its swept link radius, one
    panel per method (:func:`hrm_opt.apps.plots.overview_figure`), written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrm_opt.apps.plots import overview_figure, save_figure

    fig = overview_figure(problem, results)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out")
    ap.add_argument("--problem", default="paper_cylinders")
    a = ap.parse_args(argv)
    from hrm_opt.apps.outputs import check_folder
    from hrm_opt.exceptions import BadInputError

    try:  # before the solves, not after
        check_folder(a.out, "--out")
    except BadInputError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2
    from hrm_opt.apps.viewer import view_results
    from hrm_opt.methods import solve
    from hrm_opt.problem.problem import load_problem
    from hrm_opt.timing.parametrize import time_parametrize

    t_all = time.perf_counter()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    problem = load_problem(a.problem)
    results = []
    for m in METHODS:
        r = solve(problem, m)
        r.save(out / f"{problem.name}_{m}.json")
        results.append(r)
    ok = [r for r in results if r.success]
    best = min(ok, key=lambda r: r.path_length_m) if ok else None
    timed = time_parametrize(problem, best) if best is not None else None
    if timed is not None and timed.success:
        best.timing = timed.summary()
        timed.save_csv(out / "trajectory.csv", problem.robot)

    print(f"\n{problem.name}: {problem.description}")
    head = (f"{'method':<10} {'status':<11} {'clearance':>10} {'length':>10} {'max bend':>9} "
            f"{'build':>8} {'total':>9} {'motion':>8}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for r in results:
        dur = "-"
        if r is best and timed is not None and timed.success:
            dur = f"{timed.duration:.1f} s"
        clear = f"{1e3 * r.min_clearance_m:.1f} mm" if math.isfinite(r.min_clearance_m) else "-"
        length = f"{1e3 * r.path_length_m:.1f} mm" if math.isfinite(r.path_length_m) else "-"
        bend = f"{r.max_bend_deg:.1f} deg" if math.isfinite(r.max_bend_deg) else "-"
        # the whole call (reference, warm start, build, solve, certification), the build apart
        build, total = r.timings.get("build_s", 0.0), r.timings.get("total_s", r.solve_time_s)
        print(f"{r.method:<10} {r.status.value:<11} {clear:>10} {length:>10} {bend:>9} "
              f"{1e3 * build:>5.0f} ms {1e3 * total:>6.0f} ms {dur:>8}")  # fmt: skip
    for r in results:
        if not r.success:
            print(f"  {r.method}: {r.message}")
    if best is not None and timed is not None:
        print(f"\ntimed ({best.method}): {timed.message}")
        if timed.success:
            print(
                "peak utilisation: "
                + ", ".join(f"{k} {v:.2f}" for k, v in timed.utilisation.items())
            )
    view = view_results(problem, results, timed=timed if timed and timed.success else None)
    size = view.save_html(out / f"{problem.name}.html")
    overview_plot(problem, results, out / "overview.png")
    print(
        f"\nviewer    {out / (problem.name + '.html')}  ({size / 1024:.0f} KiB, no server needed)"
    )
    print(f"overview  {out / 'overview.png'}")
    if timed is not None and timed.success:
        print(f"commands  {out / 'trajectory.csv'}  (100 Hz: base pose, 16 joints, 24 cables)")
    print(f"results   {out}/{problem.name}_<method>.json")
    print(f"total     {time.perf_counter() - t_all:.1f} s")
    return 0 if best is not None else 1


if __name__ == "__main__":
    sys.exit(main())
