"""The method registry: one registration per method, read by every consumer.

A method is one module that ends with one call of :func:`register_method` - its name,
task kind, options dataclass, solve function, display colour and a one-line summary.
:func:`hrm_opt.solve`, the command line (``hrm-opt solve --method``, ``hrm-opt
methods``), batch runs, :func:`hrm_opt.compare`, the viewer's colours and the
benchmarks all read this registry, so adding a method touches no other file.

The built-in methods live in :data:`BUILTIN_MODULES` and are imported on the first
query. Methods from elsewhere register themselves when their module is imported; for
the command line and for batch workers (separate processes) name their modules in the
environment variable ``HRM_OPT_METHODS`` (comma separated) or in an entry point of the
group ``hrm_opt.methods``. A batch run tells its worker the module that registered
the method, so a worker finds a method registered in the parent process.

Solve functions
---------------
``kind = "traverse"``
    ``solve(problem, options, seed) -> PathPlan`` (:class:`hrm_opt.methods.base.PathPlan`);
    :func:`hrm_opt.methods.solve.solve` certifies the plan.
``kind = "scan"``
    ``solve(problem, options, seed) -> Result``: the whole scan, certified (the scan
    methods share :func:`hrm_opt.methods.scan.runner.run_scan`, which certifies).
``kind = "reach"``
    ``solve(problem, options, seed) -> Result``: every target, certified
    (:func:`hrm_opt.methods.reach.runner.run_reach`).
"""

from __future__ import annotations

import importlib
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass

from hrm_opt.exceptions import BadInputError

__all__ = [
    "Method",
    "register_method",
    "unregister_method",
    "get_method",
    "registered_methods",
    "available_methods",
    "method_color",
    "KINDS",
    "BUILTIN_MODULES",
]

log = logging.getLogger(__name__)

#: task kinds a method can solve
KINDS = ("traverse", "scan", "reach")

#: modules holding the built-in methods (each ends with its registration), in display order
BUILTIN_MODULES = (
    "hrm_opt.methods.traverse.inflation",
    "hrm_opt.methods.traverse.pipeline",
    "hrm_opt.methods.traverse.geometric",
    "hrm_opt.methods.traverse.nlp",
    "hrm_opt.methods.traverse.sqp",
    "hrm_opt.methods.traverse.receding",
    "hrm_opt.methods.scan.heuristic",
    "hrm_opt.methods.scan.nlp_ik",
    "hrm_opt.methods.scan.qp_ik",
    "hrm_opt.methods.reach.methods",
)

#: colour of the reference curve and of results whose method is not registered
REFERENCE_COLOR = "#7f7f7f"
UNKNOWN_COLOR = "#17becf"


@dataclass(frozen=True)
class Method:
    """One registered method.

    Attributes
    ----------
    name : str
        What users type (``--method nlp``), unique within its kind.
    kind : str
        ``"traverse"``, ``"scan"`` or ``"reach"``.
    options : type
        Options dataclass, built from a problem's ``[methods.<name>]`` table by
        :func:`hrm_opt.methods.options.parse_options`.
    solve : callable
        ``solve(problem, options, seed)``, see the module docstring.
    color : str
        Display colour, ``"#rrggbb"`` (viewer, plots).
    summary : str
        One line: what it is.
    module : str
        Module that registered it (imported by batch workers before solving).
    prebuild : callable or None
        ``prebuild(problem, options, seed) -> seconds``: build (or load) what ``solve``
        would build for this problem, without solving - its CasADi functions, into the
        disk cache (:mod:`hrm_opt.cache`); ``hrm-opt batch --prebuild`` calls it before
        the workers start. None for methods that build nothing worth sharing.
    needs_free_start : bool
        The method's motion begins at the problem's start configuration, so a start in
        collision cannot succeed: :func:`hrm_opt.methods.preflight.preflight` refuses it
        as bad input before any work. Default True (every built-in method); False for a
        method that can leave a start in collision.
    """

    name: str
    kind: str
    options: type
    solve: Callable
    color: str
    summary: str = ""
    module: str = ""
    prebuild: Callable | None = None
    needs_free_start: bool = True

    @property
    def color_int(self) -> int:
        """:attr:`color` as ``0xRRGGBB``."""
        return int(self.color[1:], 16)


_REGISTRY: dict[tuple[str, str], Method] = {}
_LOADED = False


