"""Write the shipped point clouds of ``problems/clouds/`` (simulated sensor scans).

    python scripts/make_clouds.py

``paper_cylinders_posts.npy``: the posts of ``problems/paper_cylinders.toml`` as a depth
sensor sees them from all around (points 6 mm apart on average, 0.5 mm noise, 5 %
dropout, seed 0), kept within 0.15 m of the arm's plane (z = 0); float32 x y z [m]. The
cloud's gap against the true posts (the largest distance from a true surface point in
that band, 2 mm apart, to the nearest cloud point) is printed: it is the bound of the point-cloud
obstacles' clearance against the truth (``hrm_opt.geometry.pointcloud``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hrm_opt import load_problem  # noqa: E402
from hrm_opt.geometry.pointcloud import cloud_gap  # noqa: E402
from hrm_opt.problem.sensor import sense_surface  # noqa: E402

BAND = 0.15  # [m] half-height of the scanned band around z = 0


def main() -> None:
    problem = load_problem(ROOT / "problems" / "paper_cylinders.toml")
    V, F, off = [], [], 0
    for o in problem.scene.obstacles:
        v, f = o.triangles(48)
        V.append(v)
        F.append(f + off)
        off += len(v)
    cloud, truth = sense_surface(
        np.vstack(V), np.vstack(F), spacing=0.006, noise=0.0005, dropout=0.05, seed=0
    )
    cloud = cloud[np.abs(cloud[:, 2]) <= BAND]
    # the true posts 2 mm apart (deterministic), away from the band's cut edges
    truth = np.vstack([o.surface_points(0.002) for o in problem.scene.obstacles])
    truth = truth[np.abs(truth[:, 2]) < BAND - 0.01]
    out = ROOT / "problems" / "clouds" / "paper_cylinders_posts.npy"
    out.parent.mkdir(exist_ok=True)
    np.save(out, cloud.astype(np.float32))
    gap = cloud_gap(cloud.astype(np.float32), truth)
    print(f"wrote {out.relative_to(ROOT)}: {len(cloud)} points, gap {1e3 * gap:.2f} mm")


if __name__ == "__main__":
    main()
