"""Robot models of hrm_opt: the URDF generator for chains of universal joints.

The committed files in ``models/urdf/`` are produced by :func:`write_default_models`
(``python -m hrm_opt.models write models/urdf``); a test checks they are up to date.
"""

from hrm_opt.models.urdf import (
    DEFAULT_MODELS,
    HRMSpec,
    PlatformSpec,
    hrm_urdf,
    repo_model_path,
    write_default_models,
)

__all__ = [
    "DEFAULT_MODELS",
    "HRMSpec",
    "PlatformSpec",
    "hrm_urdf",
    "repo_model_path",
    "write_default_models",
]
