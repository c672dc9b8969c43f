"""Reproduce Fig. 9 of the source paper: 3DSE shapes and the deviation L_H.

(a) 3DSE sections for alpha = 0, 30, 60, 90 deg at L_D = 100 mm;
(b) L_H over alpha in [0, 90] deg at L_D = 100 mm;
(c) 3DSE sections for L_D = 80, 100, 120, 140 mm at alpha = 60 deg;
(d) L_H over L_D at alpha = 60 deg (linear).

Usage::

    python scripts/fig9.py [out/fig9.png] [--radius 0.01]

Writes the PNG and prints L_H at 30, 60 and 90 deg for L_D = 100 mm.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from hrm_opt.apps import outputs  # noqa: E402
from hrm_opt.apps.plots import plot_envelope, save_figure  # noqa: E402
from hrm_opt.exceptions import BadInputError  # noqa: E402
from hrm_opt.geometry.envelope import deviation_hausdorff  # noqa: E402

DEG = math.pi / 180.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="out/fig9.png", help="PNG path")
    ap.add_argument("--radius", type=float, default=0.01, help="link radius d_w [m]")
    args = ap.parse_args(argv)
    try:
        outputs.check_writable(args.out, "out", outputs.PLOT_FORMATS, make_folder=True)
    except BadInputError as exc:
        print(f"fig9.py: error: {exc}", file=sys.stderr)
        return 2

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = args.radius
    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    ax = axes[0, 0]
    for i, a in enumerate((0, 30, 60, 90)):
        plot_envelope(
            a * DEG, 0.1, r, ax=ax, n_positions=0, scale=1e3, color=f"C{i}", label=f"{a} deg"
        )
    plot_envelope(90 * DEG, 0.1, r, ax=ax, n_positions=7, scale=1e3, color="C3")
    ax.set_title(f"(a) 3DSE, $L_D$ = 100 mm, $d_w$ = {r * 1e3:.0f} mm")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[0, 1]
    al = np.linspace(0.0, 90.0, 181)
    ax.plot(al, [deviation_hausdorff(a * DEG, 0.1) * 1e3 for a in al])
    ax.set_title("(b) $L_H$ vs deflection, $L_D$ = 100 mm")
    ax.set_xlabel(r"$\alpha$ [deg]")
    ax.set_ylabel("$L_H$ [mm]")
    ax.grid(True, alpha=0.3)

    ax = axes[1, 0]
    for i, L in enumerate((0.08, 0.10, 0.12, 0.14)):
        plot_envelope(
            60 * DEG,
            L,
            r,
            ax=ax,
            n_positions=0,
            scale=1e3,
            color=f"C{i}",
            label=f"{L * 1e3:.0f} mm",
        )
    ax.set_title(r"(c) 3DSE, $\alpha$ = 60 deg")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[1, 1]
    Ls = np.linspace(0.06, 0.16, 11)
    ax.plot(Ls * 1e3, [deviation_hausdorff(60 * DEG, L) * 1e3 for L in Ls], "o-")
    ax.set_title(r"(d) $L_H$ vs link length, $\alpha$ = 60 deg")
    ax.set_xlabel("$L_D$ [mm]")
    ax.set_ylabel("$L_H$ [mm]")
    ax.grid(True, alpha=0.3)

    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=150)
    plt.close(fig)
    for a in (30, 60, 90):
        print(
            f"L_H(alpha = {a} deg, L_D = 100 mm) = {deviation_hausdorff(a * DEG, 0.1) * 1e3:.3f} mm"
        )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
