"""Applications on top of the library: the only layer that prints, plots and exits.

``cli`` (``hrm-opt``), ``batch`` (plan, run, store, report, executors), ``viewer``
(meshcat), ``bench`` (``hrm-opt bench``), ``demo`` (``make demo``), ``compare``
(methods side by side).
"""
