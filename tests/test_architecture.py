"""The package's shape: layers import only downwards, the certifier stands on its own.

Imports are read from the source (every ``import`` statement, module level or inside a
function, so a lazy import counts too) and followed transitively inside ``hrm_opt``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hrm_opt"

#: layer of each top-level part of the package, lowest first (README / docs/architecture.md)
LAYERS = {
    "core": 0,  # _version, exceptions, result, constants, _linalg, cache, _files, ranges
    "robot": 1,
    "geometry": 2,
    "problem": 3,
    "constraints": 4,
    "certify": 5,
    "timing": 6,
    "methods": 7,
    "apps": 8,
    "data": 0,
}
CORE = {"_version", "exceptions", "result", "constants", "_linalg", "cache", "_files", "ranges"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        if "data" in path.relative_to(PKG).parts[:1]:
            continue
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def layer_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "root"
    top = parts[1]
    if top in CORE or top in ("__main__",):
        return "core" if top in CORE else "root"
    return top


@cache
def direct_imports(module: str) -> frozenset[str]:
    """hrm_opt modules a module imports anywhere in its source."""
    tree = ast.parse(MODULES[module].read_text())
    found = set()
    is_pkg = MODULES[module].name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".")
                anchor = anchor if is_pkg else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            if n.startswith("hrm_opt"):
                # the deepest existing module among the dotted prefixes
                parts = n.split(".")
                for k in range(len(parts), 0, -1):
                    cand = ".".join(parts[:k])
                    if cand in MODULES:
                        found.add(cand)
                        break
    found.discard(module)
    return frozenset(found)


def closure(module: str) -> set[str]:
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        for n in direct_imports(m):
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def test_every_module_has_a_layer():
    for m in MODULES:
        lay = layer_of(m)
        assert lay == "root" or lay in LAYERS, f"{m}: no layer for {lay!r}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if layer_of(m) != "root"))
def test_lower_layers_never_import_higher_ones(module):
    mine = LAYERS[layer_of(module)]
    bad = sorted(
        n for n in direct_imports(module) if layer_of(n) != "root" and LAYERS[layer_of(n)] > mine
    )
    assert not bad, f"{module} (layer {layer_of(module)}) imports higher layers: {bad}"


def test_certifier_is_independent_transitively():
    """Nothing of geometry, constraints, methods - nor problem, which holds the planners'
    scene objects - is reachable from certify/, not even through a lazy import."""
    forbidden = ("hrm_opt.geometry", "hrm_opt.constraints", "hrm_opt.methods", "hrm_opt.problem")
    for module in (m for m in MODULES if layer_of(m) == "certify"):
        reach = closure(module)
        bad = sorted(n for n in reach if n.startswith(forbidden))
        assert not bad, f"{module} reaches {bad}"


def test_certifier_import_loads_no_planner_code():
    code = (
        "import sys, hrm_opt.certify\n"
        "bad = [m for m in sys.modules if m.startswith(('hrm_opt.geometry', "
        "'hrm_opt.constraints', 'hrm_opt.methods', 'hrm_opt.problem'))]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_checker_sees_a_violation(tmp_path, monkeypatch):
    """The layer test can fail: a robot module importing a method is reported."""
    fake = tmp_path / "hrm_opt" / "robot"
    fake.mkdir(parents=True)
    src = fake / "bad.py"
    src.write_text("def f():\n    from hrm_opt.apps.cli import main\n")
    monkeypatch.setitem(MODULES, "hrm_opt.robot.bad", src)
    direct_imports.cache_clear()
    try:
        assert "hrm_opt.apps.cli" in direct_imports("hrm_opt.robot.bad")
        with pytest.raises(AssertionError, match="imports higher layers"):
            test_lower_layers_never_import_higher_ones("hrm_opt.robot.bad")
    finally:
        direct_imports.cache_clear()
