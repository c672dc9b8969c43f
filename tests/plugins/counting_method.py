"""A traverse method that is ``geometric`` and counts its calls: how many times each run
was computed, for the tests of two batches sharing one database.

Every call appends one line ``<problem> <seed> <pid>`` to the file named by the
environment variable :data:`COUNT_ENV` (one ``write`` of a short line in append mode,
so concurrent workers do not mix their lines), waits :data:`PAUSE_S` (so two batches
overlap) and returns what ``geometric`` returns. With :data:`BARRIER_ENV` set to
``folder:name:count``, a call first marks ``folder/name`` and waits (at most 60 s) until
``count`` marks are there: two batches given different names both start computing
before either can finish, however slowly the machine starts them. Name this module in
``HRM_OPT_METHODS=tests.plugins.counting_method`` (with the repository root on
``PYTHONPATH``) for the command line and batch workers.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

from hrm_opt.methods.registry import get_method, register_method

__all__ = ["COUNT_ENV", "BARRIER_ENV", "PAUSE_S", "CountedOptions", "solve_counted"]

#: environment variable naming the file the calls are counted in
COUNT_ENV = "HRM_OPT_TEST_COUNT_FILE"
#: seconds each call waits before solving [s]
PAUSE_S = 0.4
#: environment variable ``folder:name:count`` of the start barrier (see the module docstring)
BARRIER_ENV = "HRM_OPT_TEST_BARRIER"


def _barrier() -> None:
    spec = os.environ.get(BARRIER_ENV)
    if not spec:
        return
    folder, name, count = spec.rsplit(":", 2)
    open(os.path.join(folder, name), "a").close()
    t_end = time.monotonic() + 60.0
    while len(os.listdir(folder)) < int(count) and time.monotonic() < t_end:
        time.sleep(0.02)


@dataclass(frozen=True)
class CountedOptions:
    """No options (``geometric``'s defaults)."""


def solve_counted(problem, options=None, seed: int = 0):
    """Count the call, wait :data:`PAUSE_S`, solve with ``geometric``."""
    _barrier()
    path = os.environ.get(COUNT_ENV)
    if path:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{problem.name} {seed} {os.getpid()}\n".encode())
        finally:
            os.close(fd)
    time.sleep(PAUSE_S)
    geometric = get_method("geometric", "traverse")
    return geometric.solve(problem, None, seed)


COUNTED = register_method(
    "counted",
    "traverse",
    CountedOptions,
    solve_counted,
    color="#654321",
    summary="test plugin: geometric, counting its calls",
)
