"""hrm_opt: collision-free motions for hyper-redundant manipulators in confined space.

The public API is the small set of names below; everything else stays in its module.
Heavy optional dependencies (meshcat, OMPL, Dask, matplotlib) are imported only where
they are used.
"""

import logging

from hrm_opt._version import __version__
from hrm_opt.cable import CableDrive, CableModel
from hrm_opt.certifier import Certificate, certify_path
from hrm_opt.compare import compare, summarize
from hrm_opt.envelope import SafetyEnvelope
from hrm_opt.exceptions import BadInputError, HrmOptError, SolverError, UnsupportedModelError
from hrm_opt.families import family_problems
from hrm_opt.kinematics import CasadiKinematics, POEKinematics
from hrm_opt.methods import available_methods, solve
from hrm_opt.problem import Problem, load_problem, parse_problem
from hrm_opt.result import Result, Status
from hrm_opt.robot import HRM, JointLimitError

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "__version__",
    "HRM",
    "JointLimitError",
    "POEKinematics",
    "CasadiKinematics",
    "CableDrive",
    "CableModel",
    "HrmOptError",
    "BadInputError",
    "UnsupportedModelError",
    "SolverError",
    "SafetyEnvelope",
    "Problem",
    "load_problem",
    "parse_problem",
    "Result",
    "Status",
    "Certificate",
    "certify_path",
    "available_methods",
    "solve",
    "compare",
    "summarize",
    "family_problems",
]
