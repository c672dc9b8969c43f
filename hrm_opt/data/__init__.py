"""Shipped data: the robot models (``urdf/``) and problems (``problems/``, with meshes).

``urdf`` and ``problems`` are symbolic links to the repository's ``models/urdf/`` and
``problems/`` folders - the toolbox's published layout - so there is one copy; a wheel
carries their contents. Read them through :mod:`hrm_opt.problem.shipped`.
"""
