"""Algorithm 1 today against an earlier commit's, in one run: same results, and the time.

Usage: ``python scripts/geometric_side_by_side.py [--old REV] [--repeats N]``

The earlier ``hrm_opt/methods/traverse/geometric.py`` and the discretisation it used
(``hrm_opt/geometry/tracking.py``) are read from git at ``REV`` (default ``e552c6d``, the
last commit before the vectorised search) and run beside today's on every shipped
traverse and on the generated families of issue 18: the status, message and nodes must be
equal. Then both solve paper_cylinders and blade_row alternately ``N`` times (solve time,
reference and build excluded) and the medians, spread and ratio are printed.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAMILIES = (
    "cylinders?n=25&gap=1.1..1.6&seed=0",
    "plates?n=25&gap=1.1..1.6&seed=100",
    "events?n=10&gap=1.3..1.6&seed=0",
    "cylinders?n=20&gap=1.0..1.8&seed=5",
    "plates?n=20&gap=1.0..1.8&seed=7",
)


def _module(name: str, source: str):
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    exec(compile(source, name, "exec"), mod.__dict__)  # noqa: S102 - our own git history
    return mod


def old_geometric(rev: str):
    def show(path: str) -> str:
        cmd = ["git", "show", f"{rev}:{path}"]
        return subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout

    tracking = _module("old_tracking", show("hrm_opt/geometry/tracking.py"))
    src = show("hrm_opt/methods/traverse/geometric.py")
    src = src.replace(
        'register_method(\n    "geometric"', 'None and register_method(\n    "geometric"'
    )
    mod = _module("old_geometric", src)
    mod.discretize = tracking.discretize
    return mod


def same(a, b) -> bool:
    if a.status != b.status or a.message != b.message:
        return False
    if (a.path is None) != (b.path is None):
        return False
    if a.path is not None and not (
        np.array_equal(a.path.nodes, b.path.nodes) and a.path.goal_fraction == b.path.goal_fraction
    ):
        return False
    return a.stats.get("failed_nodes") == b.stats.get("failed_nodes")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="e552c6d")
    ap.add_argument("--repeats", type=int, default=11)
    args = ap.parse_args()
    from hrm_opt import family_problems, load_problem
    from hrm_opt.methods.traverse import geometric as new

    old = old_geometric(args.old)
    problems = [load_problem(f) for f in sorted((ROOT / "problems").glob("*.toml"))]
    problems = [p for p in problems if p.task.kind == "traverse"]
    for fam in FAMILIES:
        problems += family_problems(fam)
    equal = 0
    for p in problems:
        a, b = old.solve_geometric(p, None, 0), new.solve_geometric(p, None, 0)
        if same(a, b):
            equal += 1
        else:
            print(f"DIFFERENT {p.name}: {a.status} {a.message[:70]} | {b.status} {b.message[:70]}")
    print(f"identical results on {equal} of {len(problems)} problems")
    for name in ("paper_cylinders", "blade_row"):
        p = load_problem(name)
        ta, tb = [], []
        for _ in range(args.repeats):
            ta.append(old.solve_geometric(p, None, 0).solve_time_s)
            tb.append(new.solve_geometric(p, None, 0).solve_time_s)
        ta, tb = 1e3 * np.array(ta), 1e3 * np.array(tb)

        def q(t):
            lo, hi = np.percentile(t, 25), np.percentile(t, 75)
            return f"{np.median(t):.1f} ms (IQR {lo:.1f}-{hi:.1f})"

        print(f"{name}: {args.old} {q(ta)}, now {q(tb)}, ratio {np.median(tb) / np.median(ta):.2f}")
    return 0 if equal == len(problems) else 1


if __name__ == "__main__":
    raise SystemExit(main())
