"""hrm_opt: collision-free motions for hyper-redundant manipulators in confined space.

The public API is the small set of names below; everything else stays in its
subpackage. The names are resolved on first use (PEP 562), so ``import hrm_opt`` loads
nothing heavy and importing one layer (say :mod:`hrm_opt.certify`) does not drag in the
others.

Layers, lowest first (a layer imports only the layers below it; a test enforces it):

``robot``
    the HRM from its URDF (Pinocchio), kinematics three ways, the cable drive, the URDF
    generator;
``geometry``
    the exact 3DSE of a corner, obstacles and scenes with coal, follow-the-leader
    tracking;
``problem``
    problem files and their validation, shipped problems (package data), generated
    families, blades, scan paths;
``constraints``
    every constraint of the path and IK problems, each defined once in CasADi;
``certify``
    the independent certifier (its own scene objects; imports no geometry, constraints
    or methods);
``timing``
    time parametrisation with toppra;
``methods``
    the method registry, reference paths, warm starts, the traverse and scan methods;
``apps``
    command line, batch runs, viewer, benchmarks, demo, comparisons (the only layer
    that prints or plots).
"""

from __future__ import annotations

import importlib
import logging

from hrm_opt._version import __version__

logging.getLogger(__name__).addHandler(logging.NullHandler())

#: public name -> module that defines it
_API = {
    "HRM": "hrm_opt.robot.model",
    "JointLimitError": "hrm_opt.robot.model",
    "POEKinematics": "hrm_opt.robot.kinematics",
    "CasadiKinematics": "hrm_opt.robot.kinematics",
    "CableDrive": "hrm_opt.robot.cable",
    "CableModel": "hrm_opt.robot.cable",
    "HrmOptError": "hrm_opt.exceptions",
    "BadInputError": "hrm_opt.exceptions",
    "UnsupportedModelError": "hrm_opt.exceptions",
    "SolverError": "hrm_opt.exceptions",
    "SafetyEnvelope": "hrm_opt.geometry.envelope",
    "Problem": "hrm_opt.problem.problem",
    "load_problem": "hrm_opt.problem.problem",
    "parse_problem": "hrm_opt.problem.problem",
    "shipped_problems": "hrm_opt.problem.shipped",
    "family_problems": "hrm_opt.problem.families",
    "Result": "hrm_opt.result",
    "Status": "hrm_opt.result",
    "Certificate": "hrm_opt.certify.certifier",
    "certify_path": "hrm_opt.methods.base",
    "available_methods": "hrm_opt.methods.registry",
    "register_method": "hrm_opt.methods.registry",
    "solve": "hrm_opt.methods.solve",
    "Replanner": "hrm_opt.methods.traverse.receding",
    "SceneEvent": "hrm_opt.problem.problem",
    "time_parametrize": "hrm_opt.timing.parametrize",
    "compare": "hrm_opt.apps.compare",
    "summarize": "hrm_opt.apps.compare",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'hrm_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
