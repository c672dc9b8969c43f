"""Speed of the 3DSE queries (medians; the numbers quoted in BENCHMARKS.md).

* exact membership ``SafetyEnvelope.contains`` of 1e5 points (one core);
* exact ``signed_distance`` of 1e5 points;
* numpy smooth clearance with gradients (forward-mode duals) of 1e4 points;
* CasADi smooth clearance, value + per-point gradients for one corner and 100 points,
  with the virtual machine and (if a C compiler is found) JIT-compiled.

Usage::

    python scripts/bench_envelope.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import math
import platform
import shutil
import sys
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from hrm_opt import envelope as ev  # noqa: E402


def _median_ms(fn, number: int, repeat: int) -> float:
    fn()
    return 1e3 * float(np.median(timeit.repeat(fn, number=number, repeat=repeat))) / number


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    import casadi as ca

    rng = np.random.default_rng(0)
    L, r, a = 0.1285, 0.05, math.radians(60.0)
    nodes = np.array([[-L, 0, 0], [0.0, 0, 0], [L * math.cos(a), L * math.sin(a), 0.0]])
    env = ev.SafetyEnvelope.from_nodes(*nodes, L, r)
    print(f"python {platform.python_version()}, numpy {np.__version__}, casadi {ca.__version__}")
    print(f"machine: {platform.machine()} {platform.processor() or ''}".strip())
    print(f"corner: alpha = 60 deg, L = {L} m, d_w = {r} m")
    tight = rng.uniform([-L - r, -r, -r], [L + r, L + r, r], (100_000, 3))
    wide = rng.uniform(-0.5, 0.5, (100_000, 3))
    for name, pts in (("tight box (43 % inside)", tight), ("0.5 m box", wide)):
        t = _median_ms(lambda p=pts: env.contains(p), 1, args.repeat)
        print(f"contains, 1e5 points, {name}: {t:.1f} ms")
        t = _median_ms(lambda p=pts: env.signed_distance(p), 1, args.repeat)
        print(f"signed_distance, 1e5 points, {name}: {t:.1f} ms")
    p4 = tight[:10_000]
    t = _median_ms(lambda: ev.smooth_clearance(nodes, p4, L, r), 1, 3)
    print(f"numpy smooth_clearance + gradients, 1e4 points: {t:.1f} ms")
    P = rng.uniform([-0.2, -0.08, -0.08], [0.15, 0.2, 0.08], (100, 3)).T.copy()
    argsdm = [ca.DM(v) for v in (nodes[0], nodes[1], nodes[2], P)]
    F = ev.clearance_function(L, r, 100)
    t = _median_ms(lambda: F(*argsdm), 20, args.repeat)
    print(f"casadi value + gradients, 1 corner x 100 points, VM: {t:.3f} ms")
    if shutil.which("gcc") or shutil.which("cc"):
        Fj = ev.clearance_function(L, r, 100, jit=True)
        t = _median_ms(lambda: Fj(*argsdm), 50, args.repeat)
        print(f"casadi value + gradients, 1 corner x 100 points, JIT (-O3): {t:.3f} ms")
    else:
        print("no C compiler found: JIT benchmark skipped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
