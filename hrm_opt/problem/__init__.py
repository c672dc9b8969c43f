"""Problems: TOML files validated into one :class:`Problem`, and where problems come from.

``problem``
    the problem format (robot, base, obstacles, task, method options, limits) parsed
    and validated, every error naming file and field.
``shipped``
    the problems and robot models shipped inside the package (``importlib.resources``).
``families``
    seeded families of generated problems (``cylinders``, ``plates``).
``blades``
    cambered, twisted blade meshes of an aero-engine-like stage.
``scanpath``
    scan paths over a blade mesh (``vertical`` raster, ``surround`` loop).

Imports: :mod:`hrm_opt.robot`, :mod:`hrm_opt.geometry` and the core modules.
"""
