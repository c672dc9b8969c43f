"""Settings shared by every QP hrm_opt sends through qpsolvers."""

from __future__ import annotations

__all__ = ["solver_settings"]


def solver_settings(name: str) -> dict:
    """Keyword settings for a qpsolvers backend (tight tolerances, quiet)."""
    if name == "osqp":
        return {
            "eps_abs": 1e-7,
            "eps_rel": 1e-7,
            "max_iter": 20000,
            "polishing": False,
            "verbose": False,
        }
    return {}
