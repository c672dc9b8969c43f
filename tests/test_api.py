"""The curated public API and the promise of a light import."""

from __future__ import annotations

import subprocess
import sys

import pytest

import hrm_opt


def test_everything_in_all_exists():
    for name in hrm_opt.__all__:
        assert hasattr(hrm_opt, name), name


#: The heavy dependencies, each imported only where it is used. ``import hrm_opt`` promises
#: none of meshcat, OMPL, Dask, matplotlib, toppra or drake (docs/architecture.md, "Nothing
#: heavy at import"); in fact it loads no third-party module at all - not even numpy.
HEAVY = ("meshcat", "ompl", "dask", "distributed", "matplotlib", "toppra", "pydrake",
         "casadi", "pinocchio", "coal", "scipy", "qpsolvers", "trimesh", "numpy")  # fmt: skip

#: Prints the third-party top-level modules that importing ``{module}`` loads (those the
#: interpreter's start-up had loaded already do not count).
PROBE = """
import sys
before = set(sys.modules)
import {module}
new = {{m.split(".")[0] for m in set(sys.modules) - before}}
print(",".join(sorted(m for m in new if m not in sys.stdlib_module_names)))
"""


def loaded_by(module: str) -> set[str]:
    code = PROBE.format(module=module)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(filter(None, out.stdout.strip().split(",")))


@pytest.mark.parametrize(
    ("module", "allowed"),
    [
        ("hrm_opt", set()),  # the public names resolve on first use (PEP 562)
        ("hrm_opt.geometry.envelope", {"numpy"}),  # the 3DSE's math, for drawing and docs
    ],
)
def test_import_loads_no_heavy_module(module, allowed):
    loaded = loaded_by(module)
    assert not (loaded - allowed) & set(HEAVY), f"`import {module}` loads {sorted(loaded)}"
    assert loaded == {"hrm_opt"} | allowed, f"`import {module}` loads {sorted(loaded)}"


def test_the_probe_sees_heavy_modules():
    """The check can fail: importing the optimisers loads CasADi, numpy, Pinocchio, ..."""
    loaded = loaded_by("hrm_opt.methods.traverse.nlp")
    assert {"casadi", "numpy", "pinocchio", "coal"} <= loaded
