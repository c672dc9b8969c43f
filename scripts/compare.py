"""Compare the traverse methods on the shipped problems and on generated families.

    python scripts/compare.py [--family cylinders?n=25] [--family plates?n=25]
                              [--methods inflation,pipeline,geometric,nlp,sqp]
                              [--time-limit 10] [--out out/compare.json]

Prints the per-method table (certified success rate, medians of path length,
clearance, max bend, solve time) for the shipped problems and for the families, and the
paired statistics of the optimised methods against the geometric rules.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from hrm_opt._files import atomic_write_text
from hrm_opt.apps import outputs
from hrm_opt.apps.compare import compare, format_table, paired, summarize
from hrm_opt.exceptions import BadInputError
from hrm_opt.problem.families import family_problems
from hrm_opt.problem.problem import load_problem

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", action="append", default=None)
    ap.add_argument("--methods", default="inflation,pipeline,geometric,nlp,sqp")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--no-shipped", action="store_true")
    ap.add_argument("--out", default="out/compare.json")
    a = ap.parse_args(argv)
    try:  # before the comparison's minutes, not after
        outputs.check_writable(a.out, "--out", make_folder=True)
    except BadInputError as exc:
        print(f"compare.py: error: {exc}", file=sys.stderr)
        return 2
    methods = a.methods.split(",")
    opts = {m: {"time_limit": a.time_limit} for m in ("nlp", "sqp")}
    families = a.family or [
        "cylinders?n=25&gap=1.1..1.6&seed=0",
        "plates?n=25&gap=1.1..1.6&seed=100",
    ]

    def show(r):
        print(
            f"  {r.problem:<24} {r.method:<10} {r.status.value:<10} "
            f"{1e3 * r.path_length_m:8.1f} mm {1e3 * r.min_clearance_m:7.2f} mm "
            f"{r.solve_time_s:6.2f} s",
            flush=True,
        )

    groups = {}
    if not a.no_shipped:
        shipped = [load_problem(p) for p in sorted((ROOT / "problems").glob("*.toml"))]
        groups["shipped"] = shipped
    fam = [p for spec in families for p in family_problems(spec)]
    groups["family"] = fam
    report = {"methods": methods, "families": families, "time_limit_s": a.time_limit}
    for name, problems in groups.items():
        print(f"== {name}: {len(problems)} problems", flush=True)
        t0 = time.perf_counter()
        results = compare(problems, methods, options=opts, progress=show)
        rows = summarize(results)
        print(format_table(rows))
        pairs = {m: paired(results, m, "geometric") for m in ("nlp", "sqp") if m in methods}
        pairs["geometric_vs_inflation"] = paired(results, "geometric", "inflation")
        for m, d in pairs.items():
            print(
                f"  {m} vs geometric: {d}"
                if m != "geometric_vs_inflation"
                else f"  geometric vs inflation: {d}"
            )
        print(f"  wall time {time.perf_counter() - t0:.0f} s", flush=True)
        report[name] = {
            "summary": [r.__dict__ for r in rows],
            "paired": pairs,
            "results": [r.to_dict() for r in results],
        }
    out = Path(a.out)
    text = json.dumps(report, indent=1, default=float)

    def write(path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)

    saved = outputs.save_and_tell(out, "--out", write, ".json")
    if saved.path is not None:
        print(f"wrote {saved.path}")
    return 0 if saved.ok else 1


if __name__ == "__main__":
    sys.exit(main())
