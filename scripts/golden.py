"""Golden results of every shipped problem x method, to guard refactorings.

``python scripts/golden.py record tests/data/golden.json`` solves every shipped
problem with every method of its kind (public API only: ``hrm_opt.load_problem``,
``hrm_opt.available_methods``, ``hrm_opt.solve``) and stores status, path length,
certified clearance, nodes (traverses) or configurations (scans).
``python scripts/golden.py check tests/data/golden.json`` solves again and reports
every figure that differs by more than ``--tol`` (default 1e-9 m / rad).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import hrm_opt

ROOT = Path(__file__).resolve().parents[1]


def _num(x):
    return None if x is None or not math.isfinite(float(x)) else float(x)


def run_all(only=None) -> dict:
    out = {}
    for path in sorted((ROOT / "problems").glob("*.toml")):
        problem = hrm_opt.load_problem(path)
        for method in hrm_opt.available_methods(problem.task.kind):
            key = f"{problem.name}/{method}"
            if only and not any(o in key for o in only):
                continue
            t0 = time.perf_counter()
            r = hrm_opt.solve(problem, method)
            entry = {
                "status": str(r.status),
                "message": r.message,
                "path_length_m": _num(r.path_length_m),
                "min_clearance_m": _num(r.min_clearance_m),
                "goal_fraction": _num(r.goal_fraction),
                "nodes": None if r.nodes is None else np.asarray(r.nodes).tolist(),
                "q": None
                if (r.q is None or problem.task.kind != "scan")
                else np.asarray(r.q).tolist(),
                "iterations": r.stats.get("iterations"),
                "wall_s": time.perf_counter() - t0,
            }
            out[key] = entry
            print(
                f"{key:40s} {entry['status']:10s} len {entry['path_length_m']} "
                f"clear {entry['min_clearance_m']} it {entry['iterations']} "
                f"{entry['wall_s']:.1f} s",
                flush=True,
            )
    return out


def _diff(a, b):
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return math.inf
    both_nan = np.isnan(a) & np.isnan(b)
    d = np.abs(np.where(both_nan, 0.0, a - b))
    return float(np.nanmax(np.where(np.isnan(d), np.inf, d))) if d.size else 0.0


def compare(old: dict, new: dict, tol: float) -> list[str]:
    bad = []
    for key in sorted(set(old) | set(new)):
        if key not in old or key not in new:
            bad.append(f"{key}: only in {'old' if key in old else 'new'}")
            continue
        o, n = old[key], new[key]
        if o["status"] != n["status"]:
            bad.append(f"{key}: status {o['status']} -> {n['status']}")
        for f in ("path_length_m", "min_clearance_m", "goal_fraction", "nodes", "q"):
            d = _diff(o.get(f), n.get(f))
            if d > tol:
                bad.append(f"{key}: {f} differs by {d:.3g}")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("record", "check"))
    ap.add_argument("file", type=Path)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--only", action="append", help="substring of problem/method keys")
    args = ap.parse_args(argv)
    new = run_all(args.only)
    if args.action == "record":
        args.file.parent.mkdir(parents=True, exist_ok=True)
        args.file.write_text(json.dumps(new, indent=1))
        return 0
    old = json.loads(args.file.read_text())
    if args.only:
        old = {k: v for k, v in old.items() if k in new}
    bad = compare(old, new, args.tol)
    print("\n".join(bad) if bad else f"all {len(new)} results match to {args.tol:g}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
