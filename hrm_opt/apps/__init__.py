"""Applications on top of the library: the only layer that prints, plots and exits.

``cli`` (``hrm-opt``), ``batch`` (plan, run, store, report, executors), ``viewer``
(meshcat), ``bench`` (``hrm-opt bench``), ``demo`` (``make demo``), ``compare``
(methods side by side), ``plots`` (matplotlib drawings).

Imports: every layer below; only the top-level API (``hrm_opt.compare``) and
``python -m hrm_opt`` reach into it.
"""
