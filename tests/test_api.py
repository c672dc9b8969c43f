"""The curated public API and the promise of a light import."""

from __future__ import annotations

import subprocess
import sys

import hrm_opt


def test_everything_in_all_exists():
    for name in hrm_opt.__all__:
        assert hasattr(hrm_opt, name), name


def test_import_is_light():
    code = (
        "import sys, hrm_opt; heavy = [m for m in ('meshcat', 'matplotlib', 'ompl', 'dask', "
        "'distributed', 'toppra') if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"heavy modules imported by `import hrm_opt`: {out.stdout}"
