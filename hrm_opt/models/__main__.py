"""``python -m hrm_opt.models``: generate HRM URDF files.

Examples
--------
``python -m hrm_opt.models write models/urdf``  (re)writes the committed models;
``python -m hrm_opt.models generate --joints 6 --link-length 0.1 -o arm12.urdf``.
"""

from __future__ import annotations

import argparse
import sys

from hrm_opt.models.urdf import HRMSpec, PlatformSpec, hrm_urdf, write_default_models


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hrm_opt.models", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write", help="write the default models (hrm16, hrm18)")
    w.add_argument("folder")
    g = sub.add_parser("generate", help="generate one URDF")
    g.add_argument("--name", default="hrm")
    g.add_argument("--joints", type=int, default=8, help="number of universal joints")
    g.add_argument("--link-length", type=float, default=0.1285, help="[m]")
    g.add_argument("--link-radius", type=float, default=0.05, help="[m]")
    g.add_argument("--joint-limit-deg", type=float, default=60.0, help="[deg]")
    g.add_argument("--platform", action="store_true", help="add the 2-DOF mobile platform")
    g.add_argument("-o", "--output", default="-")
    args = parser.parse_args(argv)
    if args.cmd == "write":
        for path in write_default_models(args.folder):
            print(path)
        return 0
    try:
        spec = HRMSpec(
            name=args.name,
            n_joints=args.joints,
            link_length=args.link_length,
            link_radius=args.link_radius,
            joint_limit_deg=args.joint_limit_deg,
            platform=PlatformSpec() if args.platform else None,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = hrm_urdf(spec)
    if args.output == "-":
        sys.stdout.write(text)
    else:
        with open(args.output, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
