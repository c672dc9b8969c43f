"""The notebooks: stored with outputs that are current, built from their cell sources.

``scripts/make_notebooks.py`` builds each notebook from ``scripts/notebooks/<name>.py`` and
stores its outputs; here every stored notebook is checked against its sources (fast) and
executed afresh and compared with its stored outputs (slow), so an edited notebook must be
re-executed before it is committed.
"""

from __future__ import annotations

import copy
import importlib.util

import pytest

from ..conftest import ROOT

nbformat = pytest.importorskip("nbformat")


def _builder():
    spec = importlib.util.spec_from_file_location(
        "make_notebooks", ROOT / "scripts" / "make_notebooks.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MK = _builder()
NAMES = MK.SOURCES


def _stored(name):
    return nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)


def test_every_notebook_has_sources_and_the_five_are_there():
    stored = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))
    assert stored == NAMES
    assert {"01_envelope", "02_sine_tracking", "03_confined_space", "04_scanning",
            "05_geometric_vs_optimised"} <= set(NAMES)  # fmt: skip


@pytest.mark.parametrize("name", NAMES)
def test_stored_notebook_is_built_from_its_sources_and_executed(name):
    nb = _stored(name)
    assert MK.compare(nb, MK.build_current(nb, name), name) == []
    code = [c for c in nb.cells if c.cell_type == "code"]
    counts = [c.execution_count for c in code]
    assert counts == list(range(1, len(code) + 1)), "not executed top to bottom in one run"
    assert not any(o.output_type == "error" for c in code for o in c.outputs)
    first = nb.cells[0]
    assert first.cell_type == "markdown" and "**Question.**" in first.source
    figures = sum(MK._texts(c.outputs)[1] for c in code)
    assert figures >= 1, "no figure stored"
    last = code[-1].outputs
    assert any("text/markdown" in o.get("data", {}) for o in last), "no conclusion with numbers"
    assert "**Conclusion.**" in last[-1].data["text/markdown"]


def test_the_comparison_catches_a_changed_number_a_lost_figure_and_skips_timings():
    stored = _stored("01_envelope")
    assert MK.compare(stored, copy.deepcopy(stored)) == []
    k = next(i for i, c in enumerate(stored.cells) if c.cell_type == "code" and
             any(o.output_type == "stream" for o in c.outputs))  # fmt: skip
    moved = copy.deepcopy(stored)
    out = next(o for o in moved.cells[k].outputs if o.output_type == "stream")
    out.text = out.text.replace("25.000", "25.500", 1)
    assert "25.000" in next(o for o in stored.cells[k].outputs if o.output_type == "stream").text
    assert any("printed 25.500" in d for d in MK.compare(stored, moved))
    moved.cells[k].metadata["tags"] = ["timings"]  # a run time: numbers not compared
    tagged = copy.deepcopy(stored)
    tagged.cells[k].metadata["tags"] = ["timings"]
    assert MK.compare(tagged, moved) == []
    # a run time one digit wider in a padded column (" 988" -> "1315") is still a run time
    assert MK._masked("  nlp   988 (526-14140)") == MK._masked("  nlp  1315 (561-14751)")
    assert MK._masked("a 1 b") != MK._masked("a 1 c")
    lost = copy.deepcopy(stored)
    f = next(i for i, c in enumerate(lost.cells) if MK._texts(c.get("outputs", []))[1])
    lost.cells[f].outputs = [
        o for o in lost.cells[f].outputs if "image/png" not in o.get("data", {})
    ]
    assert any("figure(s) stored" in d for d in MK.compare(stored, lost))
    edited = copy.deepcopy(stored)
    edited.cells[1].source += "\n# edited"
    assert "differ from the sources" in MK.compare(stored, edited)[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_outputs_are_current(name, record_property):
    pytest.importorskip("nbclient")
    stored = _stored(name)
    fresh = copy.deepcopy(stored)
    record_property("seconds", MK.execute(fresh))
    diffs = MK.compare(stored, fresh, name)
    assert not diffs, "re-run `python scripts/make_notebooks.py`:\n" + "\n".join(diffs)