def register_method(
    name: str,
    kind: str,
    options: type,
    solve: Callable,
    color: str,
    summary: str = "",
    module: str | None = None,
    prebuild: Callable | None = None,
    needs_free_start: bool = True,
) -> Method:
    """Register a method (at the end of its module); returns the registration.

    Parameters
    ----------
    name : str
        Identifier-like name (letters, digits, ``_``, ``-``, ``+``).
    kind : str
        One of :data:`KINDS`.
    options : type
        A dataclass whose fields all have defaults.
    solve : callable
        ``solve(problem, options, seed)``.
    color : str
        ``"#rrggbb"``.
    summary : str
    module : str, optional
        Defaults to the module of ``solve``.
    prebuild : callable, optional
        See :attr:`Method.prebuild`.
    needs_free_start : bool
        See :attr:`Method.needs_free_start`. Default True.

    Raises
    ------
    BadInputError
        Invalid name, kind, colour, or a name already taken by a different method.
    """
    import dataclasses

    if not name or not all(c.isalnum() or c in "_-+" for c in name):
        raise BadInputError(f"invalid method name {name!r}", field="name")
    if kind not in KINDS:
        raise BadInputError(f"unknown kind {kind!r}; valid: {', '.join(KINDS)}", field="kind")
    if not (isinstance(options, type) and dataclasses.is_dataclass(options)):
        raise BadInputError("must be a dataclass type", field="options")
    if any(
        f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        for f in dataclasses.fields(options)
        if f.init
    ):
        raise BadInputError("every field must have a default", field="options")
    if not callable(solve):
        raise BadInputError("must be callable", field="solve")
    hexdigits = "0123456789abcdefABCDEF"
    if not (
        isinstance(color, str)
        and len(color) == 7
        and color[0] == "#"
        and all(c in hexdigits for c in color[1:])
    ):
        raise BadInputError(f"must be '#rrggbb', got {color!r}", field="color")
    method = Method(
        name,
        kind,
        options,
        solve,
        color.lower(),
        summary,
        module or solve.__module__,
        prebuild,
        bool(needs_free_start),
    )
    old = _REGISTRY.get((kind, name))
    if old is not None and old.module != method.module:
        raise BadInputError(
            f"a {kind} method {name!r} is already registered by {old.module}", field="name"
        )
    _REGISTRY[(kind, name)] = method
    return method


def unregister_method(name: str, kind: str) -> None:
    """Remove a registration (tests, plugins that replace a method)."""
    _REGISTRY.pop((kind, name), None)


def _load() -> None:
    """Import the built-in methods and the plugins named in the environment, once."""
    global _LOADED
    if _LOADED:
        return
    for module in BUILTIN_MODULES:
        importlib.import_module(module)
    extra = [m.strip() for m in os.environ.get("HRM_OPT_METHODS", "").split(",") if m.strip()]
    for module in extra:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise BadInputError(
                f"cannot import method module {module!r} ({exc})", field="HRM_OPT_METHODS"
            ) from None
    try:
        from importlib.metadata import entry_points

        for ep in entry_points(group="hrm_opt.methods"):
            try:
                ep.load()
            except Exception:  # a broken plugin must not break the built-in methods
                log.exception("method plugin %s failed to load", ep.name)
    except Exception:  # pragma: no cover - metadata unavailable
        pass
    _LOADED = True  # only once everything loaded: a failing plugin is retried (and reported)


def registered_methods(kind: str | None = None) -> list[Method]:
    """Registered methods (of one kind, or all), built-ins first in display order."""
    _load()
    return [m for m in _REGISTRY.values() if kind in (None, "all", m.kind)]


def available_methods(kind: str = "traverse") -> list[str]:
    """Names of the methods for a task kind (one of :data:`KINDS`, or ``"all"``)."""
    return sorted({m.name for m in registered_methods(kind)})


def get_method(name: str, kind: str) -> Method:
    """The registration of ``name`` for a task kind.

    Raises
    ------
    BadInputError
        No such method for that kind; the message lists the valid names.
    """
    method = _REGISTRY.get((kind, name))
    if method is None:  # not registered yet: load the built-ins and plugins, look again
        _load()
        method = _REGISTRY.get((kind, name))
    if method is None:
        valid = ", ".join(available_methods(kind))
        raise BadInputError(
            f"unknown method {name!r} for a {kind} problem; valid: {valid}", field="method"
        )
    return method


def method_color(name: str, kind: str | None = None) -> str:
    """Display colour ``"#rrggbb"`` of a method (``"reference"`` has one too)."""
    if name == "reference":
        return REFERENCE_COLOR
    for m in registered_methods(kind):
        if m.name == name:
            return m.color
    return UNKNOWN_COLOR
