"""Build the notebooks in ``notebooks/`` from their cell sources and store their outputs.

    python scripts/make_notebooks.py            # build and execute every notebook
    python scripts/make_notebooks.py 05         # only those whose name starts so
    python scripts/make_notebooks.py --check    # execute a copy, compare with the stored

The cells of ``notebooks/<name>.ipynb`` are in ``scripts/notebooks/<name>.py`` (``CELLS``:
``("md", text)`` or ``("code", text)`` or ``("code", text, ["tag", ...])``). Edit them there
and re-run this script: it writes each notebook, executes it from ``notebooks/`` and
stores the outputs (small embedded PNGs), so what GitHub shows is what the code gives.
``--check`` (and ``tests/apps/test_notebooks.py``) executes every stored notebook afresh
and compares: the same cells as the sources, the same outputs cell by cell (the same text
once numbers are masked, the same figure count) and every printed number within
tolerance. Numbers of cells tagged ``timings`` are not compared: they are run times.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import math
import re
import sys
import time
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
SOURCES = sorted(p.stem for p in (Path(__file__).parent / "notebooks").glob("[0-9]*.py"))

#: the first code cell of every notebook: the repository root as working folder, small figures
SETUP = """\
import os
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

%matplotlib inline
%config InlineBackend.figure_formats = ["png"]
plt.rcParams.update({"figure.dpi": 72, "savefig.dpi": 72, "font.size": 9})
ROOT = Path.cwd()
while not (ROOT / "pyproject.toml").exists():
    ROOT = ROOT.parent
os.chdir(ROOT)"""

#: relative and absolute tolerance of printed numbers (beyond one unit of the last digit)
RTOL, ATOL = 1e-3, 1e-9
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def cells_of(name: str) -> list:
    """The cell sources of one notebook (``SETUP`` after the opening question)."""
    sys.path.insert(0, str(Path(__file__).parent))
    try:
        mod = importlib.import_module(f"notebooks.{name}")
    finally:
        sys.path.pop(0)
    cells = list(mod.CELLS)
    head = cells[:1] if cells and cells[0][0] == "md" else []
    return [*head, ("code", SETUP, ["setup"]), *cells[len(head) :]]


def build(name: str):
    """A fresh notebook object of ``name`` from its sources (no outputs)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nb.metadata["language_info"] = {"name": "python"}
    for cell in cells_of(name):
        kind, src, tags = cell[0], cell[1].strip("\n"), list(cell[2]) if len(cell) > 2 else []
        c = nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
        if tags:
            c.metadata["tags"] = tags
        c.pop("id", None)
        nb.cells.append(c)
    nb.nbformat, nb.nbformat_minor = 4, 4
    return nb


def execute(nb, timeout: int = 600):
    """Run a notebook in a fresh kernel from ``notebooks/`` (in place); returns seconds."""
    from nbclient import NotebookClient

    t0 = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK_DIR)}}).execute()  # fmt: skip
    for c in nb.cells:  # run-dependent metadata out, so a re-run changes only what changed
        c.metadata.pop("execution", None)
        if c.cell_type == "code":  # one output per stream (a kernel flushes in pieces)
            merged = []
            for o in c.outputs:
                if merged and o.output_type == "stream" and merged[-1].output_type == "stream" \
                        and merged[-1].name == o.name:  # fmt: skip
                    merged[-1].text += o.text
                else:
                    merged.append(o)
            c.outputs = merged
    return time.perf_counter() - t0


def _texts(outputs) -> tuple[list, int]:
    """The text pieces of a cell's outputs and its figure count."""
    texts, figures = [], 0
    for o in outputs:
        if o.output_type == "stream":
            texts.append(f"[{o.name}] {o.text}")
        elif o.output_type == "error":
            texts.append(f"[error] {o.ename}: {o.evalue}")
        else:
            data = o.get("data", {})
            figures += "image/png" in data
            for mime in ("text/markdown", "text/plain"):
                if mime in data:
                    texts.append(f"[{mime}] {data[mime]}")
                    break
    return texts, figures


def _digits_unit(token: str) -> float:
    """One unit of the last printed digit of a number token."""
    mant = re.split(r"[eE]", token)[0]
    exp = int(re.split(r"[eE]", token)[1]) if re.search(r"[eE]", token) else 0
    places = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (exp - places)


def _masked(text: str) -> str:
    """The text with every number masked and runs of spaces collapsed, so that a number
    printed one digit wider (padded to a column) leaves the shape unchanged."""
    return re.sub(r"[ \t]+", " ", _NUMBER.sub("#", text))


def compare(stored, fresh, name: str = "") -> list[str]:
    """Differences between a stored notebook and a fresh execution (empty when current)."""
    out = []
    if [c.source for c in stored.cells] != [c.source for c in fresh.cells]:
        return [
            f"{name}: the stored cells differ from the sources; re-run scripts/make_notebooks.py"
        ]
    for k, (a, b) in enumerate(zip(stored.cells, fresh.cells, strict=True)):
        if a.cell_type != "code":
            continue
        ta, fa = _texts(a.get("outputs", []))
        tb, fb = _texts(b.get("outputs", []))
        where = f"{name} cell {k}"
        if any(t.startswith("[error]") for t in tb):
            out.append(f"{where}: raised {next(t for t in tb if t.startswith('[error]'))}")
            continue
        if fa != fb:
            out.append(f"{where}: {fa} figure(s) stored, {fb} now")
        sa, sb = "\n".join(ta), "\n".join(tb)
        if _masked(sa) != _masked(sb):
            out.append(f"{where}: the output text changed:\n--- stored\n{sa}\n--- now\n{sb}")
            continue
        if "timings" in a.metadata.get("tags", []):
            continue
        for x, y in zip(_NUMBER.findall(sa), _NUMBER.findall(sb), strict=True):
            u, v = float(x), float(y)
            tol = max(ATOL, RTOL * abs(u), 1.01 * max(_digits_unit(x), _digits_unit(y)))
            if not (math.isclose(u, v, abs_tol=tol) or u == v):
                out.append(f"{where}: printed {y}, stored {x}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("only", nargs="*", help="name prefixes (default: every notebook)")
    ap.add_argument("--check", action="store_true", help="compare, do not write")
    a = ap.parse_args(argv)
    names = [n for n in SOURCES if not a.only or n.startswith(tuple(a.only))]
    bad = 0
    for name in names:
        path = NOTEBOOK_DIR / f"{name}.ipynb"
        if a.check:
            stored = nbformat.read(path, as_version=4)
            fresh = copy.deepcopy(stored)
            secs = execute(fresh)
            diffs = compare(stored, build_current(stored, name), name) + compare(
                stored, fresh, name
            )
            bad += bool(diffs)
            print(f"{name}: {'current' if not diffs else 'NOT current'} ({secs:.0f} s)")
            for d in diffs:
                print("  " + d)
        else:
            nb = build(name)
            secs = execute(nb)
            nbformat.write(nb, path)
            kib = path.stat().st_size / 1024
            print(f"wrote notebooks/{name}.ipynb ({secs:.0f} s, {kib:.0f} KiB)")
    return 1 if bad else 0


def build_current(stored, name: str):
    """The sources' cells with the stored outputs (to compare the cells alone)."""
    nb = build(name)
    for c, s in zip(nb.cells, stored.cells, strict=False):
        if c.cell_type == "code" and s.cell_type == "code":
            c.outputs = s.get("outputs", [])
    return nb


if __name__ == "__main__":
    sys.exit(main())
