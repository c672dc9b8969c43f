"""Shared fixtures: the repository's own models, loaded once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from hrm_opt.robot.model import HRM

# deterministic property tests: the same examples on every machine and every run
settings.register_profile("hrm_opt", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("hrm_opt")

ROOT = Path(__file__).resolve().parents[1]

# an internal error in a solve is raised with its traceback, never returned as a
# Status.ERROR result a test might accept (hrm_opt.methods.solve); subprocesses inherit it,
# and the tests of the ERROR-result path unset it with monkeypatch
os.environ["HRM_OPT_DEBUG"] = "1"


def pytest_configure(config):
    """The suite never touches the user's cache of built functions: one fresh cache
    folder per test session (subprocesses inherit it), unless one is set already."""
    import os
    import tempfile

    if "HRM_OPT_CACHE_DIR" not in os.environ:
        os.environ["HRM_OPT_CACHE_DIR"] = tempfile.mkdtemp(prefix="hrm_opt_cache_")


URDF_DIR = ROOT / "models" / "urdf"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def hrm16() -> HRM:
    return HRM.from_urdf(URDF_DIR / "hrm16.urdf")


@pytest.fixture(scope="session")
def hrm18() -> HRM:
    return HRM.from_urdf(URDF_DIR / "hrm18.urdf")


@pytest.fixture(scope="session", params=["hrm16.urdf", "hrm18.urdf"])
def any_robot(request) -> HRM:
    # a non-trivial base pose so world/base frames are not accidentally equal
    return HRM.from_urdf(URDF_DIR / request.param, base_position=(0.3, -0.2, 0.1), base_yaw=0.4)
